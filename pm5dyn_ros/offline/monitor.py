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
``pm5dyn-monitor``'s work: a bag's joint states through the observer, to files.

Reads ``measured_joint_state`` (sensor_msgs/JointState, ``monitor_io.JointStates``),
runs ``core.observer.observe`` in chunks of ``CHUNK`` samples (the state carried over),
and writes into the output folder (docs/monitor.md §6):

- ``wrench.csv``: one row per joint state (``CSV_COLUMNS``);
- ``events.json``: the collision onsets, the counts and the settings;
- ``monitor.png``: the TCP force against time, the threshold and the onsets marked;
- ``bag/``: a rosbag2 with ``/monitor/tcp_wrench`` (the TCP force, torque zero: it acts
  at the TCP) and ``/monitor/wrench`` (the observable wrench at O_B), both
  geometry_msgs/WrenchStamped in the base frame, one per valid sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
from pm5dyn_ros.core import Model, Pm5dynError
from pm5dyn_ros.core.monitor_config import MonitorConfig, NS_PER_S
from pm5dyn_ros.core.observer import Collision, MonitorResult, MonitorState, observe
from pm5dyn_ros.offline.bagio import (
    BagReader, BagWriter, CorruptBagError, make_folder, prepare_bag_output, prepare_output,
)
from pm5dyn_ros.offline.bagtopics import BagTopics, TOPIC_TYPES
from pm5dyn_ros.offline.csvout import format_stamp
from pm5dyn_ros.offline.monitor_io import JointStates, wrench_stamped_bytes

MEASURED = 'measured_joint_state'
TCP_WRENCH_TOPIC = '/monitor/tcp_wrench'
WRENCH_TOPIC = '/monitor/wrench'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
#: Samples per observer call (bounded temporaries; progress between them).
CHUNK = 65536
#: At most this many points per plotted curve.
PLOT_POINTS = 20000
_LEGS = [f'r{k}_N' for k in range(1, 6)]
CSV_COLUMNS = (['stamp_s', 'tcp_fx_N', 'tcp_fy_N', 'tcp_fz_N', 'tcp_force_N', 'tcp_cond',
                'fx_N', 'fy_N', 'fz_N', 'mx_Nm', 'my_Nm', 'mz_Nm'] + _LEGS
               + ['valid', 'rejection'])


class MonitorDataError(Pm5dynError, ValueError):
    """The bag has no joint state the observer could use."""


@dataclass(frozen=True)
class MonitorOptions:
    """What to read and how (docs/monitor.md §6)."""

    config: MonitorConfig = field(default_factory=MonitorConfig)
    joint_names: Sequence[str] = ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5')
    topics: BagTopics = field(default_factory=BagTopics)
    base_frame: str = 'base'
    write_bag: bool = True
    plot: bool = True
    force: bool = False


@dataclass
class MonitorReport:
    """A run's outcome: counts, the onsets, the output paths, a damage message if any."""

    samples: int
    valid: int
    rejections: Dict[str, int]
    collisions: List[Dict[str, object]]
    outputs: List[Path]
    median_cond: float
    error: Optional[str] = None


def read_joint_states(path: Path, options: MonitorOptions,
                      progress: Optional[Callable[[int, int], None]] = None
                      ) -> tuple:
    """Return (stamps, l, ld, f, decode codes, problems, damage) of a bag's joint states."""
    topic = options.topics[MEASURED]
    with BagReader(path) as reader:
        reader.require({topic: TOPIC_TYPES[MEASURED]})
        total = reader.message_count([topic])
        joints = JointStates(options.joint_names,
                             lambda data: reader.typestore.deserialize_cdr(
                                 data, TOPIC_TYPES[MEASURED]))
        done, damage = 0, None
        try:
            for batch in reader.raw_batches([topic]):
                joints.add([data for _, _, data in batch])
                done += len(batch)
                if progress is not None:
                    progress(done, total)
        except CorruptBagError as exc:
            damage = str(exc)
    return (*joints.arrays(), joints.first_problem, damage)


def run_monitor(path: Path, out_dir: Path, model: Model, options: MonitorOptions,
                progress: Optional[Callable[[str, int, int], None]] = None) -> MonitorReport:
    """Run the monitor on one bag and write the outputs; see the module docstring."""
    out_dir = Path(out_dir)
    for name in ('wrench.csv', 'events.json') + (('monitor.png',) if options.plot else ()):
        prepare_output(out_dir / name, options.force)
    if options.write_bag:
        prepare_bag_output(out_dir / 'bag', options.force)

    def step(stage: str) -> Optional[Callable[[int, int], None]]:
        return None if progress is None else (lambda d, t: progress(stage, d, t))

    stamps, lengths, rates, forces, decode, problems, damage = read_joint_states(
        path, options, step('reading'))
    if stamps.size == 0:
        raise MonitorDataError(f'{path}: no {options.topics[MEASURED]} messages')
    result = _observe_all(model, options.config, stamps, lengths, rates, forces,
                          step('observing'))
    bad = decode != ''
    result.code[bad] = decode[bad]
    result.valid[bad] = False
    names, counts = np.unique(result.code[result.code != ''], return_counts=True)
    rejections = {str(k): int(c) for k, c in zip(names, counts)}
    make_folder(out_dir / 'wrench.csv')
    if not result.valid.any():
        counted = ', '.join(f'{k}: {v}' for k, v in sorted(rejections.items())) or 'none'
        first = ', '.join(f'{k}: {v}' for k, v in problems.items())
        raise MonitorDataError(
            f'{path}: none of {stamps.size} joint states gives an estimate (rejections '
            f'{counted}{"; " + first if first else ""})')
    events = collision_events(result)
    outputs = [out_dir / 'wrench.csv', out_dir / 'events.json']
    write_csv(outputs[0], result)
    if options.plot:
        outputs.append(out_dir / 'monitor.png')
        plot_monitor(outputs[-1], result, options.config, str(path))
    if options.write_bag:
        outputs.append(out_dir / 'bag')
        write_bag(outputs[-1], result, options.base_frame, options.force)
    cond = result.tcp_cond[result.valid]
    report = MonitorReport(int(stamps.size), int(result.valid.sum()), rejections, events,
                           outputs, float(np.median(cond)), damage)
    write_events(outputs[1], report, options.config, problems)
    return report


def _observe_all(model: Model, config: MonitorConfig, stamps: np.ndarray,
                 lengths: np.ndarray, rates: np.ndarray, forces: np.ndarray,
                 progress: Optional[Callable[[int, int], None]]) -> MonitorResult:
    parts: List[MonitorResult] = []
    state = MonitorState()
    n = stamps.size
    for start in range(0, n, CHUNK):
        part = slice(start, start + CHUNK)
        res, state = observe(model, config, stamps[part], lengths[part], rates[part],
                             forces[part], state)
        parts.append(res)
        if progress is not None:
            progress(min(n, start + CHUNK), n)
    merged = MonitorResult(*(np.concatenate([getattr(p, k) for p in parts]) for k in (
        'stamps_ns', 'code', 'valid', 'x', 'raw', 'residual', 'tcp_force', 'tcp_cond',
        'wrench')))
    merged.collisions = [c for p in parts for c in p.collisions]
    return merged


def collision_events(result: MonitorResult) -> List[Dict[str, object]]:
    """
    Return one dict per onset: stamp, force at the onset and the peak until the next.

    The peak is the largest valid |F| from the onset to the next onset (or the end).
    """
    mag = np.linalg.norm(result.tcp_force, axis=1)
    mag = np.where(result.valid, mag, -np.inf)
    onsets: List[Collision] = result.collisions
    where = np.searchsorted(result.stamps_ns, [c.stamp_ns for c in onsets])
    events = []
    for k, (c, i) in enumerate(zip(onsets, where)):
        end = where[k + 1] if k + 1 < len(onsets) else mag.size
        peak = int(i + np.argmax(mag[i:end])) if end > i else int(i)
        events.append({
            'stamp_s': c.stamp_ns / NS_PER_S, 'stamp': format_stamp(c.stamp_ns),
            'force_N': c.magnitude, 'force_xyz_N': list(c.force),
            'peak_force_N': float(mag[peak]),
            'peak_stamp_s': int(result.stamps_ns[peak]) / NS_PER_S})
    return events


def write_csv(path: Path, result: MonitorResult) -> None:
    """Write ``wrench.csv``: CSV_COLUMNS, one row per joint state (NaN without estimate)."""
    mag = np.linalg.norm(result.tcp_force, axis=1)
    values = np.column_stack([result.tcp_force, mag, result.tcp_cond, result.wrench,
                              result.residual])
    with path.open('w', encoding='utf-8') as fh:
        fh.write(','.join(CSV_COLUMNS) + '\n')
        for start in range(0, values.shape[0], CHUNK):
            part = slice(start, start + CHUNK)
            lines = [','.join([format_stamp(s), *map(repr, row), '1' if ok else '0', code])
                     for s, row, ok, code in zip(result.stamps_ns[part].tolist(),
                                                 values[part].tolist(),
                                                 result.valid[part].tolist(),
                                                 result.code[part].tolist())]
            fh.write('\n'.join(lines) + '\n')


def write_events(path: Path, report: MonitorReport, config: MonitorConfig,
                 problems: Dict[str, str]) -> None:
    """Write ``events.json``: the onsets, the counts and the settings of the run."""
    doc = {
        'collisions': report.collisions,
        'samples': report.samples, 'valid': report.valid, 'rejections': report.rejections,
        'first_problems': problems, 'bandwidth_hz': config.bandwidth,
        'tcp_m': list(config.tcp), 'collision_force_N': config.collision_force,
        'rearm_fraction': config.rearm_fraction, 'median_tcp_cond': report.median_cond,
        'error': report.error,
    }
    path.write_text(json.dumps(doc, indent=2) + '\n', encoding='utf-8')


def write_bag(path: Path, result: MonitorResult, frame: str, force: bool) -> None:
    """Write the valid estimates as WrenchStamped on the two monitor topics."""
    rows = np.flatnonzero(result.valid)
    stamps = result.stamps_ns[rows]
    tcp = wrench_stamped_bytes(stamps, frame, result.tcp_force[rows], np.zeros((rows.size, 3)))
    obs = wrench_stamped_bytes(stamps, frame, result.wrench[rows, 0:3], result.wrench[rows, 3:6])
    with BagWriter(path, force=force) as bag:
        bag.add_topic(TCP_WRENCH_TOPIC, WRENCH_TYPE)
        bag.add_topic(WRENCH_TOPIC, WRENCH_TYPE)
        for start in range(0, rows.size, CHUNK):
            part = slice(start, start + CHUNK)
            bag.write_rows([TCP_WRENCH_TOPIC, WRENCH_TOPIC], stamps[part],
                           [tcp[part], obs[part]])


def plot_monitor(path: Path, result: MonitorResult, config: MonitorConfig,
                 title: str) -> None:
    """Draw |F| and its components against time, the threshold and the onsets."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from pm5dyn_ros.offline.plots import save_figure, wrapped_title

    stride = max(1, result.stamps_ns.size // PLOT_POINTS)
    t0 = int(result.stamps_ns[0])
    sel = slice(None, None, stride)
    t = (result.stamps_ns[sel] - t0) / NS_PER_S
    force = np.where(result.valid[sel, None], result.tcp_force[sel], np.nan)
    fig = Figure(figsize=(10.0, 7.0), dpi=100)
    FigureCanvasAgg(fig)
    ax_f, ax_r = fig.subplots(2, 1, sharex=True, gridspec_kw={'height_ratios': [2, 1]})
    ax_f.plot(t, np.linalg.norm(force, axis=1), color='black', linewidth=1.4, label='|F|')
    for k, name in enumerate('xyz'):
        ax_f.plot(t, force[:, k], linewidth=0.9, label=f'$F_{name}$')
    ax_f.axhline(config.collision_force, color='red', linestyle='--', linewidth=1.0,
                 label='threshold')
    for c in result.collisions:
        ax_f.axvline((c.stamp_ns - t0) / NS_PER_S, color='red', linewidth=1.2, alpha=0.6)
    ax_f.set_ylabel('estimated TCP force (N), base frame')
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    res = np.where(result.valid[sel, None], result.residual[sel], np.nan)
    for k in range(5):
        ax_r.plot(t, res[:, k], linewidth=0.8, label=f'$r_{k + 1}$')
    ax_r.set_ylabel('leg residual (N)')
    ax_r.set_xlabel('time since the first joint state (s)')
    ax_r.grid(True, alpha=0.3)
    ax_r.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.suptitle(wrapped_title(f'{title}: {len(result.collisions)} collision onset(s) above '
                               f'{config.collision_force:g} N, bandwidth '
                               f'{config.bandwidth:g} Hz'))
    fig.subplots_adjust(left=0.09, right=0.86, top=0.9, bottom=0.08, hspace=0.08)
    save_figure(fig, path)
