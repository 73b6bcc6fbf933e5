"""Fuzzing disc outlines: generated outline CSV files, valid and broken, given as a user does
(``outline_csv`` of a disc in the ``--config`` file) to ``spinefem config show``, which checks the
outline, and a few valid ones meshed by ``spinefem mesh`` on the coarse divisions.

Valid outlines are star-shaped polygons about their centroid (random angles and radii, either
orientation, with or without a header, comments, a repeated closing point, a byte-order mark);
broken ones have too few points, cells that are not numbers, one column, points out of order
(self-intersecting), coincident or collinear points, or coordinates scaled far out of range.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from fuzzing import PROFILES, assert_clean, damaged, fuzz, run_cli, scratch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.serial  # in-process command lines, one example at a time

ROOT = Path(__file__).resolve().parents[2]
COARSE = ROOT / "tests" / "data" / "coarse.toml"


@st.composite
def star_points(draw: Any) -> list[tuple[float, float]]:
    """A convex polygon, counter-clockwise, 8 to 40 points, in mm: star-shaped about its centroid.

    The vertices lie on an ellipse (semi-axes 12-25 mm) at uneven angles, so the polygon is
    convex and every ray from its centroid crosses it once, as the outline check requires.
    """
    n = draw(st.integers(8, 40))
    steps = draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n))
    start = draw(st.floats(0.0, 2.0 * math.pi))
    a, b = draw(st.floats(12.0, 25.0)), draw(st.floats(12.0, 25.0))
    total = sum(steps)
    angles = [start + 2.0 * math.pi * sum(steps[:i]) / total for i in range(n)]
    return [(a * math.cos(t), b * math.sin(t)) for t in angles]


def _cells(points: list[tuple[float, float]]) -> list[list[str]]:
    return [[repr(x), repr(y)] for x, y in points]


@st.composite
def outline_csv(draw: Any) -> tuple[bytes, bool | None]:
    """An outline CSV file and whether it must be accepted (True), refused (False) or either."""
    points = draw(star_points())
    if draw(st.booleans()):
        points = points[::-1]  # clockwise: accepted and reversed
    shift = draw(st.tuples(st.floats(-20, 20), st.floats(-20, 20)))
    points = [(x + shift[0], y + shift[1]) for x, y in points]
    how = draw(st.sampled_from(["valid", "valid", "closed", "few", "not_number", "one_column",
                                "swap", "duplicate", "collinear", "scale", "damaged"]))
    expect: bool | None = True
    rows = _cells(points)
    if how == "closed":
        rows.append(list(rows[0]))
    elif how == "few":
        rows = rows[: draw(st.integers(0, 7))]
        expect = False
    elif how == "not_number":
        i, j = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, 1))
        rows[i][j] = draw(st.sampled_from(["nan", "inf", "-inf", "", "abc", "1e999"]))
        expect = False if i > 1 or rows[i][j] in ("nan", "inf", "-inf", "1e999") else None
    elif how == "one_column":
        rows = [[r[0]] for r in rows]
        expect = False
    elif how == "swap":
        i, j = sorted(draw(st.lists(st.integers(0, len(rows) - 1), min_size=2, max_size=2,
                                    unique=True)))
        rows[i], rows[j] = rows[j], rows[i]
        expect = None  # may or may not self-intersect
    elif how == "duplicate":
        i = draw(st.integers(1, len(rows) - 1))
        rows.insert(i, list(rows[i]))
        expect = None
    elif how == "collinear":
        rows = [[repr(float(k)), repr(2.0 * k)] for k in range(len(rows))]
        expect = False
    elif how == "scale":
        factor = draw(st.sampled_from([1e-300, 1e-6, 1e6, 1e200, 1e300]))
        rows = [[repr(float(x) * factor), repr(float(y) * factor)] for x, y in rows]
        expect = None
    lines = [f"# {draw(st.sampled_from(['outline', 'mm', 'segmented']))}\n"
             for _ in range(draw(st.integers(0, 2)))]
    if draw(st.booleans()):
        lines.append("x,y\n")
    lines += [",".join(r) + "\n" for r in rows]
    text = "".join(lines)
    if draw(st.integers(0, 4)) == 0:
        text = "\ufeff" + text  # saved by a spreadsheet
    if how == "damaged":
        return draw(damaged(text)), None
    return text.encode("utf-8"), expect


def _config(tmp: Path, outline: bytes, extra: str = "") -> Path:
    (tmp / "outline.csv").write_bytes(outline)
    path = tmp / "config.toml"
    path.write_text(f'{extra}\n[anatomy.l4_l5]\noutline_csv = "outline.csv"\n')
    return path


@PROFILES
def test_config_takes_any_outline(profile):
    def check(case: tuple[bytes, bool | None]) -> None:
        data, expect = case
        with scratch() as tmp:
            code, _, err = run_cli(["-q", "config", "show", "--config", str(_config(tmp, data))])
        assert_clean(code, err, data[:600], codes=(0, 2))
        if expect is False:
            assert code == 2, (data, err)
        if code == 2:
            assert "outline" in err or "nucleus" in err or "concavity" in err, err

    fuzz(profile, outline_csv(), check)


def test_generated_valid_outlines_are_accepted():
    """The generator's valid outlines pass (hypothesis' example of each kind)."""
    @settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck))
    @given(star_points())
    def check(points: list[tuple[float, float]]) -> None:
        with scratch() as tmp:
            text = "".join(f"{x!r},{y!r}\n" for x, y in points).encode()
            code, _, err = run_cli(["-q", "config", "show", "--config", str(_config(tmp, text))])
        assert code == 0, err

    check()


@pytest.mark.parametrize("profile", ["fast", pytest.param("slow", marks=pytest.mark.slow)])
def test_mesh_meshes_valid_outlines(profile):
    """Outlines the configuration accepts are meshed (coarse divisions, L4-L5 only)."""
    count = 2 if profile == "fast" else 20

    @settings(max_examples=count, deadline=None, suppress_health_check=list(HealthCheck))
    @given(outline_csv().filter(lambda case: case[1] is True))
    def check(case: tuple[bytes, bool | None]) -> None:
        with scratch() as tmp:
            config = _config(tmp, case[0], COARSE.read_text())
            code, _, err = run_cli(["-q", "mesh", "--config", str(config), "--levels", "L4-L5",
                                    "--out", str(tmp / "mesh")])
            assert_clean(code, err, case[0][:600], codes=(0, 2))
            if code == 0:
                assert (tmp / "mesh" / "mesh_report.json").is_file()

    check()
