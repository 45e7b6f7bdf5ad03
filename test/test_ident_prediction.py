# Copyright 2026 pm5dyn_ros contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""
The predicted force error on a planned motion (``ident.predicted_error``, issue 19).

Checked against what it predicts, not against its own formula: over many noise seeds the
mean square of the WLS model's actual error on an unseen motion (the identified model's
forces minus the true machine's, no noise) must equal the predicted one. Then the answer
it gives: a recording of the circle and a slow multi-sine is adequate for a motion like
itself and not for the designed excitation, which moves where it did not.
"""

from ident_cases import random_machine, random_multisine
import numpy as np
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, Model
from pm5dyn_ros.ident import (
    DEFAULT_PREDICTION_LIMIT, IdentificationError, identify, predicted_error, wls_standard,
)
from pm5dyn_ros.ident.identified_model import complete_model
from pm5dyn_ros.paper import circle_trajectory
import pytest

SEEDS = 10


def _measure(model: Model, states: tuple, noise: float, rng: np.random.Generator
             ) -> np.ndarray:
    f = inverse_dynamics_batch(model, *states).f
    return f + rng.normal(0.0, noise, f.shape)


def test_predicted_error_is_the_wls_error_over_noise_seeds(excitation) -> None:
    """
    Mean over seeds of the actual squared error = the predicted one, within 35 %.

    (1.00 for these seeds when written; a covariance missing its noise scale, or one
    leg's weight, is off by a factor of 2 to 100.)
    """
    rng = np.random.default_rng(31)
    cad, true = default_model(), random_machine(rng, drive=True)
    t = np.arange(1200) / 100.0  # two periods of the designed excitation at 100 Hz
    states = excitation.sample(t)
    unseen = random_multisine(rng, 20.0, 6).sample(np.arange(2000) / 100.0)
    f_true = inverse_dynamics_batch(true, *unseen).f
    noise = 8.0
    actual, predicted = [], []
    for seed in range(SEEDS):
        result = identify(cad, *states, _measure(true, states, noise,
                                                 np.random.default_rng(seed)),
                          consistent=False)
        model = complete_model(cad, wls_standard(result))
        err = inverse_dynamics_batch(model, *unseen).f - f_true
        actual.append(np.mean(err ** 2, axis=0) / result.leg_sigma ** 2)
        p = predicted_error(result, cad, *unseen)
        predicted.append(np.square(p.ratio))
        assert p.samples == 2000 and len(p.rms) == 5
        assert p.overall == pytest.approx(np.sqrt(np.mean(np.square(p.ratio))))
        assert p.worst == max(p.ratio) and p.ratio[p.worst_leg - 1] == p.worst
    ratio = np.mean(actual) / np.mean(predicted)
    print(f'mean square actual / predicted over {SEEDS} seeds: {ratio:.3f}')
    assert 0.65 < ratio < 1.35, ratio
    # per leg too: a leg's error has few effective degrees of freedom (its largest
    # directions), so over 10 seeds it scatters more; a wrong weighting would be far out
    per_leg = np.mean(actual, axis=0) / np.mean(predicted, axis=0)
    assert np.all((per_leg > 0.4) & (per_leg < 2.5)), per_leg


def test_recording_is_adequate_for_its_own_kind_of_motion_only(excitation) -> None:
    """The circle and a slow multi-sine predict themselves, not the designed excitation."""
    rng = np.random.default_rng(7)  # a seed whose data excite every base parameter
    cad, true = default_model(), random_machine(rng, drive=False)
    t = np.arange(6000) / 100.0
    circle = t[t < 30.0]
    slow = random_multisine(rng, 60.0, 3).sample(t[circle.size:])
    states = tuple(np.concatenate([c, s]) for c, s in zip(circle_trajectory(circle), slow))
    result = identify(cad, *states, _measure(true, states, 10.0, rng), consistent=False)
    own = predicted_error(result, cad, *circle_trajectory(np.arange(628) / 100.0))
    other = predicted_error(result, cad, *excitation.sample(np.arange(600) / 100.0))
    assert own.adequate() and own.overall < 0.2 * DEFAULT_PREDICTION_LIMIT
    assert not other.adequate(), other.text()
    assert other.names and 0.0 < other.share <= 1.0
    assert set(other.names) <= set(result.names)
    assert 'predicted force error' in other.text() and other.names[0] in other.text()
    assert other.summary()['overall'] == other.overall


def test_bad_planned_motion_is_named(excitation) -> None:
    """A NaN in the planned motion is the NAN_IN_DATA error of identify."""
    rng = np.random.default_rng(2)
    cad = default_model()
    states = excitation.sample(np.arange(1200) / 100.0)
    result = identify(cad, *states, _measure(cad, states, 5.0, rng), consistent=False)
    x, xd, xdd = (a[:100].copy() for a in states)
    xd[3, 2] = np.nan
    with pytest.raises(IdentificationError) as err:
        predicted_error(result, cad, x, xd, xdd)
    assert err.value.code.name == 'NAN_IN_DATA'
