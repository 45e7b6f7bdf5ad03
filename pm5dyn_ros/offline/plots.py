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
Figures like the paper's Fig. 3: the five actuator forces and tau_c against time.

Rendering uses matplotlib's Agg backend on a private Figure (no pyplot state, no
display needed). The file's suffix chooses the format (``FORMATS``: PNG, SVG, PDF, JPEG),
checked before any computing (``plot_format``); a long title is wrapped, never clipped.
``SeriesRecorder`` keeps a bounded, evenly decimated copy of a long replay for plotting.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import textwrap
from typing import Any, Dict, List, Optional

import numpy as np
from pm5dyn_ros.core import Pm5dynError
from pm5dyn_ros.core.limits import Quantity
from pm5dyn_ros.offline.limits_report import LimitsReport

#: Figure size in inches and resolution: 1000 x 700 pixels.
FIGSIZE = (10.0, 7.0)
DPI = 100
#: At most this many points per curve are kept by ``SeriesRecorder``.
MAX_POINTS = 20000
#: Plot formats by file suffix (matplotlib writes JPEG through Pillow, its dependency).
FORMATS = {'.png': 'png', '.svg': 'svg', '.pdf': 'pdf', '.jpg': 'jpeg', '.jpeg': 'jpeg'}
#: Metadata that would make the same figure give different bytes (dates, versions): none.
_METADATA: Dict[str, Optional[Dict[str, Any]]] = {
    'png': {'Software': None}, 'svg': {'Date': None},
    'pdf': {'CreationDate': None, 'Producer': None, 'Creator': None}, 'jpeg': None}
#: Characters per title line (the figure is 10 inches wide).
TITLE_WIDTH = 95


class PlotError(Pm5dynError, RuntimeError):
    """The figure cannot be drawn or saved."""


@dataclass
class SeriesRecorder:
    """
    Collect (t, f1..f5, tau_c), keeping every ``stride``-th sample, at most ``cap``.

    When the buffer is full, every other kept sample is dropped and the stride doubles,
    so memory is bounded and the kept samples stay evenly spaced (deterministic).
    """

    cap: int = MAX_POINTS
    stride: int = 1
    _seen: int = 0
    _t: List[np.ndarray] = field(default_factory=list)
    _f: List[np.ndarray] = field(default_factory=list)
    _tau: List[np.ndarray] = field(default_factory=list)

    def add(self, t: np.ndarray, f: np.ndarray, tau_c: np.ndarray) -> None:
        """Add samples: times t (N,) in s, forces f (N, 5) in N, tau_c (N,) in N m."""
        index = np.arange(self._seen, self._seen + len(t))
        keep = index % self.stride == 0
        self._seen += len(t)
        self._t.append(np.asarray(t, dtype=np.float64)[keep])
        self._f.append(np.asarray(f, dtype=np.float64)[keep])
        self._tau.append(np.asarray(tau_c, dtype=np.float64)[keep])
        while sum(len(a) for a in self._t) > self.cap:
            t_all, f_all, tau_all = self.arrays()
            # kept samples sit at multiples of stride; keep the multiples of 2 * stride
            self._t, self._f, self._tau = [t_all[::2]], [f_all[::2]], [tau_all[::2]]
            self.stride *= 2

    def arrays(self) -> tuple:
        """Return (t, f, tau_c) of the kept samples as arrays."""
        if not self._t:
            return np.zeros(0), np.zeros((0, 5)), np.zeros(0)
        return np.concatenate(self._t), np.concatenate(self._f), np.concatenate(self._tau)


def plot_format(path: Path) -> str:
    """Return the format of a plot file from its suffix; PlotError for any other."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise PlotError(f'plot {str(path)!r}: unknown image format '
                        f'{Path(path).suffix or "(no suffix)"!r}; use one of '
                        + ', '.join(sorted(FORMATS)))
    return fmt


def save_figure(fig: Any, path: Path) -> None:
    """Save a matplotlib Figure in the format of ``path``'s suffix, without dates."""
    fmt = plot_format(path)
    metadata = _METADATA[fmt]
    options = {} if metadata is None else {'metadata': metadata}  # JPEG takes none
    try:
        fig.savefig(str(path), format=fmt, **options)
    except (OSError, ValueError) as exc:
        raise PlotError(f'cannot write plot {str(path)!r}: {exc}')


def wrapped_title(title: str) -> str:
    """Return ``title`` broken into lines of at most ``TITLE_WIDTH`` characters."""
    return '\n'.join(textwrap.wrap(title, TITLE_WIDTH)) or title


def plot_forces(path: Path, t: np.ndarray, f: np.ndarray, tau_c: np.ndarray,
                title: str, limits: Optional[LimitsReport] = None) -> None:
    """
    Draw forces (top panel) and tau_c (bottom panel) against t and save the file.

    With a drive limits' report, the peak-force limits are dashed lines and the spans of
    samples over any limit are shaded red on both panels (docs/limits.md §4).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax_f, ax_t = fig.subplots(2, 1, sharex=True, gridspec_kw={'height_ratios': [2, 1]})
    styles = ['-', '--', '-.', ':', (0, (5, 1, 1, 1))]
    for k in range(5):
        ax_f.plot(t, f[:, k], linestyle=styles[k], linewidth=1.6, label=f'$f_{k + 1}$')
    ax_f.set_ylabel('actuator force (N)')
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                title='leg')
    ax_t.plot(t, tau_c, color='black', linewidth=1.6, label=r'$\tau_c$')
    ax_t.set_ylabel(r'UPU torque $\tau_c$ (N m)')
    ax_t.set_xlabel('time t (s)')
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    if limits is not None:
        _mark_limits(ax_f, ax_t, limits)
    if len(t):
        ax_t.set_xlim(float(t[0]), float(t[-1]))
    text = wrapped_title(title)
    fig.suptitle(text)
    lines = text.count('\n') + 1  # room for the title: 0.3 inch a line
    fig.subplots_adjust(left=0.09, right=0.86, top=1.0 - (0.25 + 0.3 * lines) / FIGSIZE[1],
                        bottom=0.08, hspace=0.08)
    save_figure(fig, path)


def _mark_limits(ax_f: Any, ax_t: Any, limits: LimitsReport) -> None:
    """Draw the peak-force limits and shade where any limit is exceeded."""
    bound = limits.limits.bound(Quantity.PEAK_FORCE)
    for value in sorted(set(bound[np.isfinite(bound)].tolist())):
        legs = np.flatnonzero(bound == value)
        label = 'limit' if legs.size == bound.size else 'limit ' + ','.join(
            str(k + 1) for k in legs)
        for sign in (1.0, -1.0):
            ax_f.axhline(sign * value, color='red', linestyle='--', linewidth=1.0,
                         label=label if sign > 0 else None)
    for a, b in limits.spans:
        for ax in (ax_f, ax_t):
            ax.axvspan(a, b if b > a else a + 1e-3, color='red', alpha=0.2, linewidth=0)
    if limits.spans:
        ax_f.plot([], [], color='red', alpha=0.2, linewidth=8, label='over a limit')
    ax_f.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                title='leg')
