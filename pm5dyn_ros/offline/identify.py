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
Identify the model from recorded bags and write what commissioning needs.

``identify_bags`` reads the bags (``ident_bag``), stacks them, runs ``ident.identify``
(WLS with standard deviations and the physically consistent estimate), and writes into
the output folder:

- ``identified.yaml``: a complete ROS 2 parameters file of the identified model (the
  consistent estimate by default), which ``dynamics_node`` and ``model_from_yaml`` load;
- ``report.json``: every base parameter (expression, CAD, estimate, sigma, consistent
  value), the condition number, the residual RMS per leg of the CAD model, of the WLS
  estimate and of the written model, and the same residuals on each validation bag;
- ``fit.png``: measured and predicted force per leg against time (CAD and identified),
  on the identification data and on the first validation bag.

Once the WLS estimate exists, the outputs are written whatever happens next. When the
consistent fit fails (or its solver is not installed), the WLS parameters go to
``identified_wls.yaml`` instead of ``identified.yaml``, ``report.json`` names the
failure (``failure``: code, stage, seconds, message), and the report's ``failure`` is
set so the command exits with its code. A WLS estimate that is not a valid model
(INCONSISTENT_MODEL) writes no parameters file; fit.png then shows its forces from the
unvalidated model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.core import inverse_dynamics_batch, Model, model_parameters
from pm5dyn_ros.ident import IdentificationResult, identified_parameters, identify
from pm5dyn_ros.ident.identified_model import (
    complete_model, IdentifiedParameters, wls_standard, write_parameters_file,
)
from pm5dyn_ros.ident.prediction import (
    DEFAULT_PREDICTION_LIMIT, predicted_error, PredictedError,
)
from pm5dyn_ros.ident.regressor import IdentificationError, IdentificationErrorCode
from pm5dyn_ros.ident.wls import DEFAULT_MAX_CONDITION
from pm5dyn_ros.offline.bagio import prepare_output
from pm5dyn_ros.offline.ident_bag import DataOptions, IdentificationData
from pm5dyn_ros.offline.ident_bag import read_identification_data
from pm5dyn_ros.offline.plots import PlotError

OUTPUTS = ('identified.yaml', 'identified_wls.yaml', 'report.json', 'fit.png')
SOURCES = ('consistent', 'wls')
LEGS = 5


@dataclass(frozen=True)
class IdentifyOptions:
    """The data options, which estimate is written, the excitation threshold."""

    data: DataOptions = field(default_factory=DataOptions)
    source: str = 'consistent'
    max_condition: float = DEFAULT_MAX_CONDITION
    force: bool = False
    prediction_limit: float = DEFAULT_PREDICTION_LIMIT


@dataclass(frozen=True, eq=False)
class Fit:
    """Measured and predicted forces (N, 5) of one data set: CAD and identified model."""

    name: str
    data: IdentificationData
    cad: np.ndarray
    identified: np.ndarray

    def rms(self, predicted: np.ndarray) -> List[float]:
        """Return the RMS residual per leg (N) of a prediction."""
        return np.sqrt(np.mean((self.data.f - predicted) ** 2, axis=0)).tolist()

    def summary(self) -> Dict[str, Any]:
        """Return the residuals of this data set as JSON values."""
        return {'bag': self.name, 'samples': self.data.samples,
                'dropped': dict(self.data.dropped),
                'residual_rms_cad': self.rms(self.cad),
                'residual_rms_identified': self.rms(self.identified)}


@dataclass(frozen=True, eq=False)
class IdentifyReport:
    """
    What ``identify_bags`` found and wrote.

    ``identified`` is None when no valid model could be written; ``failure`` the error
    the command exits with (after writing), or None; ``files`` what was written.
    """

    result: IdentificationResult
    identified: Optional[IdentifiedParameters]
    fit: Fit
    validation: List[Fit]
    files: Dict[str, Path]
    failure: Optional[IdentificationError] = None
    predictions: List[Tuple[str, PredictedError]] = field(default_factory=list)

    def summary(self) -> Dict[str, Any]:
        """Return report.json's content."""
        out = self.result.summary()
        ident = self.identified
        out['written_model'] = {'file': str(self.files['parameters']), 'source': 'wls',
                                'valid': ident is not None}
        if ident is not None:
            out['written_model'].update({
                'source': ident.source, 'identified': list(ident.identified),
                'kept_cad': list(ident.kept_cad), 'moved': list(ident.moved),
                'fixed': list(ident.fixed)})
        if self.failure is not None:
            out['failure'] = {'code': self.failure.code.name.lower(),
                              'message': str(self.failure)}
        out['fit'] = self.fit.summary()
        out['validation'] = [v.summary() for v in self.validation]
        out['prediction'] = [dict(bag=name, **p.summary()) for name, p in self.predictions]
        return out

    def text(self) -> str:
        """Return the printed report: the parameter table and the residuals per leg."""
        r = self.result
        lines = [f'{r.samples} samples ({r.equations} equations), {len(r.names)} base '
                 f'parameters, condition number {r.condition_number:.4g}', '',
                 r.table(), '', f"{'force residual RMS per leg (N):':<46}"
                 + ''.join(f'{f"leg {k}":>10}' for k in range(1, LEGS + 1))]

        def row(label: str, values: Sequence[float]) -> str:
            return f'  {label:<44}' + ''.join(f'{v:10.4g}' for v in values)

        source = 'wls, no valid model' if self.identified is None else self.identified.source
        lines += [row('identification data, CAD model', self.fit.rms(self.fit.cad)),
                  row('identification data, WLS estimate', r.residual_rms),
                  row(f'identification data, identified ({source})',
                      self.fit.rms(self.fit.identified))]
        for v in self.validation:
            lines += [row(f'{Path(v.name).name}, CAD model', v.rms(v.cad)),
                      row(f'{Path(v.name).name}, identified', v.rms(v.identified))]
        for name, p in self.predictions:
            lines += [f'planned motion {Path(name).name}: {p.text()}']
        if self.identified is not None and self.identified.moved:
            lines += ['', 'unseen parameters moved from CAD for consistency: '
                      + ', '.join(self.identified.moved)]
        return '\n'.join(lines)


def stack(parts: Sequence[IdentificationData]) -> IdentificationData:
    """Return the samples of several bags as one data set (in the given order)."""
    if len(parts) == 1:
        return parts[0]

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts])

    dropped: Dict[str, int] = {}
    messages: Dict[str, int] = {}
    for p in parts:
        for k, v in p.dropped.items():
            dropped[k] = dropped.get(k, 0) + v
        for k, v in p.messages.items():
            messages[k] = messages.get(k, 0) + v
    return IdentificationData(cat('stamps_ns'), cat('x'), cat('xd'), cat('xdd'), cat('f'),
                              cat('force'), cat('moment'), cat('in_platform'), dropped,
                              messages, ', '.join(p.source for p in parts))


def predict(model: Model, data: IdentificationData) -> np.ndarray:
    """Return the forces (N, 5) ``model`` predicts for the data's states and wrench."""
    res = inverse_dynamics_batch(model, data.x, data.xd, data.xdd, data.force, data.moment,
                                 data.in_platform)
    return res.f


def identify_bags(bags: Sequence[Path], model: Model, out_dir: Path,
                  options: IdentifyOptions = IdentifyOptions(),
                  validate: Sequence[Path] = (),
                  progress: Optional[Callable[[str], None]] = None,
                  planned: Sequence[Path] = ()) -> IdentifyReport:
    """
    Identify ``model``'s parameters from ``bags``; write and return the report.

    ``planned``: bags of planned motions (motion topics, no joint states needed): the
    estimate's predicted force error on each (``ident.predicted_error``); one above
    ``options.prediction_limit`` noise sigmas is the failure NOT_EXCITED for that motion
    (exit 9), after everything is written.
    """
    if options.source not in SOURCES:
        raise ValueError(f'source {options.source!r}: expected one of {SOURCES}')
    files = {name: out_dir / name for name in OUTPUTS}
    for path in files.values():
        prepare_output(path, options.force)

    def say(text: str) -> None:
        if progress is not None:
            progress(text)

    parts = []
    for bag in bags:
        say(f'reading {bag}')
        parts.append(read_identification_data(bag, model, options.data))
    data = stack(parts)
    say(f'identifying from {data.samples} samples')
    result = identify(model, data.x, data.xd, data.xdd, data.f,
                      data.force if data.loaded else None,
                      data.moment if data.loaded else None, data.in_platform,
                      max_condition=options.max_condition,
                      consistent=options.source == 'consistent', progress=say)
    identified, failure, name = _written(result, model, options.source)
    if failure is not None:
        say(f'{failure}')
    predicted = (identified.model if identified is not None
                 else complete_model(model, wls_standard(result)))
    head = [f'Identified by pm5dyn-identify from {data.source} ({data.samples} samples,']
    if identified is not None:
        params = identified.parameters
        head += [f'{identified.source} estimate, condition number '
                 f'{result.condition_number:.4g}).',
                 'Parameters the data cannot see keep their CAD value; report.json lists them.']
    else:  # the WLS values, unvalidated: kept for the user, refused by the model's checks
        params = model_parameters(predicted)
        head += ['wls estimate). NOT A VALID MODEL, model_from_yaml and the node refuse it:',
                 str(failure)[:200]]
    fit = Fit(', '.join(map(str, bags)), data, predict(model, data), predict(predicted, data))
    validation = []
    for bag in validate:
        say(f'validating on {bag}')
        v = read_identification_data(bag, model, options.data)
        validation.append(Fit(str(bag), v, predict(model, v), predict(predicted, v)))
    predictions = []
    for bag in planned:
        say(f'predicting the error on {bag}')
        motion = read_identification_data(bag, model, options.data, planned=True)
        p = predicted_error(result, model, motion.x, motion.xd, motion.xdd,
                            motion.force if motion.loaded else None,
                            motion.moment if motion.loaded else None, motion.in_platform)
        predictions.append((str(bag), p))
        if failure is None and not p.adequate(options.prediction_limit):
            failure = IdentificationError(
                IdentificationErrorCode.ILL_CONDITIONED,
                f'not excited for the planned motion {bag}: {p.text()}; more than the limit '
                f'{options.prediction_limit:g} sigma (--prediction-limit). Record a motion '
                'that moves along these parameters (e.g. pm5dyn-trajectory --excitation), '
                'or the planned motion itself', parameters=p.names)
            say(f'{failure}')
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {'parameters': files[name], 'report.json': files['report.json'],
               'fit.png': files['fit.png']}
    write_parameters_file(files[name], params, comment=head)
    report = IdentifyReport(result, identified, fit, validation, written, failure,
                            predictions)
    files['report.json'].write_text(json.dumps(report.summary(), indent=1) + '\n')
    plot_fit(files['fit.png'], fit, validation[0] if validation else None)
    return report


def _written(result: IdentificationResult, model: Model, source: str
             ) -> Tuple[Optional[IdentifiedParameters], Optional[IdentificationError], str]:
    """
    Return (the validated parameters, the failure to exit with, the file name).

    The consistent estimate into identified.yaml; when it failed, the WLS estimate into
    identified_wls.yaml; a WLS estimate that is no valid model (None) goes to
    identified_wls.yaml too, marked as such.
    """
    failure = None
    if source == 'consistent':
        if result.consistent_error is None:
            return identified_parameters(result, model, 'consistent'), None, 'identified.yaml'
        failure = result.consistent_error
    try:
        return (identified_parameters(result, model, 'wls'), failure,
                'identified.yaml' if failure is None else 'identified_wls.yaml')
    except IdentificationError as exc:
        return None, failure or exc, 'identified_wls.yaml'


def plot_fit(path: Path, fit: Fit, validation: Optional[Fit]) -> None:
    """Draw measured and predicted force per leg against time (one column per data set)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise PlotError(f'fit.png needs matplotlib ({exc})') from None
    sets = [fit] + ([validation] if validation is not None else [])
    fig = Figure(figsize=(6.0 * len(sets) + 1.0, 11.0), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(LEGS, len(sets), sharex='col', squeeze=False)
    for col, part in enumerate(sets):
        t = (part.data.stamps_ns - part.data.stamps_ns[0]) / NS_PER_S
        for leg in range(LEGS):
            ax = axes[leg][col]
            ax.plot(t, part.data.f[:, leg], color='0.6', linewidth=0.8, label='measured')
            ax.plot(t, part.cad[:, leg], '--', linewidth=1.0, label='CAD model')
            ax.plot(t, part.identified[:, leg], linewidth=1.0, label='identified')
            ax.grid(True, alpha=0.3)
            if col == 0:
                ax.set_ylabel(f'f{leg + 1} (N)')
        axes[0][col].set_title(('identification: ' if col == 0 else 'validation: ')
                               + Path(part.name.split(', ')[0]).name
                               + (' ...' if ', ' in part.name else ''), fontsize='medium')
        axes[-1][col].set_xlabel('time from the first sample (s)')
    axes[0][-1].legend(loc='upper right', fontsize='small')
    fig.suptitle('Measured and predicted actuator forces')
    fig.subplots_adjust(left=0.09, right=0.97, top=0.94, bottom=0.05, hspace=0.15)
    fig.savefig(str(path), format='png', metadata={'Software': None})
