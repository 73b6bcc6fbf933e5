"""ROM curves (interpolation, neutral zone, tables) and the resume of an interrupted direction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spinefem.measures.rom import RomCurve, neutral_zone, rom_table, rotation_at, summary_rom


def test_neutral_zone_of_a_bilinear_curve():
    # M = 0 up to 2 deg (a slack zone), then M = 1.5 (phi - 2): the intercept is 2 deg.
    phi = np.linspace(0.1, 10, 40)
    m = np.where(phi < 2.0, 0.01 * phi, 1.5 * (phi - 2.0))
    assert abs(neutral_zone(m, phi) - 2.0) < 1e-9


def test_neutral_zone_keeps_a_mark_at_half_the_peak_whatever_its_round_off():
    # the marks of a 10 N*m ramp, converged to round-off: 5 N*m at exactly half the peak or a
    # hair below it must give the same fit (it gave 1.11 or 1.54 deg on the B2 extension)
    phi = [0.21, 0.54, 0.64, 1.57, 2.96, 4.01, 4.83]
    for m5, m10 in [(5.0, 10.0), (5.0 - 1e-12, 10.0 + 1e-12)]:
        m = [0.33, 0.84, 1.0, 2.5, m5, 7.5, m10]
        k, c = np.polyfit(phi[4:], m[4:], 1)
        assert neutral_zone(m, phi) == pytest.approx(-c / k, rel=1e-9)


def test_rotation_at_interpolates_from_zero():
    assert rotation_at([1.0, 2.0], [2.0, 3.0], 0.5) == 1.0
    assert np.isnan(rotation_at([1.0, 2.0], [2.0, 3.0], 3.0))


def test_summary_pairs_directions():
    curves = []
    for direction, scale in (("flexion", 1.0), ("extension", 0.5)):
        c = RomCurve("L4-L5", direction, "intact")
        for m in (1.0, 2.5, 5.0, 7.5, 10.0):
            c.add(m, scale * (1.0 + 0.5 * m))
        curves.append(c)
    rom, nz = summary_rom(curves)
    assert rom["L4-L5"]["flexion"] == 6.0 and rom["L4-L5"]["extension"] == 3.0
    assert abs(nz["L4-L5"]["flexion_extension"] - 1.5) < 1e-9
    header, rows = rom_table(curves)
    assert header[:5] == ["level", "direction", "stage", "moment_Nm", "rotation_deg"]
    assert len(rows) == 10


class _Interrupted(Exception):
    pass


def test_resume_continues_an_interrupted_direction_from_its_last_mark(mpi_tmp_path, monkeypatch):
    """A direction stopped after its second mark resumes there and ends with the same numbers."""
    from spinefem.config import load_config
    from spinefem.study.rom import RomStudy
    from spinefem.study.store import CaseStore

    cfg = load_config(Path(__file__).parents[1] / "data" / "coarse.toml")

    def study():
        return RomStudy(cfg, segment="L4-L5", stage="disc", directions=["flexion"],
                        moment_Nm=5.0)

    reference = study()
    reference.run(mpi_tmp_path / "ref")

    save_mark = CaseStore.save_mark

    def save_then_stop(self, seg, name, mark, record, extra=None):
        save_mark(self, seg, name, mark, record, extra)
        if mark == 1:  # the state and the record that points to it are on disk
            raise _Interrupted

    first = study()
    monkeypatch.setattr(CaseStore, "save_mark", save_then_stop)
    with pytest.raises(_Interrupted):
        first.run(mpi_tmp_path / "cut")
    monkeypatch.undo()
    case = json.loads((mpi_tmp_path / "cut" / "cases" / "flexion.json").read_text())
    assert not case["complete"] and case["resume"]["progress"]["moment_Nm"] == 2.5
    assert (mpi_tmp_path / "cut" / "cases" / case["resume"]["state_dir"]).is_dir()

    again = study()
    again.run(mpi_tmp_path / "cut", resume=True)
    done = json.loads((mpi_tmp_path / "cut" / "cases" / "flexion.json").read_text())
    assert done["complete"]
    # only the rest of the ramp was solved, and no state directory is left behind
    ref_case = json.loads((mpi_tmp_path / "ref" / "cases" / "flexion.json").read_text())
    assert 0 < done["newton_iterations"] < ref_case["newton_iterations"]
    assert not list((mpi_tmp_path / "cut" / "cases").glob("*.state*"))
    a = np.array([[s["load"], *s["level_rotation_deg"]["L4-L5"]] for s in done["states"]])
    b = np.array([[s["load"], *s["level_rotation_deg"]["L4-L5"]] for s in ref_case["states"]])
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert (mpi_tmp_path / "cut" / "rom.csv").read_text() == \
        (mpi_tmp_path / "ref" / "rom.csv").read_text()


def test_preload_out_of_range_is_an_input_error():
    from spinefem.config import load_config
    from spinefem.errors import InputError
    from spinefem.study.rom import RomStudy

    cfg = load_config(Path(__file__).parents[1] / "data" / "coarse.toml")
    for bad in (-1.0, 1e5):
        with pytest.raises(InputError, match="--preload"):
            RomStudy(cfg, preload_N=bad)
    assert "preload_N" not in RomStudy(cfg).params  # records without a preload read as before
    assert RomStudy(cfg, preload_N=100.0).params["preload_N"] == 100.0


def test_preload_is_held_while_the_moment_ramps():
    """A 300 N follower preload on the disc alone: the disc carries it at the end of the moment
    ramp (the reaction of the disc on L4 balances the follower), the nucleus pressure is higher
    all along, the ROM differs, and the summary records it."""
    from mpi4py import MPI

    from spinefem.config import load_config
    from spinefem.study.rom import RomStudy
    from spinefem.study.store import CaseStore

    cfg = load_config(Path(__file__).parents[1] / "data" / "coarse.toml")
    comm = MPI.COMM_WORLD
    preload = 300.0
    out = {}
    for force in (0.0, preload):
        study = RomStudy(cfg, segment="L4-L5", stage="disc", directions=["flexion"],
                         moment_Nm=2.5, preload_N=force)
        cache: dict = {}
        case = study.run_case("flexion", comm, cache, CaseStore(None, study.params, comm))
        seg = cache["segment"]
        assert [f.magnitude for f in seg.followers] == [force]
        # the disc's force on L4 (the only other load on it is the follower: no ligaments,
        # no facets at this stage) carries the axial load at the last, pure-moment state
        disc_force = seg.coupling.body_force_breakdown()["L4"]["disc"][:3]
        assert np.linalg.norm(disc_force) == pytest.approx(force, rel=1e-6, abs=1e-6)
        study.cases = {"flexion": case}
        study.collect(0.0, comm.size)
        out[force] = (case, study.summary)
    (plain, s0), (loaded, s1) = out[0.0], out[preload]
    assert s0["preload_N"] == 0.0 and "preloaded" not in s0 and plain.preloaded is None
    assert s1["preload_N"] == preload
    assert s1["preloaded"]["idp_MPa"]["L4-L5"] > s0["swelling"]["idp_MPa"]["L4-L5"] + 0.05
    assert loaded.to_json()["preloaded"]["idp_MPa"] == loaded.preloaded["idp_MPa"]
    # after the preload ramp the disc pushes L4 up (+z, cranial), along the follower's line
    disc = np.asarray(s1["preloaded"]["disc_force_N"])
    assert np.linalg.norm(disc) == pytest.approx(preload, rel=1e-6) and disc[2] > 0.9 * preload
    # the same moments recorded; rotations from the preloaded position differ
    assert [s["load"] for s in plain.states][-1] == [s["load"] for s in loaded.states][-1]
    rom0, rom1 = s0["rom_deg"]["L4-L5"]["flexion"], s1["rom_deg"]["L4-L5"]["flexion"]
    assert abs(rom1 - rom0) > 0.01 * rom0, (rom0, rom1)
    assert all(b["idp_MPa"]["L4-L5"] > a["idp_MPa"]["L4-L5"]
               for a, b in zip(plain.states[-1:], loaded.states[-1:], strict=True))


@pytest.mark.serial
@pytest.mark.parametrize("preload", [0.0, 100.0])
def test_printed_table_says_whether_the_model_is_inside_the_specimens(preload, capsys,
                                                                      monkeypatch):
    """The table of ``make run``: Heuer's intact range at L4-L5 without a preload, Panjabi's
    mean +- 1 SD at L5-S1 with his 100 N preload, nothing to judge otherwise."""
    from spinefem.config import load_config
    from spinefem.study.rom import RomStudy

    monkeypatch.setenv("COLUMNS", "200")
    study = RomStudy(load_config(None), segment="L4-S1", stage="intact", preload_N=preload)
    study.summary = {"rom_deg": {"L4-L5": {"flexion": 7.0}, "L5-S1": {"flexion": 20.0}}}
    study.print_table()
    rows = {ln.split()[1]: ln for ln in capsys.readouterr().out.splitlines()
            if ln.split()[1:2] in (["L4-L5"], ["L5-S1"])}
    if preload:
        assert rows["L4-L5"].rstrip(" │").endswith("-")  # Heuer tested without a preload
        assert "6.56-10.94 (mean +- 1 SD)" in rows["L5-S1"] and " no " in rows["L5-S1"]
    else:
        assert "4.86-9.49 (min-max)" in rows["L4-L5"] and " yes " in rows["L4-L5"]
        assert rows["L5-S1"].rstrip(" │").endswith("-")  # Guan stops at 4 N*m
