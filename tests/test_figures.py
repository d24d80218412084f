"""The run figures are written and readable on any path shape.

A long narrow track (a 150 m line, 13 m wide formation: data aspect ~ 10:1) used to give
fig_paths.png as a thin strip of axes in a square page with the legend over the tracks. The
map must fill a page oriented like the data (equal scales kept) and keep its legend off the
tracks. Runs are real simulations of a short line mission, north-going and east-going.
"""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from sitl.results.figures import PATHS_ASPECT_RANGE, paths_figure, write_figures
from sitl.simulate import simulate_mission

LINE = """
name = "{name}"
duration = 500.0
settle_time = 60.0
[path]
segments = [{{type = "line", start = [0.0, 0.0], end = {end}}}]
"""
FIGURES = ("fig_paths.png", "fig_errors.png", "fig_speed_heading.png", "fig_ranges.png")


@pytest.fixture(scope="module", params=[("north", "[150.0, 0.0]"), ("east", "[0.0, 150.0]")],
                ids=["north", "east"])
def narrow_run(request, tmp_path_factory):
    name, end = request.param
    f = tmp_path_factory.mktemp("m") / f"{name}.toml"
    f.write_text(LINE.format(name=f"line_{name}", end=end))
    return name, simulate_mission(str(f))


def test_every_figure_is_written_with_a_sensible_size(narrow_run, tmp_path) -> None:
    name, res = narrow_run
    write_figures(res, 13.0, 60.0, tmp_path, f"line_{name}")
    for f in FIGURES:
        h, w = mpimg.imread(tmp_path / f).shape[:2]
        assert 500 <= w <= 1600 and 500 <= h <= 1600, (f, w, h)
        assert 1 / 2.5 <= h / w <= 2.5, (f, w, h)  # no strip of a page either
    h, w = mpimg.imread(tmp_path / "fig_paths.png").shape[:2]
    assert (h > w) == (name == "north")  # the page is oriented like the track


def test_the_map_fills_its_page_at_equal_scales_and_the_legend_is_off_the_tracks(
    narrow_run,
) -> None:
    _, res = narrow_run
    fig = paths_figure(res.truth, "narrow")
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    (ax,) = fig.axes
    box = ax.get_window_extent(r)
    page = fig.bbox
    # no thin strip: the axes take a good part of the page, with a bounded aspect
    assert box.width * box.height >= 0.4 * page.width * page.height
    lo, hi = PATHS_ASPECT_RANGE
    assert 0.8 * lo <= box.height / box.width <= 1.25 * hi
    # equal scales: metres per pixel the same along east and north
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert (x1 - x0) / box.width == pytest.approx((y1 - y0) / box.height, rel=0.01)
    # every track is inside the view
    for i in (1, 2, 3):
        assert x0 <= np.min(res.truth[f"y{i}"]) and np.max(res.truth[f"y{i}"]) <= x1
        assert y0 <= np.min(res.truth[f"x{i}"]) and np.max(res.truth[f"x{i}"]) <= y1
    # the legend (wherever it is attached) does not overlap the map
    legends = [*fig.legends, *(a.get_legend() for a in fig.axes if a.get_legend())]
    assert legends
    for lg in legends:
        assert not lg.get_window_extent(r).overlaps(box)
        assert page.contains(*lg.get_window_extent(r).p0)
        assert page.contains(*lg.get_window_extent(r).p1)
