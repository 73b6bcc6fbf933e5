"""The validation report's acceptance table on synthetic results (no FE).

Targets: the step-wise lines from a step-wise result's rom.csv, the L5-S1 rows (Panjabi 1994
only from a run with their 100 N preload, Guan 2007 only from one without), the ligament rows
from a ``spinefem ligaments`` summary; predictions: Yamamoto 1989 and Han 2010.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from spinefem.io.reference import heuer_pressure, heuer_rom, l5s1_rom
from spinefem.names import STAGES
from spinefem.validation.acceptance import (
    PREDICTION,
    TARGET,
    USER,
    acceptance_rows,
    tally,
)
from spinefem.validation.report import ReportContent, report_markdown
from spinefem.validation.results import Result, find_results
from spinefem.validation.stepwise import HEUER_DIRECTIONS, evaluate_stepwise

pytestmark = pytest.mark.serial

HEADER = "level,direction,stage,moment_Nm,rotation_deg,coupled_x_deg,coupled_y_deg," \
         "coupled_z_deg,idp_MPa"


def _write_rom(path: Path, rows: list[tuple[str, str, str, float, float, float | None]]) -> None:
    path.mkdir(parents=True, exist_ok=True)
    lines = [HEADER] + [f"{lv},{d},{st},{m},{r},0,0,0,{'' if p is None else p}"
                        for lv, d, st, m, r, p in rows]
    (path / "rom.csv").write_text("\n".join(lines) + "\n")


def _stepwise(path: Path, scale: float) -> Result:
    """A step-wise result through Heuer's medians (rotations times ``scale``)."""
    rot = {(p.stage, p.direction, p.moment_Nm): p.from_own_neutral_deg for p in heuer_rom()}
    idp = {(p.stage, p.direction, p.moment_Nm): p.idp_MPa for p in heuer_pressure()}
    rows = [("L4-L5", d, st, m, scale * rot[(st, d, m)], idp.get((st, d, m)))
            for st in STAGES for d in HEUER_DIRECTIONS for m in (1.0, 2.5, 5.0, 7.5, 10.0)]
    _write_rom(path, rows)
    return Result("stepwise", path, {"stages": list(STAGES), "stage_order_violations": [],
                                     "rom_deg": {}, "directions": list(HEUER_DIRECTIONS)})


def _l5s1(path: Path, preload_N: float, shift_sd: float,
          data_preload_N: float | None = None) -> Result:
    """An intact L4-S1 rom result run with ``preload_N`` whose L5-S1 curves pass through the
    data tested with ``data_preload_N`` (default the same), shifted by ``shift_sd`` SDs
    (towards more motion)."""
    data = preload_N if data_preload_N is None else data_preload_N
    points = [p for p in l5s1_rom() if p.preload_N == data]
    rows = [("L5-S1", d, "intact", 0.0, 0.0, None) for d in {p.direction for p in points}]
    rows += [("L5-S1", p.direction, "intact", p.moment_Nm,
              p.rotation_deg + shift_sd * p.sd_deg, None) for p in points]
    _write_rom(path, rows)
    summary: dict = {"segment": "L4-S1", "stage": "intact", "rom_deg": {}}
    if preload_N:
        summary["preload_N"] = preload_N
    return Result("rom", path, summary)


def _rows(rows, prefix):
    return [r for r in rows if r.quantity.startswith(prefix)]


def test_stepwise_lines_are_the_stepwise_acceptance(tmp_path):
    for scale, rom_passes in ((1.0, True), (1.6, False)):
        result = _stepwise(tmp_path / f"s{scale}", scale)
        rows = _rows(acceptance_rows([result]), "step-wise")
        assert [r.quantity for r in rows] == ["step-wise rom", "step-wise range",
                                             "step-wise order", "step-wise idp"]
        assert all(r.group == TARGET for r in rows)
        from spinefem.validation.results import read_rom_csv
        verdict = evaluate_stepwise(read_rom_csv(result.path / "rom.csv"))
        for r in rows:
            line = verdict.line(r.quantity.split()[-1])
            assert r.passed is line.passed and r.model_text == line.text
        assert rows[0].passed is rom_passes
    # without a step-wise result every line is "not run", never a pass
    rows = _rows(acceptance_rows([]), "step-wise")
    assert len(rows) == 4 and all(r.passed is None and r.model_text == "not run" for r in rows)


def test_panjabi_rows_need_a_run_with_their_preload(tmp_path):
    preloaded = _l5s1(tmp_path / "p100", 100.0, 0.5)
    rows = _rows(acceptance_rows([preloaded]), "ROM intact L5-S1, 100 N preload")
    assert len(rows) == 6 and all(r.passed is True for r in rows)
    far = _l5s1(tmp_path / "p100far", 100.0, 1.2)
    assert all(r.passed is False for r in _rows(acceptance_rows([far]),
                                                 "ROM intact L5-S1, 100 N preload"))
    # the same curves from a run without the preload are not compared with Panjabi's points
    unloaded = _l5s1(tmp_path / "p0", 0.0, 0.5, data_preload_N=100.0)
    rows = _rows(acceptance_rows([unloaded]), "ROM intact L5-S1, 100 N preload")
    assert all(r.model is None and r.passed is None for r in rows)


def test_guan_rows_count_points_within_one_sd(tmp_path):
    near = acceptance_rows([_l5s1(tmp_path / "near", 0.0, -0.9)])
    rows = _rows(near, "ROM intact L5-S1, no preload")
    assert {r.case.split()[0] for r in rows} == {"flexion", "extension",
                                                  "lateral_bending_left",
                                                  "lateral_bending_right"}
    assert all(r.passed is True for r in rows)
    flexion = next(r for r in rows if r.case.startswith("flexion"))
    assert flexion.model_text == "8/8 within, farthest -0.9 SD"
    rows = _rows(acceptance_rows([_l5s1(tmp_path / "far", 0.0, 1.5)]),
                 "ROM intact L5-S1, no preload")
    assert all(r.passed is False and "0/" in r.model_text for r in rows)


def test_ligament_rows_from_a_ligaments_summary(tmp_path):
    def result(inside: list[bool], peaks: list[float]) -> Result:
        return Result("ligaments", tmp_path, {
            "study": "ligaments", "from_rom": ["rom_intact"],
            "corridor": [{"inside": i} for i in inside],
            "failure": [{"level": "L4-L5", "ligament": f"L{k}", "peak_N": p, "failure_N": 100.0,
                         "case": "intact flexion at 10 N*m", "below": p <= 100.0}
                        for k, p in enumerate(peaks)]})

    corridor, failure = _rows(acceptance_rows([result([True] * 4, [40.0, 90.0])]), "ligament")
    assert corridor.passed is True and corridor.model_text == "4/4 inside"
    assert failure.passed is True and "L4-L5 L1 90 of 100 N" in failure.model_text
    corridor, failure = _rows(acceptance_rows([result([True, False], [40.0, 120.0])]),
                              "ligament")
    assert corridor.passed is False and failure.passed is False
    assert failure.model_text.startswith("1/2 below")
    corridor, failure = _rows(acceptance_rows([]), "ligament")
    assert corridor.passed is None and failure.passed is None


def test_yamamoto_and_han_are_predictions(tmp_path):
    result = _stepwise(tmp_path / "s", 1.0)
    rows = acceptance_rows([result])
    yamamoto = _rows(rows, "ROM intact L4-L5")
    han = _rows(rows, "ROM disc alone L4-L5")
    from spinefem.io.experiments import shipped_rom
    assert len(yamamoto) == 6
    assert len(han) == sum(p.level == "L4-L5" and p.moment_Nm in (2.5, 5.0, 7.5, 10.0)
                           for p in shipped_rom("disc"))
    assert all(r.group == PREDICTION for r in yamamoto + han)
    assert not [r for r in rows if r.group == USER]


def test_report_groups_the_rows(tmp_path):
    result = _stepwise(tmp_path / "s", 1.0)
    rows = acceptance_rows([result])
    text = report_markdown(ReportContent([result], rows, None, [], []), tmp_path / "figures")
    passed, failed, missing = tally([r for r in rows if r.group == TARGET])
    assert f"**{passed} pass, {failed} fail, {missing} not run**" in text
    assert "## Targets" in text and "## Predictions (not used by the calibration)" in text
    assert text.index("step-wise rom") < text.index("## Predictions")
    assert text.index("Yamamoto") > text.index("## Predictions")
    assert "Panjabi" in text and "Guan" in text and "Pintar" in text


def test_the_shipped_stepwise_study_is_read_as_a_result():
    """docs/validation/calibration/stepwise (the coarse step-wise study of the calibration)."""
    root = Path(__file__).resolve().parents[2]
    results = find_results([root / "docs" / "validation" / "calibration" / "stepwise"])
    assert [r.kind for r in results] == ["stepwise"]
    rom = _rows(acceptance_rows(results), "step-wise rom")[0]
    assert rom.model_text.endswith("%)") and rom.passed is not None


def test_a_rom_run_of_every_direction_is_preferred_to_the_stepwise_one(tmp_path):
    """Yamamoto's left and right come from one run: a stepwise run tabulates one side only."""
    stepwise = _stepwise(tmp_path / "s", 1.0)
    rom = tmp_path / "rom"
    _write_rom(rom, [("L4-L5", d, "intact", m, r, None)
                     for d in ("flexion", "extension", "lateral_bending_left",
                               "lateral_bending_right", "axial_rotation_left",
                               "axial_rotation_right")
                     for m, r in ((0.0, 0.0), (10.0, 5.0))])
    result = Result("rom", rom, {"segment": "L4-S1", "stage": "intact", "rom_deg": {}})
    for order in ([stepwise, result], [result, stepwise]):
        rows = _rows(acceptance_rows(order), "ROM intact L4-L5")
        assert len(rows) == 6 and all(r.model == 5.0 and r.origin == result.name for r in rows)
