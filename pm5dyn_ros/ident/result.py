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
"""What an identification returns: the WLS estimate, the consistent one or why it failed."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from pm5dyn_ros.ident.base import BaseParameters
from pm5dyn_ros.ident.consistent import ConsistentEstimate, ConsistentFitError


def _floats(a: np.ndarray) -> List[float]:
    return [float(v) for v in np.ravel(a)]


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """
    Everything an identification report needs; arrays per base parameter are (r,).

    ``names`` / ``expressions``: the base parameters (``base``); ``estimate`` the WLS
    estimate, ``std`` its standard deviations, ``cov`` (r, r) the covariance, ``cad``
    the CAD model's base values. ``leg_sigma`` (5,) the noise standard deviation per leg
    (N) from the final residuals; ``condition_number`` that of the column-normalised,
    weighted base regressor; ``residual_rms_cad`` / ``residual_rms`` (5,) the RMS force
    residual per leg (N) of the CAD model and of the WLS estimate. ``standard_cad`` (P,)
    the CAD standard parameters; ``consistent`` the physically consistent estimate, None
    when it was not asked for or failed (``consistent_error`` then says why);
    ``samples`` N; ``equations`` 5 N; ``seconds`` the wall time per step.
    """

    base: BaseParameters
    estimate: np.ndarray
    std: np.ndarray
    cov: np.ndarray
    cad: np.ndarray
    leg_sigma: np.ndarray
    condition_number: float
    residual_rms_cad: np.ndarray
    residual_rms: np.ndarray
    standard_cad: np.ndarray
    consistent: Optional[ConsistentEstimate]
    samples: int
    equations: int
    consistent_error: Optional[ConsistentFitError] = None
    seconds: Dict[str, float] = field(default_factory=dict)

    @property
    def names(self) -> Tuple[str, ...]:
        """Return the base parameter names."""
        return self.base.names

    @property
    def expressions(self) -> Tuple[str, ...]:
        """Return the base parameters as combinations of standard parameters."""
        return self.base.expressions

    @property
    def relative_std(self) -> np.ndarray:
        """Return 100 sigma / |estimate| (%) per base parameter (inf for a zero value)."""
        with np.errstate(divide='ignore'):
            return 100.0 * self.std / np.abs(self.estimate)

    def summary(self) -> Dict[str, Any]:
        """Return the report's values as plain Python types (JSON-serialisable)."""
        out: Dict[str, Any] = {
            'samples': self.samples, 'equations': self.equations,
            'condition_number': float(self.condition_number),
            'leg_sigma': _floats(self.leg_sigma),
            'residual_rms_cad': _floats(self.residual_rms_cad),
            'residual_rms': _floats(self.residual_rms),
            'unidentifiable': list(self.base.unidentifiable),
            'regrouped': list(self.base.regrouped),
            'seconds': {k: float(v) for k, v in self.seconds.items()},
            'base': [{'name': n, 'expression': e, 'cad': float(c), 'estimate': float(v),
                      'std': float(s)}
                     for n, e, c, v, s in zip(self.names, self.expressions, self.cad,
                                              self.estimate, self.std)],
        }
        c = self.consistent
        if c is not None:
            for row, value in zip(out['base'], c.base):
                row['consistent'] = float(value)
            out['consistent'] = {
                'residual_rms': _floats(c.residual_rms), 'moved': list(c.moved),
                'distance_from_wls_sigma': c.distance, 'min_eigenvalue': c.min_eigenvalue,
                'inactive': {k: float(v) for k, v in c.inactive.items()},
                'iterations': c.iterations, 'seconds': c.seconds, 'message': c.message}
        err = self.consistent_error
        if err is not None:
            out['consistent_failure'] = {'code': err.code.name.lower(), 'stage': err.stage,
                                         'status': err.status, 'seconds': err.seconds,
                                         'message': str(err)}
        return out

    def table(self) -> str:
        """Return a plain-text table: base name, CAD, WLS estimate, sigma, consistent."""
        width = max(len(n) for n in self.names)
        head = f"{'base parameter':<{width}}  {'CAD':>12}  {'estimate':>12}  " \
               f"{'sigma':>10}  {'sigma %':>8}  {'consistent':>12}"
        lines = [head]
        for i, name in enumerate(self.names):
            cons = '' if self.consistent is None else f'{self.consistent.base[i]:12.6g}'
            lines.append(f'{name:<{width}}  {self.cad[i]:12.6g}  {self.estimate[i]:12.6g}  '
                         f'{self.std[i]:10.3g}  {self.relative_std[i]:8.3g}  {cons:>12}')
        return '\n'.join(lines)
