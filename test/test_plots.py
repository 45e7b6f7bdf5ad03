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
"""pm5dyn-paper's figures and CSVs: valid PNGs, the columns, and the t = 0 symmetry."""

import csv
from pathlib import Path
import struct

from conftest import requires
import numpy as np
from offline_helpers import run_module
from pm5dyn_ros.offline.csvout import COLUMNS
from pm5dyn_ros.offline.plots import DPI, FIGSIZE, SeriesRecorder
import pytest

pytestmark = requires('rosbags')  # the tools read and write bags


RATE = 100


def png_size(path: Path) -> tuple:
    """Return (width, height) of a PNG, checking its signature and IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    length, kind = struct.unpack('>I4s', data[8:16])
    assert kind == b'IHDR' and length == 13
    assert data[-8:-4] == b'IEND'
    return struct.unpack('>II', data[16:24])


@pytest.fixture(scope='module')
def paper(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('paper')
    r = run_module('paper', '--out', out, '--rate', RATE)
    assert r.returncode == 0, r.stderr
    return out


def read_csv(path: Path) -> tuple:
    with path.open(newline='') as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=np.float64)


@pytest.mark.parametrize('case', ['a', 'b', 'c'])
def test_png_and_csv(paper: Path, case: str) -> None:
    assert png_size(paper / f'paper_{case}.png') == (int(FIGSIZE[0] * DPI),
                                                     int(FIGSIZE[1] * DPI))
    header, data = read_csv(paper / f'paper_{case}.csv')
    assert header == COLUMNS
    assert header[:2] == ['stamp_s', 't_s'] and header[-2:] == ['tau_c_Nm', 'cond']
    assert [h for h in header if h.startswith('f')] == ['f1_N', 'f2_N', 'f3_N', 'f4_N', 'f5_N']
    assert data.shape == (int(np.pi * RATE) + 1, len(COLUMNS))
    assert np.all(np.isfinite(data))
    np.testing.assert_allclose(np.diff(data[:, 1]), 1.0 / RATE, atol=1e-9)


def test_case_a_symmetry_at_t0(paper: Path) -> None:
    header, data = read_csv(paper / 'paper_a.csv')
    row = dict(zip(header, data[0]))
    assert row['t_s'] == 0.0
    assert row['f2_N'] == pytest.approx(row['f5_N'], rel=1e-9)
    assert row['f3_N'] == pytest.approx(row['f4_N'], rel=1e-9)
    assert row['f2_N'] != pytest.approx(row['f3_N'], rel=1e-3)  # not trivially equal
    assert row['tau_c_Nm'] == pytest.approx(0.0, abs=1e-6)
    later = dict(zip(header, data[len(data) // 8]))
    assert later['f2_N'] != pytest.approx(later['f5_N'], rel=1e-3)


def test_paper_outputs_are_byte_identical(paper: Path, tmp_path: Path) -> None:
    r = run_module('paper', '--out', tmp_path, '--rate', RATE, '--cases', 'b')
    assert r.returncode == 0, r.stderr
    assert (tmp_path / 'paper_b.csv').read_bytes() == (paper / 'paper_b.csv').read_bytes()
    assert (tmp_path / 'paper_b.png').read_bytes() == (paper / 'paper_b.png').read_bytes()


def test_series_recorder_is_bounded_and_even() -> None:
    rec = SeriesRecorder(cap=1000)
    for start in range(0, 100_000, 777):
        t = np.arange(start, min(start + 777, 100_000), dtype=np.float64)
        rec.add(t, np.column_stack([t] * 5), -t)
    t, f, tau = rec.arrays()
    assert 500 <= len(t) <= 1000
    assert len(np.unique(np.diff(t))) == 1 and t[0] == 0.0
    np.testing.assert_array_equal(f[:, 4], t)
    np.testing.assert_array_equal(tau, -t)


def test_a_long_title_is_wrapped_inside_the_figure(tmp_path: Path) -> None:
    """The replay's default title (a long wrench description) is never clipped."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from pm5dyn_ros.offline.plots import wrapped_title
    title = ('pm5dyn replay of a_bag_with_a_long_name: external wrench F = (-312.16, '
             '156.09, -249.74) N, M = (60.438, -124.864, 2.497) N m in platform')
    text = wrapped_title(title)
    assert '\n' in text and text.replace('\n', ' ') == title
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    shown = fig.suptitle(text)
    canvas.draw()
    box = shown.get_window_extent(canvas.get_renderer())
    assert 0 <= box.x0 and box.x1 <= FIGSIZE[0] * DPI and box.y1 <= FIGSIZE[1] * DPI


@pytest.mark.parametrize('suffix,magic', [('.png', b'\x89PNG'), ('.jpg', b'\xff\xd8\xff'),
                                          ('.svg', b'<?xml'), ('.pdf', b'%PDF')])
def test_the_plot_format_follows_the_suffix(tmp_path: Path, suffix: str, magic: bytes) -> None:
    from pm5dyn_ros.offline.plots import plot_forces
    path = tmp_path / f'forces{suffix}'
    t = np.linspace(0.0, 1.0, 50)
    plot_forces(path, t, np.ones((50, 5)), t, 'title')
    assert path.read_bytes().startswith(magic)


def test_an_unknown_plot_format_is_refused_before_computing(tmp_path: Path) -> None:
    from pm5dyn_ros.offline.cli.common import ExitCode
    bag = tmp_path / 'in'
    assert run_module('trajectory', bag, '--case', 'a', '--rate', 20).returncode == 0
    r = run_module('replay', bag, '--no-bag', '--csv', tmp_path / 'o.csv', '--plot',
                   tmp_path / 'o.gif')
    assert r.returncode == ExitCode.OUTPUT and "unknown image format '.gif'" in r.stderr
    assert not (tmp_path / 'o.csv').exists()  # nothing was computed or written
