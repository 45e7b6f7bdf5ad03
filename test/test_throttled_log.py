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
``node.throttled_log``: one line per key and period, decided before the logger is called.

The nodes log every rejection and warning through it, because rclpy's own throttle costs
about 290 us a call even when it prints nothing. The last test runs it on a real rclpy
logger and skips where rclpy is missing.
"""

import ast
import math
import os
from typing import List, Tuple

from pm5dyn_ros.node.throttled_log import ThrottledLog
import pytest

NODE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'pm5dyn_ros', 'node')


class Lines:
    """A logger that keeps what it is asked to print, and a clock the test sets."""

    def __init__(self) -> None:
        self.lines: List[Tuple[str, str]] = []
        self.now = 100.0

    def warning(self, text: str) -> None:
        self.lines.append(('warning', text))

    def error(self, text: str) -> None:
        self.lines.append(('error', text))

    def clock(self) -> float:
        return self.now


def test_the_first_line_at_once_then_one_a_period_from_the_last_printed() -> None:
    out = Lines()
    log = ThrottledLog(out, 1.0, out.clock)
    printed = []
    for step in range(40):  # every 0.1 s for 4 s
        out.now = 100.0 + 0.1 * step
        before = len(out.lines)
        log.warning('expired', f'line {step}')
        if len(out.lines) > before:
            printed.append(step)
    assert printed[0] == 0  # at once, as rclpy's throttle prints its first call
    assert all(b - a in (10, 11) for a, b in zip(printed, printed[1:]))  # float steps
    assert len(printed) == 4
    assert out.lines[0] == ('warning', 'line 0')


def test_keys_are_throttled_apart_and_levels_go_to_their_method() -> None:
    out = Lines()
    log = ThrottledLog(out, 1.0, out.clock)
    log.warning(1, 'yaw')
    log.error(2, 'refused')
    log.warning(1, 'yaw again')  # same key, same instant: dropped
    log.error(2, 'refused again')
    log.warning('lost', 'lost')
    assert out.lines == [('warning', 'yaw'), ('error', 'refused'), ('warning', 'lost')]
    out.now += 1.0  # a whole period later: due again, each key
    log.error(2, 'refused later')
    log.warning(1, 'yaw later')
    assert out.lines[3:] == [('error', 'refused later'), ('warning', 'yaw later')]


def test_due_starts_the_period_only_when_it_says_yes() -> None:
    out = Lines()
    log = ThrottledLog(out, 0.5, out.clock)
    assert log.due('state')
    out.now += 0.4
    assert not log.due('state')  # a dropped line does not restart the period
    out.now += 0.1
    assert log.due('state')
    assert ThrottledLog(out, 0.0, out.clock).due('k') and not out.lines


@pytest.mark.parametrize('period', [-1.0, math.nan])
def test_a_period_that_is_not_a_duration_is_refused_by_value(period: float) -> None:
    with pytest.raises(ValueError, match=r'period_s must be >= 0 s, got (-1.0|nan)'):
        ThrottledLog(Lines(), period)


def test_no_node_calls_rclpys_throttle() -> None:
    """Each ``throttle_duration_sec=`` in a node would cost ~290 us per call again."""
    calls = []
    for name in sorted(os.listdir(NODE_DIR)):
        if name.endswith('.py'):
            with open(os.path.join(NODE_DIR, name), encoding='utf-8') as f:
                tree = ast.parse(f.read())
            calls += [(name, node.lineno) for node in ast.walk(tree)
                      if isinstance(node, ast.Call)
                      and any(k.arg == 'throttle_duration_sec' for k in node.keywords)]
    assert len([n for n in os.listdir(NODE_DIR) if n.endswith('_node.py')]) >= 3
    assert calls == []


def test_a_real_rclpy_logger_prints_through_it() -> None:
    rclpy = pytest.importorskip('rclpy')
    logger = rclpy.logging.get_logger('pm5dyn_throttled_log_test')
    log = ThrottledLog(logger, 1.0)
    log.warning('k', 'pm5dyn throttled-log test: a warning (printed once)')
    log.warning('k', 'pm5dyn throttled-log test: dropped')
    log.error('e', 'pm5dyn throttled-log test: an error (printed once)')
    assert not log.due('k') and not log.due('e')
