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
Is a recording adequate for a planned motion? The predicted force error of the estimate.

A recording excites the directions of the parameter space its motion moves along. Whether
that is enough depends on the motion the identified model is meant for: a model from a
slow recording predicts a slow program well and a fast one badly. The covariance of the
WLS estimate says by how much, before anyone runs the program
(docs/identification.md, "Adequate for a motion"):

    var f_k(s) = y_k(s)^T cov(pi_b) y_k(s),

y_k(s) being row k of the base regressor at sample s of the planned motion. The RMS over
the samples of its square root, per leg, is the predicted force error of the estimate on
that motion; divided by the noise sigma of the leg (``leg_sigma``), and the RMS of that
over the legs, it is the figure the sweep's goal is stated in (validation RMS / sigma).
``predicted_error`` computes it, with the base parameters whose uncertainty makes most
of it: the largest eigen-direction of the predicted force variance (unit free), named by
the parameters whose regressor columns carry the force along it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple, Union

import numpy as np
from pm5dyn_ros.core import Model, WrenchFrame
from pm5dyn_ros.ident.regressor import NUM_LEGS, regressor_batch
from pm5dyn_ros.ident.result import IdentificationResult
from pm5dyn_ros.ident.wls import check_data

#: The default limit of the predicted error on a planned motion (RMS over the legs, in
#: noise sigmas): above it the recording is "not excited" for that motion. The sweep's
#: goal for the actual error; the consistent estimate's error is at most about the WLS
#: estimate's, which this predicts (docs/identification.md).
DEFAULT_PREDICTION_LIMIT = 0.5
_CHUNK = 20000  # samples per regressor call (memory: 5 x chunk x r floats)
_NAMED = 3      # base parameters named for the largest direction


@dataclass(frozen=True)
class PredictedError:
    """
    The predicted force error (N) of an estimate on a motion of ``samples`` samples.

    ``rms`` (5,) per leg, ``ratio`` (5,) that over the leg's noise sigma, ``overall``
    the RMS of the ratios, ``worst`` the largest (its leg ``worst_leg``, 1-based);
    ``share`` the fraction of the predicted force variance along its largest direction
    in parameter space, ``names`` the base parameters whose columns carry most of the
    force along it (more than 5 % each, at most three).
    """

    samples: int
    rms: Tuple[float, ...]
    ratio: Tuple[float, ...]
    share: float
    names: Tuple[str, ...]

    @property
    def overall(self) -> float:
        """Return the RMS over the legs of the predicted error over noise sigma."""
        return float(np.sqrt(np.mean(np.square(self.ratio))))

    @property
    def worst(self) -> float:
        """Return the largest predicted error over noise sigma of the five legs."""
        return max(self.ratio)

    @property
    def worst_leg(self) -> int:
        """Return the leg (1-5) of ``worst``."""
        return int(np.argmax(self.ratio)) + 1

    def adequate(self, limit: float = DEFAULT_PREDICTION_LIMIT) -> bool:
        """Return True when the predicted error is at most ``limit`` noise sigmas."""
        return self.overall <= limit

    def text(self) -> str:
        """Return a one-line account: the error, the worst leg, what makes it."""
        return (f'predicted force error {self.overall:.3g} sigma over {self.samples} '
                f'samples, {self.worst:.3g} sigma ({self.rms[self.worst_leg - 1]:.3g} N) '
                f'on leg {self.worst_leg}; {100 * self.share:.0f} % of it along '
                f'{", ".join(self.names) or "many base parameters"}')

    def summary(self) -> dict:
        """Return the figures as JSON values."""
        return {'samples': self.samples, 'rms': list(self.rms), 'ratio': list(self.ratio),
                'overall': self.overall, 'worst': self.worst, 'worst_leg': self.worst_leg,
                'share': self.share, 'names': list(self.names)}


def predicted_error(result: IdentificationResult, model: Model, x: object, xd: object,
                    xdd: object, force: object = None, moment: object = None,
                    frame: Union[WrenchFrame, np.ndarray] = WrenchFrame.PLATFORM
                    ) -> PredictedError:
    """
    Return the predicted error of ``result``'s estimate on the motion x, xd, xdd (N, 5).

    ``model`` is the CAD model ``result`` was identified with; the wrench arguments are
    those of ``identify``. Raises ``IdentificationError`` (BAD_INPUT, NAN_IN_DATA) for
    bad arrays, as ``identify`` does.
    """
    n = np.shape(x)[0] if np.ndim(x) == 2 else 0
    x, xd, xdd, _, force_a, moment_a = check_data(
        x, xd, xdd, np.zeros((n, NUM_LEGS)), force, moment)
    loaded = force is not None or moment is not None
    frames: Optional[np.ndarray] = (None if isinstance(frame, WrenchFrame)
                                    else np.asarray(frame, dtype=bool))
    values, vectors = np.linalg.eigh(result.cov)
    root = vectors * np.sqrt(np.clip(values, 0.0, None))  # cov = root root^T
    r = root.shape[0]
    gram = np.zeros((NUM_LEGS, r, r))  # per leg: the sum of y y^T over the samples
    for start in range(0, x.shape[0], _CHUNK):
        part = slice(start, start + _CHUNK)
        reg = regressor_batch(model, x[part], xd[part], xdd[part],
                              force_a[part] if loaded else None,
                              moment_a[part] if loaded else None,
                              frame if frames is None else frames[part],
                              columns=result.base.independent)
        y = reg.Y.reshape(-1, NUM_LEGS, r)
        gram += np.einsum('nki,nkj->kij', y, y)
    # The predicted force variance, summed over the samples, is trace(root^T G root).
    whitened = np.einsum('ia,kij,jb->kab', root, gram, root)
    var = np.einsum('kaa->k', whitened)
    rms = np.sqrt(var / x.shape[0])
    # Its largest direction (unit free: force variance), and the base parameters whose
    # columns carry most of the force along it.
    share_values, share_vectors = np.linalg.eigh(whitened.sum(axis=0))
    total = float(share_values.clip(0.0).sum())
    direction = root @ share_vectors[:, -1]
    carried = direction ** 2 * np.einsum('kjj->j', gram)
    carried = carried / carried.sum() if carried.sum() > 0.0 else carried
    named = tuple(result.names[j] for j in np.argsort(carried)[::-1][:_NAMED]
                  if carried[j] > 0.05)
    return PredictedError(int(x.shape[0]), tuple(rms.tolist()),
                          tuple((rms / result.leg_sigma).tolist()),
                          float(share_values[-1] / total) if total > 0.0 else 0.0, named)
