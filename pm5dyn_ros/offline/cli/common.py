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
What the offline console commands share: exit codes and the error-to-message rule.

A user error never ends in a traceback: ``run`` prints ``<prog>: error: <message>`` on
stderr and returns the exit code of the error's kind.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
from pathlib import Path
import sys
from typing import Any, Callable, List, Optional, Sequence, TextIO

from pm5dyn_ros.core import default_model, Model, model_from_yaml, ModelError, Pm5dynError
from pm5dyn_ros.core.monitor_config import MonitorParameterError
from pm5dyn_ros.ident.regressor import IdentificationError, IdentificationErrorCode
from pm5dyn_ros.offline.bagio import CorruptBagError, MessageTypeError, MissingTopicError
from pm5dyn_ros.offline.bagio import NotABagError, OutputExistsError
from pm5dyn_ros.offline.bagtopics import RemapError
from pm5dyn_ros.offline.input_bag import TrajectoryError
from pm5dyn_ros.offline.limits_report import LimitsReport
from pm5dyn_ros.offline.monitor import MonitorDataError
from pm5dyn_ros.offline.plots import PlotError
from pm5dyn_ros.offline.rosbags_api import MissingDependencyError
from pm5dyn_ros.pipeline import ConfigError, PipelineConfig


class ExitCode(enum.IntEnum):
    """Exit codes of the offline commands (docs/offline.md, "Errors and exit codes")."""

    OK = 0
    USAGE = 2            # bad command line (argparse), bad option value or remap
    INPUT = 3            # input is not a bag, lacks a topic, or has a wrong message type
    CORRUPT = 4          # input bag damaged; what was computed before the damage is kept
    OUTPUT = 5           # output exists (no --force) or cannot be written
    PARAMETERS = 6       # the --params file is unreadable, describes an invalid model, or
    #                      (monitor) holds a bad monitor parameter
    DEPENDENCY = 7       # a Python package the tool needs (rosbags, cvxpy) is not installed
    DATA = 8             # identification: NaN, samples the model cannot compute, too few;
    #                      monitor: no joint state gives an estimate
    NOT_EXCITED = 9      # identification: the data do not excite some base parameters
    FIT = 10             # identification: the consistent fit failed or gives no valid model
    FAULT = 11           # closed loop: a simulated run faulted (diverged); outputs written
    LIMITS = 12          # a drive limit (model.limits) is exceeded; outputs written
    INTERRUPTED = 130    # Ctrl-C


#: The exit code of each identification failure (BAD_INPUT: the data's form, as INPUT).
_IDENTIFICATION = {
    IdentificationErrorCode.BAD_INPUT: ExitCode.INPUT,
    IdentificationErrorCode.NAN_IN_DATA: ExitCode.DATA,
    IdentificationErrorCode.INVALID_SAMPLES: ExitCode.DATA,
    IdentificationErrorCode.TOO_FEW_SAMPLES: ExitCode.DATA,
    IdentificationErrorCode.ILL_CONDITIONED: ExitCode.NOT_EXCITED,
    IdentificationErrorCode.NOT_CONVERGED: ExitCode.FIT,
    IdentificationErrorCode.INCONSISTENT_MODEL: ExitCode.FIT,
    IdentificationErrorCode.MISSING_DEPENDENCY: ExitCode.DEPENDENCY,
}


def exit_code(exc: BaseException) -> ExitCode:
    """Return the exit code for an error raised by the offline tools."""
    if isinstance(exc, IdentificationError):
        return _IDENTIFICATION[exc.code]
    if isinstance(exc, MissingDependencyError):
        return ExitCode.DEPENDENCY
    if isinstance(exc, MonitorDataError):
        return ExitCode.DATA
    if isinstance(exc, CorruptBagError):
        return ExitCode.CORRUPT
    if isinstance(exc, (NotABagError, MissingTopicError, MessageTypeError)):
        return ExitCode.INPUT
    if isinstance(exc, (OutputExistsError, PlotError, OSError)):
        return ExitCode.OUTPUT
    if isinstance(exc, (ModelError, MonitorParameterError)):
        return ExitCode.PARAMETERS
    if isinstance(exc, (RemapError, TrajectoryError)):
        return ExitCode.USAGE
    return ExitCode.INPUT


def add_pairing_options(p: argparse.ArgumentParser, what: str) -> None:
    """Add the node's frame, stamp-pairing and wrench options (``what`` is paired)."""
    d = PipelineConfig()
    p.add_argument('--base-frame', default=d.base_frame, help='base frame id (%(default)s)')
    p.add_argument('--platform-frame', default=d.platform_frame,
                   help='platform frame id (%(default)s)')
    p.add_argument('--sync-tolerance', type=float, default=d.sync_tolerance, metavar='S',
                   help=f'pairing tolerance of the stamps of {what} in s (%(default)g: exact)')
    p.add_argument('--wrench-timeout', type=float, default=d.wrench_timeout, metavar='S',
                   help='age in s after which a wrench no longer applies (%(default)g)')


def add_limit_options(p: argparse.ArgumentParser) -> None:
    """Add ``--rms-window``: the window of the RMS force against the drives' limits."""
    p.add_argument('--rms-window', type=float, metavar='S',
                   help='window in s of the RMS force against model.limits.rms_force '
                   '(default: model.limits.rms_window of --params; 0 = the whole run)')


def limits_model(p: argparse.ArgumentParser, params: Optional[Path],
                 rms_window: Optional[float]) -> Model:
    """Return the model of ``--params`` (or the default) with ``--rms-window``, or exit 2."""
    model = model_from_yaml(params) if params else default_model()
    if rms_window is None:
        return model
    if not (rms_window >= 0.0 and rms_window < float('inf')):
        p.error(f'--rms-window {rms_window!r}: must be a finite time >= 0 s')
    return dataclasses.replace(model, limits=dataclasses.replace(model.limits,
                                                                 rms_window=rms_window))


def limits_verdict(prog: str, report: Optional[LimitsReport], err: TextIO) -> ExitCode:
    """Return LIMITS (saying so on ``err``) when ``report`` has a limit exceeded, else OK."""
    if report is None or report.inside:
        return ExitCode.OK
    err.write(f'{prog}: a drive limit is exceeded (exit code {int(ExitCode.LIMITS)}); '
              f'time-scaling factor: {report.scale.text()}\n')
    return ExitCode.LIMITS


def pairing_config(p: argparse.ArgumentParser, args: argparse.Namespace,
                   **more: Any) -> PipelineConfig:
    """Return the PipelineConfig of ``add_pairing_options`` (and ``more``), or exit 2."""
    try:
        return PipelineConfig().updated({
            'base_frame': args.base_frame, 'platform_frame': args.platform_frame,
            'sync_tolerance': args.sync_tolerance, 'wrench_timeout': args.wrench_timeout,
            **more})
    except ConfigError as exc:
        p.error(str(exc))
        raise  # not reached: error() exits


def run(prog: str, main: Callable[[List[str]], int], argv: Optional[Sequence[str]] = None,
        stderr: Optional[TextIO] = None) -> int:
    """Run ``main(argv)``; turn the package's errors into a message and an exit code."""
    err = stderr or sys.stderr
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        return main(args)
    except KeyboardInterrupt:
        err.write(f'\n{prog}: interrupted\n')
        return ExitCode.INTERRUPTED
    except (Pm5dynError, OSError) as exc:
        err.write(f'{prog}: error: {_message(exc)}\n')
        return exit_code(exc)


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        return f'{exc.filename}: {exc.strerror or exc}'
    return str(exc)
