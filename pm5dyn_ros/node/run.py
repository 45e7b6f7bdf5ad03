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
The shared ``main`` of the package's rclpy executables: spin, stop cleanly, fail in one line.

rclpy's own signal handler shuts the context down from the signal, which can happen
while the executor builds its next wait set; ``rclpy.spin`` then raises ``RCLError``
("the given context is not valid") and Ctrl-C ends in a traceback. So the executables
install no rclpy signal handler: SIGINT and SIGTERM only set a flag, the executor spins
in steps of at most ``STEP_S`` and stops at the flag, and the node and context are torn
down in order (exit 0). Invalid parameters end in one line on stderr and exit 1.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Callable, List, Optional

from pm5dyn_ros.core.errors import Pm5dynError
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

#: Longest wait of one executor step (s): the latency of a Ctrl-C.
STEP_S = 0.1


def run(make_node: Callable[[], Node], name: str, args: Optional[List[str]] = None) -> None:
    """
    Create the node with ``make_node`` and spin it until SIGINT / SIGTERM.

    Exits 1 with ``name: <error>`` when the node cannot start (a ``Pm5dynError``: bad
    parameters), 0 after a signal.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node: Optional[Node] = None
    executor = SingleThreadedExecutor()
    code = 0
    try:
        node = make_node()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=STEP_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Pm5dynError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        code = 1
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if code:
        sys.exit(code)
