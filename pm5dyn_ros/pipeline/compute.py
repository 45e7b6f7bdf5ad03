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
Computing validated samples and judging the results: the shared core of every input.

``compute`` projects N commanded platform motions onto the task coordinates and runs the
inverse dynamics (two kernel calls: ``task_rows_from_platform`` and ``solve_rows``), so a
three-topic sample, a point of a one-point desired_trajectory message, a chunk and a
replay batch all go through the same code. ``judge`` applies the sample rules (Euler
singularity, the core's status, the yaw rule) to the results, and ``compute_batch`` does
both for N samples with their external wrenches and counts the warnings. One sample is
the case N = 1: there is no second, float form of a rule here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.codec.values import ORIENTATION
from pm5dyn_ros.core import DynamicsResult, kernel, Model
from pm5dyn_ros.core.dynamics import solve_motions
from pm5dyn_ros.core.limit_monitor import LimitMonitor
from pm5dyn_ros.core.result import MEANINGLESS, package_row, package_rows
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.counters import Counters
from pm5dyn_ros.pipeline.rules import (
    euler_defined, euler_rejection, FieldNames, Notice, Rejection, status_rejection,
    yaw_disagrees, yaw_text,
)
from pm5dyn_ros.pipeline.wrench import WrenchBatch, WrenchLookup

_STATUS = kernel.COLUMN['status']
_GAMMA, _GAMMA_D = kernel.COLUMN['gamma'], kernel.COLUMN['gamma_d']
_L, _LD, _LDD, _F = (slice(kernel.COLUMN[name], kernel.COLUMN[name] + 5)
                     for name in ('l', 'ld', 'ldd', 'f'))
_TAU_C = kernel.COLUMN['tau_c']
# The columns a sample's judgement and geometry read, from the stroke margins to the
# status (one short slice to floats instead of the whole row), and their offsets in it.
_TAIL = slice(kernel.COLUMN['stroke_margin'], kernel.OUTPUT_WIDTH)
_T_MARGIN = slice(0, 5)
_T_STATUS, _T_GAMMA, _T_GAMMA_D, _T_COND = (kernel.COLUMN[name] - _TAIL.start for name in
                                            ('status', 'gamma', 'gamma_d', 'cond'))
_ONE_GOOD = np.ones(1, dtype=bool)  # ``BatchOutcome.good`` of one accepted sample
_ONE_GOOD.flags.writeable = False
#: Below this many published samples, the limits are counted sample by sample.
SMALL_BATCH = 16
_new = tuple.__new__  # a NamedTuple of a tuple, without its __new__'s argument parsing


class Computed(NamedTuple):
    """
    N samples computed together (a NamedTuple: one is made per sample at 1 kHz).

    ``task`` (N, 17): x (5), xd (5), xdd (5), commanded yaw and yaw rate
    (``kinematics.task_rows_from_platform``); ``rows`` (N, 44): the core's result rows
    (``kernel.OUTPUT_LAYOUT``).
    """

    task: np.ndarray
    rows: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """Return the task states (N, 5) the core saw."""
        return self.task[:, 0:5]

    def result(self) -> DynamicsResult:
        """Return every sample as a batch ``DynamicsResult``."""
        return package_rows(self.rows)

    def outputs(self, keep: Optional[Sequence[int]] = None) -> Tuple[np.ndarray, ...]:
        """
        Return (l, ld, ldd, f, tau_c) of the samples ``keep`` (default all), unpackaged.

        Views of the result rows (``kernel.OUTPUT_LAYOUT``) for the encoders, without
        building a ``DynamicsResult``: (N, 5) arrays and tau_c (N,).
        """
        rows = self.rows if keep is None or len(keep) == self.rows.shape[0] else \
            self.rows[np.asarray(keep, dtype=np.int64)]
        return (rows[:, _L], rows[:, _LD], rows[:, _LDD], rows[:, _F], rows[:, _TAU_C])

    def result_at(self, i: int) -> DynamicsResult:
        """Return sample ``i`` as a one-sample ``DynamicsResult``."""
        return package_row(self.rows[i])


def compute(model: Model, motions: np.ndarray, wrenches: WrenchBatch) -> Computed:
    """Project and compute N validated motions (N, 19) under their external wrenches."""
    return _new(Computed, solve_motions(model, motions, wrenches.loads))


class Verdict(NamedTuple):
    """What the sample rules say of N computed samples (indices into the batch)."""

    rejections: Dict[int, Rejection]
    yaw_disagreements: List[Tuple[int, str]]  # accepted with the constrained values


def judge(model: Model, config: PipelineConfig, computed: Computed, motions: np.ndarray,
          names: Callable[[int], FieldNames], skip: Optional[Mapping[int, object]] = None
          ) -> Verdict:
    """
    Apply the Euler, status and yaw rules to N computed samples.

    ``names(i)`` names sample i's fields in the texts; samples in ``skip`` (already
    refused) are not judged. With ``strict_yaw`` a yaw disagreement is a rejection.
    """
    task, rows = computed.task, computed.rows
    yaw_tol, rate_tol = config.yaw_tolerance, config.yaw_rate_tolerance
    if task.shape[0] == 1:  # one sample: the rules below on its floats, no array pass
        candidates = [0]
    else:  # the same rules on every row at once pick the samples to look at
        with np.errstate(invalid='ignore'):
            issue = (~euler_defined(task[:, 4]) | (rows[:, _STATUS] != 0)
                     | yaw_disagrees(yaw_tol, rate_tol, task[:, 15], task[:, 16],
                                     rows[:, _GAMMA], rows[:, _GAMMA_D]))
        candidates = np.flatnonzero(issue).tolist()
    rejections: Dict[int, Rejection] = {}
    yaw: List[Tuple[int, str]] = []
    for i in candidates:
        if skip is not None and i in skip:
            continue
        t = task[i].tolist()
        if not euler_defined(t[4]):
            rejections[i] = euler_rejection(names(i), motions[i, ORIENTATION], i)
            continue
        r = rows[i, _TAIL].tolist()
        if r[_T_STATUS]:
            rejections[i] = status_rejection(model, names(i), t[0:5], package_row(rows[i]), i)
            continue
        gamma, gamma_d = r[_T_GAMMA], r[_T_GAMMA_D]
        if not yaw_disagrees(yaw_tol, rate_tol, t[15], t[16], gamma, gamma_d):
            continue
        text = yaw_text(names(i), yaw_tol, rate_tol, t[15], t[16], gamma, gamma_d)
        if config.strict_yaw:
            rejections[i] = Rejection('yaw_disagreement', text + ' (strict_yaw)', i)
        else:
            yaw.append((i, text + ': the constrained values are used'))
    return _new(Verdict, (rejections, yaw))


def warn(counters: Counters, code: str, message: str) -> Notice:
    """Return a Notice and keep its text as the counters' last warning."""
    counters.last_warning = message
    return Notice(code, message)


def expired_notice(counters: Counters, config: PipelineConfig, count: int, stamp_ns: int,
                   first: WrenchLookup) -> Notice:
    """
    Count ``count`` samples whose latest external wrench is too old; return one warning.

    The warning names the first of them, stamped ``stamp_ns``, and its lookup ``first``
    (the expired wrench's stamp and age). One per batch or message: the Python path's
    ``compute_batch`` and the fast lane's answers (``LaneHooks.count_expired``) warn alike.
    """
    counters.wrench_expired += count
    return warn(counters, 'wrench_expired', (
        f'external_wrench: the latest wrench (stamp {first.stamp_ns} ns) is '
        f'{first.age_ns / NS_PER_S:.6g} s older than the sample (stamp {stamp_ns} ns), '
        f'more than wrench_timeout {config.wrench_timeout:g} s: zero wrench applied'))


@dataclass(slots=True)
class SampleOutcome:
    """
    What became of one sample: its computation (if it got that far), or a rejection.

    ``computed`` is None when the sample was refused before computing (a bad value or
    frame); a sample the rules rejected after computing keeps it (``result`` then says
    why, e.g. a negative stroke margin).
    """

    stamp_ns: int
    computed: Optional[Computed] = None
    rejection: Optional[Rejection] = None
    notices: Tuple[Notice, ...] = ()

    @property
    def result(self) -> Optional[DynamicsResult]:
        """Return the one-sample result, or None when the sample was not computed."""
        return None if self.computed is None else self.computed.result_at(0)


class BatchOutcome(NamedTuple):
    """
    What became of N samples computed together (a NamedTuple, as ``Computed``).

    ``good`` (N,) is True for the accepted samples (read only); the others are in
    ``rejections`` (each with its index, in index order).
    """

    times_ns: np.ndarray
    computed: Computed
    good: np.ndarray
    rejections: Tuple[Rejection, ...]
    notices: Tuple[Notice, ...]

    @property
    def x(self) -> np.ndarray:
        """Return the task states (N, 5) the core saw."""
        return self.computed.x


def count_limits(limits: LimitMonitor, counters: Counters, rows: np.ndarray,
                 times_ns: np.ndarray, published: Sequence[int]) -> None:
    """
    Count the ``published`` samples over a drive limit (docs/limits.md §5).

    ``rows`` (N, 44) are the samples' result rows (``kernel.OUTPUT_LAYOUT``: the Python
    path's ``Computed.rows`` or the fast lane's ``Lane.results``), ``times_ns`` (N,)
    their times. Fewer than ``SMALL_BATCH`` samples go one by one
    (``LimitMonitor.sample``, floats: about 12 us each, where ``batch``'s numpy costs
    about 180 us for one); both share one RMS state and count alike.
    """
    if not limits.active or not len(published):
        return
    if len(published) < SMALL_BATCH:
        for i in published:
            row = rows[i].tolist()
            counters.samples_over_limits += limits.sample(
                int(times_ns[i]), row[_F], row[_LD], row[_LDD]) != 0
        return
    keep = np.asarray(published)
    kept = rows[keep]
    bits = limits.batch(np.asarray(times_ns)[keep], kept[:, _F], kept[:, _LD], kept[:, _LDD])
    counters.samples_over_limits += int(np.count_nonzero(bits))


def compute_batch(model: Model, config: PipelineConfig, counters: Counters,
                  motions: np.ndarray, times_ns: np.ndarray, wrenches: WrenchBatch,
                  refused: Mapping[int, Rejection], names: Callable[[int], FieldNames],
                  limits: Optional[LimitMonitor] = None) -> BatchOutcome:
    """
    Compute N samples, judge them and count their warnings (not their rejections).

    ``refused`` are the samples rejected before computing (their motion rows hold a
    stand-in). One expired-wrench notice per batch and one yaw notice per disagreeing
    sample are returned, in that order; the counters count every one. ``limits`` counts
    the accepted samples over a drive limit (docs/limits.md §5): a flag, not a rejection.
    """
    computed = compute(model, motions, wrenches)
    verdict = judge(model, config, computed, motions, names, refused)
    notices: Tuple[Notice, ...] = ()
    expired: Sequence[int] = wrenches.expired_samples
    if expired and refused:
        expired = [i for i in expired if i not in refused]
    if expired:
        notices = (expired_notice(counters, config, len(expired), int(times_ns[expired[0]]),
                                  wrenches.lookups[expired[0]]),)
    if verdict.yaw_disagreements:
        notices += tuple(warn(counters, 'yaw_disagreement', text)
                         for _, text in verdict.yaw_disagreements)
        counters.yaw_warnings += len(verdict.yaw_disagreements)
    bad = {**refused, **verdict.rejections} if refused else verdict.rejections
    n = len(times_ns)
    if n == 1 and not bad:
        good = _ONE_GOOD  # a live sample's usual case: no array to make
    else:
        good = np.empty(n, dtype=bool)
        good.fill(True)  # np.ones costs ten times more for a few samples
    # The latest computed sample's geometry (a rejected one's too: a negative margin or a
    # large condition number is what a monitor wants to see), but none from a pose at the
    # Euler singularity (its angles are undefined) or an unsolvable one.
    last = n - 1
    if bad:
        good[list(bad)] = False
        last = next((i for i in range(n - 1, -1, -1) if i not in refused
                     and (i not in bad or bad[i].code != 'euler_singularity')), -1)
    if last >= 0:
        r = computed.rows[last, _TAIL].tolist()
        if not int(r[_T_STATUS]) & MEANINGLESS:
            counters.note_geometry(r[_T_MARGIN], r[_T_COND])
    if limits is not None and limits.active:
        count_limits(limits, counters, computed.rows, times_ns, np.flatnonzero(good))
    return _new(BatchOutcome, (times_ns, computed, good,
                               tuple(bad[i] for i in sorted(bad)) if bad else (), notices))
