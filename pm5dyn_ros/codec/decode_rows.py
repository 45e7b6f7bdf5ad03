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
Assembly of the trajectory decoder's result (``values.TrajectoryRows``) from its pieces.

``assemble_rows`` turns what the trajectory decoder read (bytes of rows, time
lists, entry counts) into the arrays.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from pm5dyn_ros.codec.cdr_format import doubles_struct
from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.codec.values import MOTION_COLUMNS as ROW_COLUMNS, TrajectoryRows

NAN_ROW = (math.nan,) * ROW_COLUMNS
#: The bytes of a row of NaN (little-endian float64).
NAN_BYTES = doubles_struct(ROW_COLUMNS).pack(*NAN_ROW)


def assemble_rows(stamp_ns: int, frame_id: str, names: Tuple[str, ...], joint: int,
                  chunks: List[Any], secs: List[int], nanosecs: List[int],
                  totals: List[int], missing: List[bool], odd: Dict[int, Tuple[int, ...]],
                  bulk: Optional[Tuple[np.ndarray, ...]]) -> TrajectoryRows:
    """
    Assemble the result of the points read one by one and the ``bulk`` of the rest.

    ``chunks`` are the bytes of the rows of the points read one by one (each row 19
    little-endian float64), ``secs``, ``nanosecs`` and ``totals`` (ns) their times,
    ``odd`` the entry counts of the points that do not have one of everything per joint.
    The arrays are copies, never views of the message.
    """
    k = len(secs)
    rows = np.frombuffer(bytearray().join(chunks), dtype='<f8').reshape(k, ROW_COLUMNS)
    sec = np.array(secs, dtype=np.int64)
    nanosec = np.array(nanosecs, dtype=np.int64)
    ns = np.array(totals, dtype=np.int64)
    miss = np.array(missing, dtype=bool)
    if bulk is not None:
        rest, bulk_sec, bulk_nanosec = bulk
        rows = np.concatenate((rows, rest))
        bulk_sec = bulk_sec.astype(np.int64)
        bulk_nanosec = bulk_nanosec.astype(np.int64)
        sec = np.concatenate((sec, bulk_sec))
        nanosec = np.concatenate((nanosec, bulk_nanosec))
        ns = np.concatenate((ns, bulk_sec * NS_PER_S + bulk_nanosec))
        miss = np.concatenate((miss, np.full(rest.shape[0], joint < 0)))
    entries = np.empty((rows.shape[0], 3), dtype=np.int64)
    entries.fill(len(names))
    for i, counts in odd.items():
        entries[i] = counts
    return TrajectoryRows(stamp_ns, frame_id, names, joint, rows, sec, nanosec, ns, miss,
                          entries)
