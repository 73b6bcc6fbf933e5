"""End-to-end ROM studies on the coarse mesh: spinefem rom, stepwise, ligaments and report.

One step-wise run (three stages, three directions, 5 N*m) is shared by the module; every test
reads its files. The same tests run serially and under ``mpirun -n 2``; the serial-only test
compares ``spinefem rom`` on 1 and on 2 ranks as subprocesses.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

import spinefem  # noqa: F401  (orders the FEniCSx stack)
from spinefem.cli import main
from spinefem.commands.ligaments import ligament_curves
from spinefem.config import load_config
from spinefem.validation.acceptance import USER, acceptance_rows
from spinefem.validation.results import Result, read_rom_csv

ROOT = Path(__file__).resolve().parents[2]
COARSE_TOML = ROOT / "tests" / "data" / "coarse.toml"
COARSE = ""  # set by the module fixture: a copy of coarse.toml
STAGES = ("annulus_only", "facets", "intact")
DIRECTIONS = ("flexion", "extension", "axial_rotation_left")
MOMENT = 5.0
ROM_COLUMNS = ["level", "direction", "stage", "moment_Nm", "rotation_deg", "coupled_x_deg",
               "coupled_y_deg", "coupled_z_deg", "idp_MPa"]


def _shared_dir() -> Path:
    comm = MPI.COMM_WORLD
    path = tempfile.mkdtemp(prefix="spinefem-rom-") if comm.rank == 0 else None
    return Path(comm.bcast(path, root=0))


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    reader = csv.DictReader(lines)
    rows = list(reader)
    return list(reader.fieldnames or []), rows


@pytest.fixture(scope="module", autouse=True)
def workdir():
    global COARSE
    path = _shared_dir()
    config = path / "coarse.toml"
    if MPI.COMM_WORLD.rank == 0:
        config.write_text(COARSE_TOML.read_text())
    MPI.COMM_WORLD.barrier()
    COARSE = str(config)
    yield path
    MPI.COMM_WORLD.barrier()
    if MPI.COMM_WORLD.rank == 0:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="module")
def stepwise_dir(workdir):
    out = workdir / "stepwise"
    code = main(["-q", "stepwise", "--config", COARSE, "--out", str(out),
                 "--stages", ",".join(STAGES), "--directions", ",".join(DIRECTIONS),
                 "--moment-Nm", str(MOMENT)])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def curves(stepwise_dir):
    return {(c.stage, c.direction): c for c in read_rom_csv(stepwise_dir / "rom.csv")}


def test_stepwise_files_and_columns(stepwise_dir):
    header, rows = _read_csv(stepwise_dir / "rom.csv")
    assert header == ROM_COLUMNS
    assert {r["stage"] for r in rows} == set(STAGES)
    assert {r["direction"] for r in rows} == set(DIRECTIONS)
    summary = json.loads((stepwise_dir / "summary.json").read_text())
    for key in ("rom_deg", "neutral_zone_deg", "peak_moment_Nm", "stages", "directions",
                "stage_order_violations", "dofs", "ranks", "wall_time_s", "config",
                "versions", "command", "acceptance"):
        assert key in summary, key
    assert summary["ranks"] == MPI.COMM_WORLD.size
    assert set(summary["rom_deg"]) == set(STAGES)
    assert set(summary["rom_deg"]["intact"]["L4-L5"]) == set(DIRECTIONS)
    for name in [*DIRECTIONS, "rom", "idp"]:
        assert (stepwise_dir / f"stepwise_{name}.png").stat().st_size > 1000
    # the nucleus pressure of every increment: none without a nucleus, positive with one
    idp = {r["stage"]: r["idp_MPa"] for r in rows}
    assert idp["annulus_only"] == "" and float(idp["intact"]) > 0
    # the step-wise acceptance against Heuer et al. 2007: the points of the stages and
    # moments run are judged, the rest not run (the run stops at 5 N*m: no order line)
    acc = summary["acceptance"]
    assert list(acc["lines"]) == ["rom", "range", "order", "idp"]
    rom = acc["lines"]["rom"]
    # 2.5 and 5 N*m
    assert rom["passed_rows"] + rom["failed_rows"] == len(STAGES) * len(DIRECTIONS) * 2
    assert acc["lines"]["order"]["passed"] is None
    assert any("Heuer" in s for s in summary["experiment_sources"])
    # each stage directory is a complete `spinefem rom` result
    for stage in STAGES:
        sub = stepwise_dir / "stages" / stage
        header, rows = _read_csv(sub / "rom.csv")
        assert header == ROM_COLUMNS and {r["stage"] for r in rows} == {stage}
        rom = json.loads((sub / "summary.json").read_text())
        assert rom["stage"] == stage and rom["segment"] == "L4-L5"
        assert (sub / "rom.png").exists()
        np.testing.assert_allclose(summary["rom_deg"][stage]["L4-L5"]["flexion"],
                                   rom["rom_deg"]["L4-L5"]["flexion"])
    # each stage's swollen neutral: none without a nucleus; the ligaments' pre-tension
    # posterior to the disc (the LF's, in the defaults) turns the intact neutral towards
    # extension, so the stage without it lies towards flexion of the intact one
    neutral, change = summary["neutral_flexion_deg"], summary["lordosis_change_deg"]
    assert set(neutral) == set(change) == set(STAGES)
    assert abs(neutral["annulus_only"]["L4-L5"]) < 1e-9
    assert change["intact"]["L4-L5"] == 0.0
    assert change["facets"]["L4-L5"] > 0.1
    assert summary["lordosis_change_heuer_deg"] == {"annulus_only": 1.15, "facets": 0.66,
                                                    "intact": 0.0}


def test_curves_are_monotone_and_hit_the_record_moments(curves):
    for (stage, direction), c in curves.items():
        m, r = np.asarray(c.moment_Nm), np.asarray(c.rotation_deg)
        assert np.all(np.diff(m) > 0), (stage, direction, m)
        assert np.all(np.diff(r) > 0), (stage, direction, r)
        assert r[0] > 0, (stage, direction)
        for record in (1.0, 2.5, MOMENT):
            assert np.min(np.abs(m - record)) < 1e-9, (stage, direction, record)
        assert abs(m[-1] - MOMENT) < 1e-9


def test_flexion_exceeds_extension_for_the_intact_segment(curves):
    assert curves[("intact", "flexion")].rom_deg > curves[("intact", "extension")].rom_deg


def test_removing_structures_never_decreases_the_rom(curves, stepwise_dir):
    for direction in DIRECTIONS:
        roms = [curves[(s, direction)].rom_deg for s in STAGES]
        assert roms[0] >= roms[1] >= roms[2], (direction, roms)
    summary = json.loads((stepwise_dir / "summary.json").read_text())
    assert summary["stage_order_violations"] == []
    # the facets carry axial rotation: a clear drop once they are added
    ar = [curves[(s, "axial_rotation_left")].rom_deg for s in STAGES]
    assert ar[1] < 0.8 * ar[0]


def test_ligament_curves_match_the_segment_states(stepwise_dir, workdir):
    out = workdir / "ligaments"
    assert main(["-q", "ligaments", "--config", COARSE, "--out", str(out), "--levels", "L4-L5",
                 "--from-rom", str(stepwise_dir)]) == 0
    header, rows = _read_csv(out / "ligaments.csv")
    assert header == ["level", "ligament", "elongation_mm", "force_N", "stiffness_N_per_mm"]
    assert {r["ligament"] for r in rows} == {"ALL", "PLL", "LF", "CL", "ISL", "SSL", "ITL"}
    assert (out / "ligaments.png").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["study"] == "ligaments" and "config" in summary
    assert any("Pintar" in s for s in summary["experiment_sources"])
    _, ops = _read_csv(out / "operating_points.csv")
    assert {r["stage"] for r in ops} == {"facets", "intact"}  # the stages with ligaments
    checked = 0
    config = load_config(COARSE)
    for name in ("ALL", "LF", "ISL", "SSL", "PLL"):  # one fibre each: the state is on the curve
        law = [r for r in rows if r["ligament"] == name]
        f = np.array([float(r["force_N"]) for r in law])
        # zero at the slack length, to the round-off of (L + slack) - L in the law's elongation
        assert f[0] == pytest.approx(0.0, abs=1e-9) and np.all(np.diff(f) >= 0)
        mine = [p for p in ops if p["ligament"] == name and float(p["elongation_mm"]) > 0]
        for p in mine[:: max(len(mine) // 4, 1)]:
            e = float(p["elongation_mm"])
            (curve,) = [c for c in ligament_curves(config, ("L4-L5",), e, 2)
                        if c["ligament"] == name]
            np.testing.assert_allclose(float(p["force_N"]), curve["force_N"][-1], rtol=1e-6,
                                       atol=1e-9, err_msg=f"{name} {p}")
            checked += 1
    assert checked > 5


def test_report_writes_tables_and_figures(stepwise_dir, workdir):
    out = workdir / "report"
    assert main(["-q", "report", "--config", COARSE, "--out", str(out), "--from",
                 str(stepwise_dir), "--stress-segment", "L4-L5", "--stress-force-N",
                 "500"]) == 0
    text = (out / "report.md").read_text()
    assert "| quantity | case | model | experiment |" in text
    assert "Yamamoto" in text and "Adams" in text and "Wilke" in text
    assert "## Step-wise protocol" in text and "Stage order" in text
    assert "### Step-wise acceptance (Heuer et al. 2007)" in text
    assert "| rom | Heuer 2007 ROM" in text and "stepwise_rom.png" in text
    for link in [ln.split("](")[1].rstrip(")") for ln in text.splitlines()
                 if ln.startswith("![")]:
        assert (out / link).exists(), link
    assert "figures/stress_sections.png" in text
    report = json.loads((out / "report.json").read_text())
    unloaded = next(r for r in report["rows"] if r["quantity"].startswith("unloaded"))
    assert unloaded["model"] is not None and unloaded["model"] > 0  # from the swelling step
    # the run stopped at 5 N*m, so the 10 N*m intact comparison is "not run", not a fail
    intact = [r for r in report["rows"] if r["quantity"] == "ROM intact L4-L5"]
    assert intact and all(r["passed"] is None for r in intact)
    assert report["stress"]["levels"]["L4-L5"]["cells"] > 0


def _fake_rom(path: Path, stage: str, points: dict[tuple[str, float], float]) -> Result:
    path.mkdir(parents=True)
    lines = [",".join(ROM_COLUMNS)]
    for (direction, moment), rot in sorted(points.items()):
        lines.append(f"L4-L5,{direction},{stage},{moment},{rot},0,0,0")
    (path / "rom.csv").write_text("\n".join(lines) + "\n")
    return Result("rom", path, {"segment": "L4-L5", "stage": stage,
                                "swelling": {"idp_MPa": {"L4-L5": 0.12}}})


@pytest.mark.serial
def test_acceptance_verdicts(tmp_path):
    from spinefem.io.experiments import shipped_rom

    yam = {(p.direction, p.moment_Nm): p.rotation_deg for p in shipped_rom("intact")}
    good = _fake_rom(tmp_path / "good", "intact", {k: 1.1 * v for k, v in yam.items()})
    bad = _fake_rom(tmp_path / "bad", "intact", {k: 1.3 * v for k, v in yam.items()})
    for result, verdict in ((good, True), (bad, False)):
        rows = [r for r in acceptance_rows([result]) if r.quantity == "ROM intact L4-L5"]
        assert len(rows) == 6 and all(r.passed is verdict for r in rows)
    unloaded = next(r for r in acceptance_rows([good]) if r.quantity.startswith("unloaded"))
    assert unloaded.model == pytest.approx(0.12) and unloaded.passed is True
    pressure = next(r for r in acceptance_rows([good]) if "2000 N" in r.quantity)
    assert pressure.model is None and pressure.passed is None


@pytest.mark.serial
def test_user_experiments_add_rows_and_are_drawn(tmp_path):
    """report --experiments: L5-S1 points become prediction rows (at >= 2.5 N*m), compared
    with the L5-S1 curve of their stage, and the ROM figure is redrawn with them."""
    from spinefem.io.experiments import load_rom_csv, missing_rom_note
    from spinefem.validation.report import ReportContent, write_report

    path = tmp_path / "l5s1"
    path.mkdir()
    lines = [",".join(ROM_COLUMNS)]
    for moment, rot in ((1.0, 1.0), (5.0, 4.0), (10.0, 8.0)):
        lines.append(f"L5-S1,flexion,intact,{moment},{rot},0,0,0")
    (path / "rom.csv").write_text("\n".join(lines) + "\n")
    result = Result("rom", path, {"segment": "L5-S1", "stage": "intact",
                                  "rom_deg": {"L5-S1": {"flexion": 8.0}}})
    data = tmp_path / "guan.csv"
    data.write_text("# test data\n# made-up points for this test\n"
                    "level,direction,moment_Nm,rotation_deg\n"
                    "L5-S1,flexion,1,0.5\nL5-S1,flexion,10,9.0\nL5-S1,flexion,5,6.0\n")
    points = load_rom_csv(data, stage="intact")
    rows = [r for r in acceptance_rows([result], points) if r.group == USER]
    assert [r.case for r in rows] == ["flexion at 10 N m", "flexion at 5 N m"]  # 1 N*m left out
    assert all("prediction" in r.quantity for r in rows)
    ten, five = rows
    assert ten.model == pytest.approx(8.0) and ten.passed is True  # -11 % within 20 %
    assert five.model == pytest.approx(4.0) and five.passed is False  # -33 %
    out = tmp_path / "report"
    out.mkdir()
    text = write_report(out, ReportContent(results=[result], rows=rows, experiments=points))
    assert "made-up points for this test" in text
    assert (out / "figures" / "rom_l5s1_rom.png").stat().st_size > 1000
    assert missing_rom_note("L5-S1") not in text  # the level has data now
    # intact L5-S1 data ship (Guan 2007 without a preload); another stage has none
    text = write_report(out, ReportContent(results=[result], rows=[]))
    assert missing_rom_note("L5-S1") not in text
    disc = Result("rom", path, {"segment": "L5-S1", "stage": "disc",
                                "rom_deg": {"L5-S1": {"flexion": 8.0}}})
    text = write_report(out, ReportContent(results=[disc], rows=[]))
    assert missing_rom_note("L5-S1") in text and "Guan" in missing_rom_note("L5-S1")


@pytest.mark.serial
def test_report_rejects_a_malformed_experiments_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("level,direction,moment_Nm,rotation_deg\nL5-S1,flexion,ten,9\n")
    with pytest.raises(SystemExit) as exc:
        main(["-q", "report", "--config", COARSE, "--out", str(tmp_path / "r"), "--no-stress",
              "--experiments", str(bad)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.csv:2" in err[0] and "moment_Nm" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.serial
def test_rom_is_the_same_on_one_and_two_ranks(tmp_path):
    exe = Path(sys.executable)
    args = ["-m", "spinefem", "-q", "rom", "--config", COARSE, "--segment", "L4-L5",
            "--stage", "intact", "--directions", "flexion,lateral_bending_right",
            "--moment-Nm", "2.5"]
    tables = []
    for ranks in (1, 2):
        out = tmp_path / f"ranks{ranks}"
        cmd = [str(exe), *args, "--out", str(out)]
        if ranks > 1:
            cmd = [str(exe.with_name("mpirun")), "-n", str(ranks), *cmd]
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
        assert result.returncode == 0, result.stderr[-2000:]
        header, rows = _read_csv(out / "rom.csv")
        assert header == ROM_COLUMNS
        summary = json.loads((out / "summary.json").read_text())
        assert summary["ranks"] == ranks
        assert set(summary["rom_deg"]["L4-L5"]) == {"flexion", "lateral_bending_right"}
        assert (out / "rom.png").exists()
        tables.append(rows)
    one, two = tables
    assert [(r["direction"], r["moment_Nm"]) for r in one] == \
        [(r["direction"], r["moment_Nm"]) for r in two]
    np.testing.assert_allclose([float(r["rotation_deg"]) for r in one],
                               [float(r["rotation_deg"]) for r in two], rtol=1e-7, atol=1e-9)


@pytest.mark.serial
def test_report_has_a_lifting_section(tmp_path):
    """A `spinefem lifting` result is recognised and tabulated (load model only: fast)."""
    from spinefem.occupational.task import Task
    from spinefem.study.lifting import run_task
    from spinefem.validation.report import ReportContent, write_report
    from spinefem.validation.results import find_results

    run_task(Task.canonical("squat_50kg"), tmp_path / "runs" / "squat", fe=False, force=True)
    results = find_results([tmp_path / "runs"])
    assert [r.kind for r in results] == ["lifting"]
    out = tmp_path / "report"
    out.mkdir()
    text = write_report(out, ReportContent(results=results, rows=[]))
    assert "## Workers lifting and carrying" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| 50 kg bag")]
    assert len(rows) == 2 and all("load model only" in r for r in rows)
    # the L5-S1 compression of the squat task is above the NIOSH action limit (3400 N)
    l5s1 = next(r for r in rows if "| L5-S1 |" in r)
    assert "above action limit" in l5s1
    for link in [ln.split("](")[1].rstrip(")") for ln in text.splitlines()
                 if ln.startswith("![")]:
        assert (out / link).exists(), link
