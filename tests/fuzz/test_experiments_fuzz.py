"""Fuzzing ``--experiments``: generated ROM CSV files, valid and broken, given to the commands that
read them (``rom``, ``stepwise``, ``report``).

A generated file has a header (the required columns, optional ones, strangers, or a random
subset) and rows whose cells are right or wrong for their column; the test knows which, so a
valid file must be read with the right number of points (a side-less direction counts twice)
and a broken one must be one line and exit 2. Damaged copies of the shipped files only have to
end cleanly. The studies themselves are replaced by stand-ins that record what they were given
(``rom`` and ``stepwise``), and ``report`` is stopped by a bad ``--moment-Nm`` checked after
the experiments, so no model is built.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any, ClassVar

import pytest
from fuzzing import PROFILES, assert_clean, damaged, fuzz, run_cli, scratch
from hypothesis import strategies as st

from spinefem.io.experiments import SIDELESS
from spinefem.names import DIRECTIONS, LEVELS, STAGES

pytestmark = pytest.mark.serial  # in-process command lines, one example at a time

DATA = Path(__file__).resolve().parents[2] / "spinefem" / "data"
REQUIRED = ("level", "direction", "moment_Nm", "rotation_deg")
OPTIONAL = ("stage", "neutral_zone_deg")
#: a cell text that cannot end a line or start a comment (so the row structure is known)
CELL_TEXT = st.text(st.characters(blacklist_categories=("Cs", "Cc", "Zl", "Zp")),
                    max_size=10).filter(lambda t: not t.startswith("#"))
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.floats(-1e3, 1e3).map(lambda v: f"{v:g}"),
    st.integers(-100, 100).map(str))
BAD_NUMBERS = st.one_of(st.sampled_from(["", "abc", "nan", "inf", "-inf", "1e999", "1,5", "--1",
                                         "0x1", "5 N*m"]), CELL_TEXT)


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _cell_ok(column: str, text: str) -> bool:
    """Whether a (stripped) cell is valid for its column, by the reader's rules."""
    if column == "level":
        return text in LEVELS
    if column == "direction":
        return text in DIRECTIONS or text in SIDELESS
    if column == "stage":
        return text in STAGES
    if column == "moment_Nm":
        return _is_number(text) and float(text) > 0
    if column == "rotation_deg":
        return _is_number(text)
    if column == "neutral_zone_deg":
        return text == "" or _is_number(text)
    return True


def _good_cell(column: str) -> st.SearchStrategy:
    pad = st.sampled_from(["", " ", "  "])
    value = {"level": st.sampled_from(LEVELS),
             "direction": st.sampled_from(DIRECTIONS + tuple(SIDELESS)),
             "stage": st.sampled_from(STAGES),
             "moment_Nm": st.floats(1e-3, 50.0).map(repr),
             "rotation_deg": NUMBER_TEXT,
             "neutral_zone_deg": st.one_of(st.just(""), NUMBER_TEXT)}.get(column, CELL_TEXT)
    return st.tuples(pad, value, pad).map("".join)


def _any_cell(column: str) -> st.SearchStrategy:
    if column in ("moment_Nm", "rotation_deg", "neutral_zone_deg"):
        return st.one_of(_good_cell(column), BAD_NUMBERS)
    return st.one_of(_good_cell(column), CELL_TEXT)


def _line(cells: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue()


@st.composite
def rom_csv(draw: Any) -> tuple[bytes, dict[str, Any] | None]:
    """A ROM CSV file and what reading it must give.

    The expectation: {"points": n, "has_stage": bool} for a valid file (stage given or not),
    {"error": True} for a broken one, None where the test does not decide (damaged files).
    """
    if draw(st.integers(0, 5)) == 0:
        name = draw(st.sampled_from(["rom_intact_L4L5_yamamoto1989.csv",
                                     "rom_disc_only_L4L5_han2010.csv"]))
        return draw(damaged((DATA / name).read_text())), None
    if draw(st.booleans()):
        header = [*REQUIRED, *draw(st.lists(st.sampled_from(OPTIONAL), unique=True))]
        header += draw(st.lists(st.sampled_from(["source", "note", "sd_deg"]), unique=True,
                                max_size=2))
        header = draw(st.permutations(header))
    else:
        header = draw(st.lists(st.sampled_from([*REQUIRED, *OPTIONAL, "x"]), unique=True,
                               max_size=7))
    header = list(header)
    lines = [f"# {draw(CELL_TEXT)}\n" for _ in range(draw(st.integers(0, 2)))]
    lines.append(_line([draw(st.sampled_from(["", " "])) + h for h in header]))
    rows_ok, points, width_ok = True, 0, True
    for _ in range(draw(st.integers(0, 5))):
        broken = draw(st.integers(0, 3)) == 0
        cells = [draw(_any_cell(h) if broken else _good_cell(h)) for h in header]
        if draw(st.integers(0, 12)) == 0:  # a cell too many or too few
            cells = cells[:-1] if cells and draw(st.booleans()) else [*cells, "1"]
        line = _line(cells)
        if not line.strip():
            continue  # a blank line is skipped by the reader
        lines.append(line)
        if len(cells) != len(header):
            width_ok = False
            continue
        row = dict(zip(header, (c.strip() for c in cells), strict=True))
        rows_ok = rows_ok and all(_cell_ok(h, row[h]) for h in header)
        if rows_ok and "direction" in row:
            points += 2 if row["direction"] in SIDELESS else 1
    data = "".join(lines).encode("utf-8")
    if draw(st.integers(0, 5)) == 0:
        data = "\ufeff".encode() + data  # saved by a spreadsheet
    if len(header) != len(set(header)) or not header or not lines[-1].strip():
        return data, None
    if not set(REQUIRED) <= set(header) or not (rows_ok and width_ok):
        return data, {"error": True}
    return data, {"points": points, "has_stage": "stage" in header}


class _StandIn:
    """Stands in for a study class: records its keyword arguments, runs nothing."""

    calls: ClassVar[list[dict[str, Any]]] = []

    def __init__(self, *args: Any, **kwargs: Any):
        _StandIn.calls.append(kwargs)

    def run(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        return {}

    def print_table(self) -> None:
        pass


def _expect(code: int, err: str, expect: dict[str, Any] | None, stage_given: bool,
            what: bytes) -> None:
    assert_clean(code, err, what[:400])
    if expect is None:
        return
    valid = "points" in expect and (expect["has_stage"] or stage_given)
    if valid:
        assert code == 0, (what, err)
        assert len(_StandIn.calls[-1]["experiments"]) == expect["points"], what
    else:
        assert code == 2, (what, err)


def _default_config_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Build the default configuration once (its anatomy checks take 0.4 s a command)."""
    import spinefem.config

    load = spinefem.config.load_config
    default = load()
    monkeypatch.setattr(spinefem.config, "load_config",
                        lambda path=None, **kw: default if path is None else load(path, **kw))


@PROFILES
def test_commands_read_any_experiments_file(profile, monkeypatch):
    import spinefem.study.rom
    import spinefem.study.stepwise

    monkeypatch.setattr(spinefem.study.rom, "RomStudy", _StandIn)
    monkeypatch.setattr(spinefem.study.stepwise, "StepwiseStudy", _StandIn)
    _default_config_once(monkeypatch)

    def check(case: tuple[tuple[bytes, dict[str, Any] | None], str]) -> None:
        (data, expect), command = case
        with scratch() as tmp:
            path = tmp / "mine.csv"
            path.write_bytes(data)
            argv = ["-q", command, "--experiments", str(path), "--out", str(tmp / "out")]
            if command == "report":
                # report checks --moment-Nm after reading the experiments: a valid file gets there
                code, _, err = run_cli([*argv, "--moment-Nm", "99"])
                assert_clean(code, err, data[:400], codes=(2,))
                if expect is not None:
                    assert ("--moment-Nm" in err) == ("points" in expect), (data, err)
            else:
                code, _, err = run_cli(argv)
                _expect(code, err, expect, command == "rom", data)

    fuzz(profile, st.tuples(rom_csv(), st.sampled_from(["rom", "stepwise", "report"])),
         check)


def test_a_valid_file_is_read(monkeypatch):
    """The stand-in does see the points (the fuzz test's expectations can hold)."""
    import spinefem.study.rom

    monkeypatch.setattr(spinefem.study.rom, "RomStudy", _StandIn)
    with scratch() as tmp:
        path = tmp / "mine.csv"
        path.write_text("# lab\nlevel,direction,moment_Nm,rotation_deg\n"
                        "L5-S1,axial_rotation,7.5,2.0\n")
        code, _, err = run_cli(["-q", "rom", "--experiments", str(path), "--out",
                                str(tmp / "out")])
    assert code == 0, err
    assert [p.direction for p in _StandIn.calls[-1]["experiments"]] == [
        "axial_rotation_left", "axial_rotation_right"]
