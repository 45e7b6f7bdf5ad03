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
The node's drive-limit flags (docs/limits.md §5): counted, reported, never a rejection.

The paper's circle under load case b goes through the node's bytes path as three-topic
samples and as desired_trajectory chunks, on a model whose leg-1 peak force is set just
below the circle's peak. Every sample is still published, with the bytes of the model
without limits; the count of flagged samples equals the count of samples whose leg-1
force exceeds the limit in the core's own batch (``inverse_dynamics_batch``), and
/diagnostics warns and names the leg, the value and the limit. The fast lane answers with
limits set (it encodes, Python counts its results): its counts, worst values and RMS
windows equal the Python path's, message for message.
"""

from typing import List, Tuple

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec.builders import task_messages, task_trajectory_message, wrench_message
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import (
    default_model, inverse_dynamics_batch, Model, model_from_parameters, model_parameters,
)
from pm5dyn_ros.offline.bagio import jazzy_typestore
from pm5dyn_ros.pipeline import lane, PipelineConfig, topics
from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor
from pm5dyn_ros.pipeline.diagnostics import DiagnosticsReporter, WARN
import pytest

TYPESTORE = jazzy_typestore()
TYPES = MessageTypes.from_rosbags(TYPESTORE)
NS = 1_000_000_000
LOAD = paper.LOAD_CASES['b']
#: The wrench sent first applies to every sample (none expires: no warning, the lane answers).
CONFIG = PipelineConfig(wrench_timeout=1e6)
TIMES = paper.sample_times(1000.0)[::25]  # 126 samples over the whole circle
STATES = paper.circle_trajectory(TIMES)


def _bytes(msg) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


def _limited(**limits) -> Model:
    params = dict(model_parameters(default_model()))
    params.update({f'model.limits.{k}': v for k, v in limits.items()})
    return model_from_parameters(params)


def _peak_leg1() -> Tuple[float, np.ndarray]:
    n = len(TIMES)
    f = inverse_dynamics_batch(default_model(), *STATES, force=np.tile(LOAD.force, (n, 1)),
                               moment=np.tile(LOAD.moment, (n, 1))).f
    return float(np.abs(f[:, 0]).max()), np.abs(f[:, 0])


def _stamp(i: int) -> int:
    return NS + int(round(TIMES[i] * NS))


def _three_topic(proc: BytesProcessor) -> List[List[Tuple[str, bytes]]]:
    x, xd, xdd = STATES
    frame = PipelineConfig().platform_frame
    proc.handle(topics.EXTERNAL_WRENCH,
                _bytes(wrench_message(TYPES, _stamp(0), frame, LOAD.force, LOAD.moment)))
    outs = []
    for i in range(len(TIMES)):
        msgs = task_messages(TYPES, default_model(), _stamp(i), 'base', x[i], xd[i], xdd[i])
        for name, msg in zip(topics.MOTION_INPUTS, msgs):
            out = proc.handle(name, _bytes(msg))
        outs.append(out)
    return outs


def test_flags_are_counted_and_reported_and_every_sample_is_published() -> None:
    peak, leg1 = _peak_leg1()
    limit = 0.999 * peak
    flagged = int((leg1 > limit).sum())
    assert len(TIMES) == 126 and 0 < flagged < len(TIMES)
    plain = BytesProcessor(default_model(), CONFIG)
    watched = BytesProcessor(_limited(peak_force=[limit]), CONFIG)
    assert watched.fast == plain.fast == lane.available()  # limits keep the lane on
    reporter = DiagnosticsReporter()
    assert _three_topic(watched) == _three_topic(plain)  # the same bytes: flags, not rejections
    stats = watched.stats()
    assert stats.computed == len(TIMES) and not stats.rejected
    assert stats.lane_computed == (len(TIMES) if lane.available() else 0)
    assert stats.samples_over_limits == flagged
    values = dict(stats.limits)
    assert values['limits: samples over a limit'] == f'{flagged} of {len(TIMES)}'
    text = values['limit peak_force leg 1']
    assert text.startswith(f'{flagged} samples, worst leg 1 peak force') and f'{limit:.6g}' in text
    assert [k for k in values if k.startswith('limit ')] == ['limit peak_force leg 1']
    report = reporter.report(stats)
    assert report.level == WARN and f'{flagged} samples over a drive limit' in report.message
    shown = dict(report.values)
    assert shown['samples_over_limits'] == str(flagged)
    assert shown['fast_lane'] == ('on' if lane.available() else 'off')
    assert 'samples_over_limits' not in dict(DiagnosticsReporter().report(plain.stats()).values)


def _chunks(proc: BytesProcessor, model: Model, chunk: int) -> List[List[Tuple[str, bytes]]]:
    """Send the circle as desired_trajectory messages of ``chunk`` points; their outputs."""
    frame = PipelineConfig().platform_frame
    proc.handle(topics.EXTERNAL_WRENCH,
                _bytes(wrench_message(TYPES, _stamp(0), frame, LOAD.force, LOAD.moment)))
    x, xd, xdd = STATES
    outs = []
    for start in range(0, len(TIMES), chunk):
        part = slice(start, start + chunk)
        tfs = np.array([_stamp(i) - _stamp(start) for i in range(len(TIMES))[part]])
        msg = task_trajectory_message(TYPES, model, _stamp(start), 'base', 'platform', tfs,
                                      x[part], xd[part], xdd[part])
        outs.append(proc.handle(topics.DESIRED_TRAJECTORY, _bytes(msg)))
    return outs


@pytest.mark.parametrize('chunk', [1, 10, 50])
@pytest.mark.parametrize('fast', [True, False])
def test_trajectory_points_are_counted_as_the_samples_are(chunk: int, fast: bool) -> None:
    """Chunks of 1, 10 (one by one) or 50 points (the batch form): the samples' count."""
    peak, leg1 = _peak_leg1()
    limit = 0.999 * peak
    model = _limited(peak_force=[limit])
    proc = BytesProcessor(model, CONFIG, fast=fast)
    assert all(_chunks(proc, model, chunk))  # every message published
    stats = proc.stats()
    assert stats.computed == len(TIMES)
    assert stats.samples_over_limits == int((leg1 > limit).sum())
    messages = -(-len(TIMES) // chunk)
    assert stats.lane_computed == (messages if fast and lane.available() else 0)


@pytest.mark.skipif(not lane.available(), reason='the fast lane is not built')
@pytest.mark.parametrize('chunk', [0, 1, 10, 50])  # 0: three-topic samples
def test_the_lane_counts_every_limit_as_the_python_path_does(chunk: int) -> None:
    """
    Every kind of limit, each exceeded by some samples, the RMS force over a window.

    The lane's and the Python path's counts, worst values (``stats.limits``) and outputs
    are equal, and the lane answered every message.
    """
    n = len(TIMES)
    r = inverse_dynamics_batch(default_model(), *STATES, force=np.tile(LOAD.force, (n, 1)),
                               moment=np.tile(LOAD.moment, (n, 1)))

    def below(values: np.ndarray) -> List[float]:  # a limit each leg exceeds in places
        return np.quantile(np.abs(values), 0.8, axis=0).tolist()

    model = _limited(peak_force=below(r.f), rms_force=below(r.f), speed=below(r.ld),
                     acceleration=below(r.ldd), power=below(r.f * r.ld), rms_window=0.05)
    runs = []
    for fast in (True, False):
        proc = BytesProcessor(model, CONFIG, fast=fast)
        outs = _three_topic(proc) if chunk == 0 else _chunks(proc, model, chunk)
        runs.append((outs, proc.stats()))
    (lane_outs, lane_stats), (python_outs, python_stats) = runs
    assert lane_outs == python_outs
    assert lane_stats.lane_computed == len(lane_outs) and python_stats.lane_computed == 0
    assert lane_stats.samples_over_limits == python_stats.samples_over_limits
    assert 0 < lane_stats.samples_over_limits < n
    assert lane_stats.limits == python_stats.limits
    shown = dict(lane_stats.limits)
    assert {k.split()[1] for k in shown if k.startswith('limit ')} == {
        'peak_force', 'rms_force', 'speed', 'acceleration', 'power'}


def test_a_new_limit_restarts_the_counts_and_no_limit_stops_them() -> None:
    peak, _ = _peak_leg1()
    proc = BytesProcessor(_limited(peak_force=[0.5 * peak]), CONFIG)
    _three_topic(proc)
    assert proc.stats().samples_over_limits > 0
    proc.reconfigure(_limited(speed=[10.0]), CONFIG)
    assert dict(proc.stats().limits)['limits: samples over a limit'] == '0 of 0'
    proc.reconfigure(default_model(), CONFIG)
    over = proc.stats().samples_over_limits
    _three_topic(proc)
    assert proc.stats().limits == () and proc.stats().samples_over_limits == over
    assert proc.fast == lane.available()
