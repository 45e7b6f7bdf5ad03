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

The paper's circle under load case a goes through the node's bytes path as three-topic
samples and as desired_trajectory chunks, on a model whose leg-1 peak force is set just
below the circle's peak. Every sample is still published, with the bytes of the model
without limits; the count of flagged samples equals the count of samples whose leg-1
force exceeds the limit in the core's own batch (``inverse_dynamics_batch``), and
/diagnostics warns and names the leg, the value and the limit.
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
LOAD = paper.LOAD_CASES['a']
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
    plain = BytesProcessor(default_model(), PipelineConfig(wrench_timeout=0.0))
    watched = BytesProcessor(_limited(peak_force=[limit]), PipelineConfig(wrench_timeout=0.0))
    assert not watched.fast
    assert plain.fast == lane.available()
    reporter = DiagnosticsReporter()
    assert _three_topic(watched) == _three_topic(plain)  # the same bytes: flags, not rejections
    stats = watched.stats()
    assert stats.computed == len(TIMES) and not stats.rejected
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
    assert shown['fast_lane'] == 'off (drive limits are set)'
    assert 'samples_over_limits' not in dict(DiagnosticsReporter().report(plain.stats()).values)


@pytest.mark.parametrize('chunk', [1, 10, 50])
def test_trajectory_points_are_counted_as_the_samples_are(chunk: int) -> None:
    """Chunks of 1, 10 (one by one) or 50 points (the batch form): the samples' count."""
    peak, leg1 = _peak_leg1()
    limit = 0.999 * peak
    model = _limited(peak_force=[limit])
    proc = BytesProcessor(model, PipelineConfig(wrench_timeout=0.0))
    frame = PipelineConfig().platform_frame
    proc.handle(topics.EXTERNAL_WRENCH,
                _bytes(wrench_message(TYPES, _stamp(0), frame, LOAD.force, LOAD.moment)))
    x, xd, xdd = STATES
    for start in range(0, len(TIMES), chunk):
        part = slice(start, start + chunk)
        tfs = np.array([_stamp(i) - _stamp(start) for i in range(len(TIMES))[part]])
        msg = task_trajectory_message(TYPES, model, _stamp(start), 'base', 'platform', tfs,
                                      x[part], xd[part], xdd[part])
        assert proc.handle(topics.DESIRED_TRAJECTORY, _bytes(msg))  # published
    stats = proc.stats()
    assert stats.computed == len(TIMES)
    assert stats.samples_over_limits == int((leg1 > limit).sum())


def test_a_new_limit_restarts_the_counts_and_no_limit_brings_the_lane_back() -> None:
    peak, _ = _peak_leg1()
    proc = BytesProcessor(_limited(peak_force=[0.5 * peak]), PipelineConfig(wrench_timeout=0.0))
    _three_topic(proc)
    assert proc.stats().samples_over_limits > 0
    proc.reconfigure(_limited(speed=[10.0]), PipelineConfig(wrench_timeout=0.0))
    assert dict(proc.stats().limits)['limits: samples over a limit'] == '0 of 0'
    proc.reconfigure(default_model(), PipelineConfig(wrench_timeout=0.0))
    assert proc.stats().limits == () and proc.fast == lane.available()
