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
The replay's batch path computes what the live path computes, rejections included.

The live node computes each three-topic sample when it completes (``process``); the
replay and the identification pair the same parts, take the wrench that applies when a
sample completes, and compute many samples with one batch call (``process_samples``).
On the same stream of decoded parts and wrenches (the paper's circle, every sample rule
and input rule broken at random, wrenches fresh, expired and in either frame, parts
duplicated, late or missing) both must give, sample by sample, the same result rows
(bit for bit), the same rejection codes and texts, and the same counters.
"""

import dataclasses
from typing import Any, Callable, Dict, List, Tuple

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec.values import StampedValues
from pm5dyn_ros.core import default_model
from pm5dyn_ros.core.kinematics import platform_rows_from_task
from pm5dyn_ros.pipeline import DynamicsEngine, PipelineConfig
from pm5dyn_ros.pipeline.pairing import ACCEL, POSE, TWIST

MODEL = default_model()
TIMES = np.arange(300) / 1000.0
ROWS = platform_rows_from_task(MODEL, *paper.circle_trajectory(TIMES))
LOAD = paper.LOAD_CASES['b']
WRENCH = tuple(LOAD.force) + tuple(LOAD.moment)
MS = 1_000_000
Event = Tuple[str, StampedValues]
#: How a drawn motion row is broken (or not): every input and sample rule.
BREAKS = {
    'none': lambda r: None,
    'nan': lambda r: r.__setitem__(8, float('nan')),
    'inf pose': lambda r: r.__setitem__(1, float('inf')),
    'zero quaternion': lambda r: r.__setitem__(slice(3, 7), 0.0),
    'unnormalised': lambda r: r.__setitem__(slice(3, 7), r[3:7] * 1.01),
    'within tolerance': lambda r: r.__setitem__(slice(3, 7), r[3:7] * (1 + 5e-4)),
    'euler singularity': lambda r: r.__setitem__(slice(3, 7), (0.0, np.sqrt(0.5), 0.0,
                                                               np.sqrt(0.5))),
    'stroke limit': lambda r: r.__setitem__(2, r[2] + 0.4),
    'yaw rate': lambda r: r.__setitem__(12, r[12] + 0.01),
}


@st.composite
def streams(draw: Any) -> List[Event]:
    """Return a stream of decoded parts and wrenches, in arrival order."""
    events: List[Event] = []
    for i in range(draw(st.integers(1, 40))):
        stamp = (i + 1) * MS
        if draw(st.integers(0, 3)) == 0:
            frame = draw(st.sampled_from(['platform', 'base', 'world']))
            values = WRENCH if draw(st.booleans()) else tuple(-v for v in WRENCH)
            if draw(st.integers(0, 9)) == 0:
                values = (float('nan'),) + values[1:]
            events.append(('wrench', StampedValues(stamp - draw(st.sampled_from([0, 1, MS])),
                                                   frame, values)))
        row = ROWS[draw(st.integers(0, len(ROWS) - 1))].copy()
        BREAKS[draw(st.sampled_from(sorted(BREAKS)))](row)
        frames = ['base'] * 3
        if draw(st.integers(0, 9)) == 0:
            frames[draw(st.integers(0, 2))] = 'world'
        parts = [(POSE, StampedValues(stamp, frames[0], tuple(row[0:7].tolist()))),
                 (TWIST, StampedValues(stamp, frames[1], tuple(row[7:13].tolist()))),
                 (ACCEL, StampedValues(stamp, frames[2], tuple(row[13:19].tolist())))]
        order = draw(st.permutations(range(3)))
        kept = draw(st.sampled_from([3, 3, 3, 2]))  # now and then a part goes missing
        events += [parts[k] for k in order[:kept]]
        if draw(st.integers(0, 9)) == 0:
            events.append(parts[order[0]])  # a duplicate (or a late part)
    return events


def counters(proc: DynamicsEngine) -> Dict[str, Any]:
    """
    Every counter but the compute times (the batch path does not time samples).

    The last rejection (text and code) and warning are left out too: a batch counts its
    samples' rejections after the wrenches that arrived meanwhile (the texts and codes
    themselves are compared sample by sample).
    """
    snap = dataclasses.asdict(proc.stats())
    for name in ('compute_time_us', 'trajectory_time_us', 'last_rejection',
                 'last_rejection_code', 'last_warning'):
        del snap[name]
    return {k: (repr(v) if isinstance(v, float) else v) for k, v in snap.items()}


def feed(proc: DynamicsEngine, events: List[Event], out: List[Any],
         completed: Callable[[Any], None]) -> None:
    """Add the events to ``proc`` (wrench outcomes into ``out``), samples to ``completed``."""
    for kind, part in events:
        if kind == 'wrench':
            out.append(('wrench', part.stamp_ns, proc.add_wrench(part)))
            continue
        sample = proc.pair(kind, part)
        if sample is not None:
            completed(sample)
    proc.flush()


def live(config: PipelineConfig, events: List[Event]) -> Tuple[DynamicsEngine, List[Any]]:
    """Compute each sample when it completes: (stamp, result row or rejection)."""
    proc = DynamicsEngine(MODEL, config)
    out: List[Any] = []

    def process(sample: Any) -> None:
        outcome = proc.process(sample)
        if outcome.rejection is not None:
            out.append((outcome.stamp_ns, outcome.rejection.code, outcome.rejection.message))
        else:
            out.append((outcome.stamp_ns, outcome.computed.rows[0].tobytes()))

    feed(proc, events, out, process)
    return proc, out


def batch(config: PipelineConfig, events: List[Event], chunk: int
          ) -> Tuple[DynamicsEngine, List[Any]]:
    """Pair as the replay does, computing ``chunk`` samples per batch call."""
    proc = DynamicsEngine(MODEL, config)
    out: List[Any] = []
    samples: List[Any] = []
    wrenches: List[Any] = []

    def compute() -> None:
        if samples:
            result = proc.process_samples(samples, wrenches)
            refused = {r.index: r for r in result.rejections}
            for i, sample in enumerate(samples):
                if i in refused:
                    out.append((sample.stamp_ns, refused[i].code, refused[i].message))
                else:
                    assert result.good[i]
                    out.append((sample.stamp_ns, result.computed.rows[i].tobytes()))
        samples.clear()
        wrenches.clear()

    def collect(sample: Any) -> None:
        samples.append(sample)
        wrenches.append(proc.take_wrench(sample.stamp_ns))
        if len(samples) >= chunk:
            compute()

    feed(proc, events, out, collect)
    compute()
    return proc, out


SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@SETTINGS
@given(events=streams(), chunk=st.sampled_from([1, 3, 4096]),
       config=st.builds(PipelineConfig, strict_yaw=st.booleans(),
                        wrench_timeout=st.sampled_from([0.0, 0.0015, 100.0]),
                        sync_tolerance=st.sampled_from([0.0, 0.0005])))
def test_process_samples_equals_process(events: List[Event], chunk: int,
                                        config: PipelineConfig) -> None:
    """Sample by sample: the same result bytes, rejection codes and texts, counters."""
    live_proc, live_out = live(config, events)
    batch_proc, batch_out = batch(config, events, chunk)
    assert sorted(batch_out, key=repr) == sorted(live_out, key=repr)
    assert counters(batch_proc) == counters(live_proc)


def test_the_stream_breaks_every_rule() -> None:
    """The circle with each break once: every rejection code shows up in both paths."""
    events: List[Event] = [('wrench', StampedValues(0, 'platform', WRENCH))]
    for i, name in enumerate(sorted(BREAKS)):
        row = ROWS[10 * i].copy()
        BREAKS[name](row)
        stamp = (i + 1) * MS
        events += [(POSE, StampedValues(stamp, 'base', tuple(row[0:7].tolist()))),
                   (TWIST, StampedValues(stamp, 'base', tuple(row[7:13].tolist()))),
                   (ACCEL, StampedValues(stamp, 'base', tuple(row[13:19].tolist())))]
    config = PipelineConfig(strict_yaw=True, wrench_timeout=100.0)
    live_proc, live_out = live(config, events)
    batch_proc, batch_out = batch(config, events, 4096)
    assert sorted(batch_out, key=repr) == sorted(live_out, key=repr)
    assert counters(batch_proc) == counters(live_proc)
    assert sorted(live_proc.stats().rejected) == [
        'euler_singularity', 'invalid_input', 'stroke_limit', 'unnormalized_quaternion',
        'yaw_disagreement', 'zero_quaternion']
    assert live_proc.stats().computed == 2  # 'none' and 'within tolerance'
