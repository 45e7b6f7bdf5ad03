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
"""Stamp pairing of pose/twist/accel and the external-wrench rule."""

import itertools

from hypothesis import given, settings, strategies as st
import numpy as np
from pm5dyn_ros.core import WrenchFrame
from pm5dyn_ros.pipeline.pairing import ACCEL, KINDS, POSE, StampSynchronizer, TWIST
from pm5dyn_ros.pipeline.wrench import AppliedWrench, WrenchState, WrenchTracker
import pytest


def _feed(sync, parts):
    out = []
    for kind, stamp in parts:
        s = sync.add(kind, stamp, (kind, stamp))
        if s is not None:
            out.append(s)
    return out


def test_in_order_stream_pairs_every_sample():
    sync = StampSynchronizer()
    parts = [(k, t) for t in range(0, 50, 10) for k in KINDS]
    samples = _feed(sync, parts)
    assert [s.stamp_ns for s in samples] == [0, 10, 20, 30, 40]
    for s in samples:
        assert s.pose == (POSE, s.stamp_ns) and s.twist == (TWIST, s.stamp_ns)
        assert s.accel == (ACCEL, s.stamp_ns)
    assert sync.counters.paired == 5 and sync.pending == 0


def test_topics_interleaved_per_topic_order():
    sync = StampSynchronizer()
    parts = [(POSE, 1), (POSE, 2), (TWIST, 1), (TWIST, 2), (ACCEL, 1), (ACCEL, 2)]
    assert [s.stamp_ns for s in _feed(sync, parts)] == [1, 2]
    assert sync.counters.dropped_incomplete == 0


def test_exact_matching_never_mixes_neighbouring_stamps():
    sync = StampSynchronizer(tolerance_ns=0)
    samples = _feed(sync, [(POSE, 100), (TWIST, 101), (ACCEL, 100)])
    assert samples == [] and sync.pending == 2


def test_tolerance_pairs_nearby_stamps_with_pose_stamp():
    sync = StampSynchronizer(tolerance_ns=5)
    samples = _feed(sync, [(TWIST, 98), (POSE, 100), (ACCEL, 103)])
    assert len(samples) == 1 and samples[0].stamp_ns == 100
    assert samples[0].twist == (TWIST, 98)


def test_incomplete_sample_dropped_when_newer_completes():
    sync = StampSynchronizer()
    samples = _feed(sync, [(POSE, 1), (TWIST, 1), (POSE, 2), (TWIST, 2), (ACCEL, 2)])
    assert [s.stamp_ns for s in samples] == [2]
    assert sync.counters.dropped_incomplete == 1 and sync.pending == 0


def test_bounded_queue_drops_oldest():
    sync = StampSynchronizer(queue_size=3)
    _feed(sync, [(POSE, t) for t in range(5)])
    assert sync.pending == 3 and sync.counters.dropped_incomplete == 2
    samples = _feed(sync, [(TWIST, 0), (ACCEL, 0), (TWIST, 4), (ACCEL, 4)])
    assert [s.stamp_ns for s in samples] == [4]
    assert sync.counters.dropped_incomplete == 4  # 0 and 1 by overflow, 2 and 3 by 4
    assert sync.counters.out_of_order == 2  # the parts of the given-up sample 0


def test_duplicates_counted_first_wins():
    sync = StampSynchronizer()
    sync.add(POSE, 5, 'first')
    assert sync.add(POSE, 5, 'second') is None
    sync.add(TWIST, 5, 't')
    s = sync.add(ACCEL, 5, 'a')
    assert s.pose == 'first'
    assert sync.add(ACCEL, 5, 'again') is None
    assert sync.counters.duplicates == 2 and sync.counters.paired == 1
    assert sync.pending == 0


def test_out_of_order_part_after_newer_sample_ignored():
    sync = StampSynchronizer()
    _feed(sync, [(k, 20) for k in KINDS])
    assert _feed(sync, [(k, 10) for k in KINDS]) == []
    assert sync.counters.out_of_order == 3 and sync.pending == 0


def test_out_of_order_within_pending_is_fine():
    sync = StampSynchronizer()
    parts = [(POSE, 2), (POSE, 1), (TWIST, 1), (ACCEL, 1), (TWIST, 2), (ACCEL, 2)]
    assert [s.stamp_ns for s in _feed(sync, parts)] == [1, 2]


def test_flush_counts_pending():
    sync = StampSynchronizer()
    _feed(sync, [(POSE, 1), (TWIST, 2)])
    assert sync.flush() == 2 and sync.pending == 0
    assert sync.counters.dropped_incomplete == 2


def test_invalid_arguments():
    with pytest.raises(ValueError):
        StampSynchronizer(tolerance_ns=-1)
    with pytest.raises(ValueError):
        StampSynchronizer(queue_size=0)
    with pytest.raises(ValueError):
        StampSynchronizer().add('wrench', 0, None)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(KINDS), st.integers(0, 8)), max_size=60),
       st.integers(1, 6))
def test_properties_any_arrival_order(parts, queue_size):
    """Emitted samples are unmixed, strictly increasing, and every part is accounted."""
    sync = StampSynchronizer(queue_size=queue_size)
    samples = _feed(sync, parts)
    stamps = [s.stamp_ns for s in samples]
    assert stamps == sorted(set(stamps))
    for s in samples:
        assert s.pose == (POSE, s.stamp_ns) and s.twist == (TWIST, s.stamp_ns)
        assert s.accel == (ACCEL, s.stamp_ns)
    assert sync.pending <= queue_size
    c = sync.counters
    assert c.paired == len(samples)
    sync.flush()
    assert c.duplicates + c.out_of_order <= len(parts)


def test_all_permutations_of_one_sample_complete_once():
    for order in itertools.permutations(KINDS):
        sync = StampSynchronizer()
        assert len(_feed(sync, [(k, 7) for k in order])) == 1


# ----------------------------------------------------------------------- wrench tracker

def test_wrench_none_before_any():
    tr = WrenchTracker(timeout_ns=100)
    assert tr.take(5).state is WrenchState.NONE
    tr.add(10, 'w10')
    assert tr.take(5).state is WrenchState.NONE  # later than the sample: not applied


def test_wrench_latest_not_later_than_sample():
    tr = WrenchTracker(timeout_ns=100)
    for t in (10, 20, 30):
        tr.add(t, f'w{t}')
    look = tr.take(25)
    assert look.state is WrenchState.FRESH and look.wrench == 'w20'
    assert look.stamp_ns == 20 and look.age_ns == 5
    assert tr.take(30).wrench == 'w30'


def test_wrench_expires_to_zero_with_flag():
    tr = WrenchTracker(timeout_ns=100)
    tr.add(0, 'w0')
    assert tr.take(100).state is WrenchState.FRESH
    look = tr.take(101)
    assert look.state is WrenchState.EXPIRED and look.wrench is None and look.age_ns == 101
    tr.add(150, 'w150')
    assert tr.take(160).wrench == 'w150'


def test_wrench_out_of_order_and_duplicate_stamps():
    tr = WrenchTracker(timeout_ns=1000)
    tr.add(30, 'a30')
    tr.add(10, 'a10')
    tr.add(30, 'b30')
    assert tr.take(15).wrench == 'a10'
    assert tr.take(35).wrench == 'b30'


def test_wrench_history_bounded():
    tr = WrenchTracker(timeout_ns=10**9, history=3)
    for t in range(10):
        tr.add(t, t)
    assert tr.take(100).wrench == 9
    assert tr.take(100).state is WrenchState.FRESH
    with pytest.raises(ValueError):
        WrenchTracker(timeout_ns=-1)


def test_lookup_of_many_stamps_equals_one_at_a_time():
    """take_times (a trajectory's points) follows the rule of take for every stamp."""
    wrenches = {t: AppliedWrench(WrenchFrame.PLATFORM if t % 20 else WrenchFrame.BASE,
                                 (float(t), 0.0, 0.0), (0.0, float(-t), 1.0))
                for t in (10, 20, 30, 55)}
    stamps = np.array([5, 10, 12, 29, 30, 31, 54, 200, 400])
    for timeout in (0, 15, 1000):
        many = WrenchTracker(timeout_ns=timeout)
        for t, w in wrenches.items():
            many.add(t, w)
        batch = many.take_times(stamps)
        for i, stamp in enumerate(stamps.tolist()):
            one = WrenchTracker(timeout_ns=timeout)
            for t, w in wrenches.items():
                one.add(t, w)
            look = one.take(stamp)
            assert batch.expired[i] == (look.state is WrenchState.EXPIRED), (timeout, stamp)
            if look.state is WrenchState.FRESH:
                assert tuple(batch.force[i]) == look.wrench.force
                assert tuple(batch.moment[i]) == look.wrench.moment
                assert batch.in_platform[i] == (look.wrench.frame is WrenchFrame.PLATFORM)
            else:
                assert not batch.force[i].any() and not batch.moment[i].any()
            if look.state is WrenchState.EXPIRED:
                assert batch.wrench_stamp_ns[i] == look.stamp_ns
                assert batch.age_ns[i] == look.age_ns


def test_uniform_and_expired_windows_follow_take_at_every_stamp():
    """take_uniform gives a load and take_expired a lookup only when take agrees at each stamp."""
    wrenches = {t: AppliedWrench(WrenchFrame.PLATFORM, (float(t), 0.0, 0.0), (0.0, 0.0, 1.0))
                for t in (10, 20, 30, 55)}

    def tracker(timeout):
        tr = WrenchTracker(timeout_ns=timeout)
        for t, w in wrenches.items():
            tr.add(t, w)
        return tr

    seen = {'uniform': 0, 'expired': 0, 'neither': 0}
    for timeout in (0, 3, 15, 1000):
        for first in range(0, 70, 3):
            for last in (first, first + 2, first + 9, first + 30):
                looks = [tracker(timeout).take(t) for t in range(first, last + 1)]
                load = tracker(timeout).take_uniform(first, last)
                expired = tracker(timeout).take_expired(first, last)
                if load is not None:
                    seen['uniform'] += 1
                    assert all(look.state is not WrenchState.EXPIRED
                               and look.wrench == looks[0].wrench for look in looks)
                    assert expired is None  # a window is one or the other, never both
                elif expired is not None:
                    seen['expired'] += 1
                    assert all(look.state is WrenchState.EXPIRED
                               and look.stamp_ns == expired.stamp_ns for look in looks)
                    assert expired == looks[0]
                else:
                    seen['neither'] += 1
                    assert len({(look.state, look.stamp_ns) for look in looks}) > 1
    assert min(seen.values()) > 10, seen  # every kind of window was tried
