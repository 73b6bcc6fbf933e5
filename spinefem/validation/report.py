"""The validation report: the studies' results beside the experiments, with pass/fail.

:func:`build_report` reads the result directories of ``spinefem rom``, ``stepwise``,
``compression``, ``disc-response`` and ``ligaments`` (each recognised by its summary.json), runs
the missing ones on request, and writes ``DIR/report.md`` with every figure (copied to
``DIR/figures/``), a table of model against experiment with the acceptance tolerances of the
calibration issue, and a picture of the stress in a mid-height section of each disc.

Acceptance (model against experiment, all L4-L5):

- intact ROM at 10 N*m within 20 % of Yamamoto et al. 1989, each direction;
- disc alone within 30 % of the Han et al. 2010 curve at 2.5, 5, 7.5 and 10 N*m;
- nucleus pressure under 2000 N within the mean +- 1 SD of Adams et al. 1996;
- unloaded (swollen) nucleus pressure in 0.05-0.2 MPa (Wilke et al. 1999: 0.10 MPa).

Mid-height section: the DG0 Cauchy stress (from :meth:`spinefem.segment.Segment.update_fields`)
of the disc cells cut by the plane through the middle of the disc's extent along its axis a,
plotted at the cell centres in the disc's transverse plane: the axial stress -a.sigma.a and the
von Mises stress sqrt(3/2 s:s), s the deviator (MPa, compression positive for the axial one).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinefem.io.experiments import missing_rom_note, shipped_rom
from spinefem.study.rom import RomCurve, rotation_at

log = logging.getLogger(__name__)

__all__ = ["TOLERANCES", "AcceptanceRow", "Result", "acceptance_rows", "build_report",
           "find_results", "plot_stress_sections", "read_rom_csv", "stress_sections",
           "write_report"]

#: Acceptance tolerances of the calibration issue.
TOLERANCES = {"rom_intact": 0.20, "rom_disc": 0.30, "unloaded_MPa": (0.05, 0.20)}
DISC_MOMENTS_NM = (2.5, 5.0, 7.5, 10.0)
INTACT_MOMENT_NM = 10.0
LEVEL = "L4-L5"
#: user data below this moment is not compared (neutral-zone points: relative errors there say
#: little, and the disc-alone target starts at 2.5 N*m as well)
USER_MIN_MOMENT_NM = 2.5


@dataclass
class Result:
    """One study's result directory: its kind, path and summary.json."""

    kind: str
    path: Path
    summary: dict[str, Any]

    @property
    def name(self) -> str:
        """A short label (kind and directory name)."""
        return f"{self.kind} ({self.path.name})"


@dataclass
class AcceptanceRow:
    """One line of the model-against-experiment table."""

    quantity: str
    case: str
    model: float | None
    experiment: float
    tolerance: str
    passed: bool | None
    source: str
    unit: str = "deg"
    origin: str = ""

    def cells(self) -> list[str]:
        """The row as markdown cells."""
        model = "not run" if self.model is None or not math.isfinite(self.model) \
            else f"{self.model:.3g}"
        diff = ""
        if self.model is not None and math.isfinite(self.model) and self.experiment:
            diff = f"{100 * (self.model - self.experiment) / self.experiment:+.0f} %"
        verdict = {True: "pass", False: "**fail**", None: "-"}[self.passed]
        return [self.quantity, self.case, model, f"{self.experiment:.3g}", diff, self.tolerance,
                verdict, self.source, self.origin]


# ------------------------------------------------------------------------------------------------
# reading results


def _kind(path: Path, summary: dict[str, Any]) -> str | None:
    if summary.get("study") == "ligaments":
        return "ligaments"
    if "stage_order_violations" in summary and "stages" in summary:
        return "stepwise"
    if (path / "disc_response.csv").exists():
        return "disc_response"
    if all(k in summary for k in ("idp_MPa", "height_loss_mm", "bulge_mm")):
        return "compression"
    if "rom_deg" in summary and "stage" in summary:
        return "rom"
    if all(k in summary for k in ("task", "postures", "loads")):
        return "lifting"
    return None


def find_results(directories: Sequence[str | Path]) -> list[Result]:
    """The study results in ``directories`` and their immediate subdirectories."""
    from spinefem.errors import InputError

    out = []
    for d in directories:
        d = Path(d)
        if not d.is_dir():
            raise InputError(f"--from {d}: not a directory; give a study's --out directory")
        for cand in [d, *sorted(p for p in d.iterdir() if p.is_dir())]:
            s = cand / "summary.json"
            if not s.exists():
                continue
            try:
                summary = json.loads(s.read_text())
            except json.JSONDecodeError:
                log.warning("%s is not valid JSON; skipped", s)
                continue
            kind = _kind(cand, summary)
            if kind:
                out.append(Result(kind, cand, summary))
    return out


def read_rom_csv(path: str | Path) -> list[RomCurve]:
    """The curves of a rom.csv written by ``spinefem rom`` or ``spinefem stepwise``."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    curves: dict[tuple[str, str, str], RomCurve] = {}
    for row in csv.DictReader(lines):
        key = (row["level"], row["direction"], row["stage"])
        c = curves.setdefault(key, RomCurve(*key))
        c.add(float(row["moment_Nm"]), float(row["rotation_deg"]),
              tuple(float(row.get(f"coupled_{a}_deg", 0.0) or 0.0) for a in "xyz"))
    return list(curves.values())


def _curves(results: Sequence[Result], stage: str,
            level: str = LEVEL) -> list[tuple[RomCurve, str]]:
    """Curves of ``stage`` at ``level`` with their result's name, in order of preference.

    A one-level rom run of that level first, then a stepwise run, then the level within a
    two-level (L4-S1) run.
    """
    def rank(r: Result) -> int:
        return {"rom": 0 if r.summary.get("segment") == level else 2, "stepwise": 1}[r.kind]

    out = []
    for r in sorted((r for r in results if r.kind in ("rom", "stepwise")), key=rank):
        if (r.path / "rom.csv").exists():
            out += [(c, r.name) for c in read_rom_csv(r.path / "rom.csv")
                    if c.stage == stage and c.level == level]
    return out


def _model_rotation(curves: Sequence[tuple[RomCurve, str]], direction: str,
                    moment: float) -> tuple[float | None, str]:
    """Rotation at ``moment`` from the first curve of ``direction`` that reaches it."""
    for c, name in curves:
        if c.direction == direction:
            value = rotation_at(c.moment_Nm, c.rotation_deg, moment)
            if math.isfinite(value):
                return value, name
    return None, ""


# ------------------------------------------------------------------------------------------------
# model against experiment


def acceptance_rows(results: Sequence[Result],
                    experiments: Sequence[Any] = ()) -> list[AcceptanceRow]:
    """The table of model against experiment (see the module docstring for the tolerances).

    ``experiments``: the user's RomPoints (``report --experiments``), each compared at its moment
    (at least :data:`USER_MIN_MOMENT_NM`) with the curve of its stage and level, at the tolerance
    of the calibration targets (disc alone 30 %, every other stage 20 %); rows of a level the
    calibration did not use are marked predictions.
    """
    from spinefem.io.experiments import pressure_targets

    rows: list[AcceptanceRow] = []
    for stage, moments, tol, label in (
            ("intact", (INTACT_MOMENT_NM,), TOLERANCES["rom_intact"], "ROM intact L4-L5"),
            ("disc", DISC_MOMENTS_NM, TOLERANCES["rom_disc"], "ROM disc alone L4-L5")):
        curves = _curves(results, stage)
        for p in shipped_rom(stage):
            if p.level != LEVEL or not any(abs(p.moment_Nm - m) < 1e-9 for m in moments):
                continue
            model, origin = _model_rotation(curves, p.direction, p.moment_Nm)
            ok = None if model is None else \
                abs(model - p.rotation_deg) <= tol * abs(p.rotation_deg)
            rows.append(AcceptanceRow(label, f"{p.direction} at {p.moment_Nm:g} N m", model,
                                      p.rotation_deg, f"+-{100 * tol:.0f} %", ok, p.source,
                                      "deg", origin))
    for p in experiments:
        if p.moment_Nm < USER_MIN_MOMENT_NM - 1e-9:
            continue
        tol = TOLERANCES["rom_disc"] if p.stage == "disc" else TOLERANCES["rom_intact"]
        kind = "user data" if p.level == LEVEL else "prediction, not fitted"
        model, origin = _model_rotation(_curves(results, p.stage, p.level), p.direction,
                                        p.moment_Nm)
        ok = None if model is None else abs(model - p.rotation_deg) <= tol * abs(p.rotation_deg)
        rows.append(AcceptanceRow(f"ROM {p.stage} {p.level} ({kind})",
                                  f"{p.direction} at {p.moment_Nm:g} N m", model, p.rotation_deg,
                                  f"+-{100 * tol:.0f} %", ok, p.source, "deg", origin))
    targets = pressure_targets()
    adams = targets["compression_2000N_nucleus_pressure"]
    comp = [r for r in results if r.kind == "compression"
            and abs(float(r.summary.get("force_N", 2000.0)) - 2000.0) < 1e-6]
    model = None
    origin = ""
    if comp:
        model = comp[0].summary["idp_MPa"].get(adams.level)
        origin = comp[0].name
    sd = adams.sd_MPa or 0.0
    rows.append(AcceptanceRow(
        "nucleus pressure under 2000 N", f"{adams.level}, {adams.load}", model, adams.value_MPa,
        f"mean +- SD ({adams.value_MPa - sd:.2f}-{adams.value_MPa + sd:.2f} MPa)",
        None if model is None else abs(model - adams.value_MPa) <= sd,
        "Adams et al. 1996, JBJS-Br 78:965", "MPa", origin))
    wilke = targets["unloaded_lying_prone"]
    lo, hi = TOLERANCES["unloaded_MPa"]
    model, origin = _unloaded_pressure(results, wilke.level)
    rows.append(AcceptanceRow(
        "unloaded nucleus pressure (after swelling)", f"{wilke.level}, {wilke.load}", model,
        wilke.value_MPa, f"{lo:g}-{hi:g} MPa", None if model is None else lo <= model <= hi,
        "Wilke et al. 1999, Spine 24:755", "MPa", origin))
    return rows


def _unloaded_pressure(results: Sequence[Result], level: str) -> tuple[float | None, str]:
    for r in results:
        if r.kind == "rom" and r.summary.get("stage") == "intact":
            value = (r.summary.get("swelling") or {}).get("idp_MPa") or {}
            if level in value:
                return float(value[level]), r.name
    for r in results:
        if r.kind == "stepwise":
            value = (r.summary.get("unloaded_idp_MPa") or {}).get("intact") or {}
            if level in value:
                return float(value[level]), r.name
    for r in results:
        if r.kind == "compression":
            for key in ("unloaded_idp_MPa", "swelling_idp_MPa"):
                value = r.summary.get(key) or {}
                if isinstance(value, dict) and level in value:
                    return float(value[level]), r.name
    return None, ""


# ------------------------------------------------------------------------------------------------
# the stress in a mid-height section


def stress_sections(seg: Any) -> dict[str, dict[str, np.ndarray]]:
    """Cell-centre stresses of the mid-height section of each disc (collective; on every rank).

    For each level: ``x`` (anterior) and ``y`` (left) of the cell centres in the disc's
    transverse plane (mm, from the section's centroid), ``axial`` = -a.sigma.a and ``von_mises``
    (MPa) of the disc cells (annulus and nucleus) the plane through the middle of the disc along
    its axis a cuts, ``nucleus`` (bool). Evaluates the fields at the segment's current state.
    """
    import dolfinx

    from spinefem.geometry import Region, tag

    fields = seg.update_fields()
    stress = fields["stress"]
    mesh = seg.formulation.mesh
    comm = seg.comm
    n_owned = mesh.topology.index_map(3).size_local
    cell_tags = seg.mesh_data.cell_tags
    x = mesh.geometry.x
    gdofs = mesh.geometry.dofmaps[0]
    values = stress.x.array.reshape(-1, 9)
    out = {}
    for level in seg.levels:
        R = seg.level_rotation[level]
        a, e1, e2 = R[:, 2], R[:, 0], R[:, 1]
        soft = [tag(level, r) for r in Region if r.name.startswith(("ANNULUS_", "NUCLEUS"))]
        cells = np.unique(np.concatenate([cell_tags.find(t) for t in soft])).astype(np.int32)
        cells = cells[cells < n_owned]
        nucleus = np.isin(cells, cell_tags.find(tag(level, Region.NUCLEUS)))
        s_vert = x[gdofs[cells]] @ a  # (cells, vertices)
        lo = comm.allreduce(float(s_vert.min()) if cells.size else math.inf, op=_op("MIN"))
        hi = comm.allreduce(float(s_vert.max()) if cells.size else -math.inf, op=_op("MAX"))
        mid = 0.5 * (lo + hi)
        cut = (s_vert.min(axis=1) <= mid) & (s_vert.max(axis=1) > mid)
        cells, nucleus = cells[cut], nucleus[cut]
        centres = dolfinx.mesh.compute_midpoints(mesh, 3, cells)
        sig = values[stress.function_space.dofmap.list[cells, 0]].reshape(-1, 3, 3)
        axial = -np.einsum("i,nij,j->n", a, sig, a)
        dev = sig - np.trace(sig, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3.0
        vm = np.sqrt(1.5 * np.einsum("nij,nij->n", dev, dev))
        local = np.column_stack([centres @ e1, centres @ e2, axial, vm, nucleus])
        data = np.concatenate(comm.allgather(local)) if comm.size > 1 else local
        data = data[np.lexsort((data[:, 1], data[:, 0]))] if data.size else data.reshape(0, 5)
        cx, cy = (data[:, 0].mean(), data[:, 1].mean()) if data.size else (0.0, 0.0)
        out[level] = {"x": data[:, 0] - cx, "y": data[:, 1] - cy, "axial": data[:, 2],
                      "von_mises": data[:, 3], "nucleus": data[:, 4].astype(bool)}
    return out


def _op(name: str) -> Any:
    from mpi4py import MPI

    return getattr(MPI, name)


def plot_stress_sections(sections: dict[str, dict[str, np.ndarray]], path: str | Path,
                         title: str = "") -> None:
    """Axial and von Mises stress of each disc's mid-height section at the cell centres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = list(sections)
    fig, axes = plt.subplots(len(levels), 2, squeeze=False, figsize=(9.0, 3.8 * len(levels)))
    for i, level in enumerate(levels):
        s = sections[level]
        size = 9000.0 / max(len(s["x"]), 1)
        for j, (key, label, cmap) in enumerate((("axial", "axial stress -a.sigma.a (MPa)",
                                                 "viridis"),
                                                ("von_mises", "von Mises stress (MPa)",
                                                 "magma"))):
            ax = axes[i][j]
            sc = ax.scatter(-s["y"], s["x"], c=s[key], s=size, cmap=cmap, marker="s",
                            edgecolors="none")
            if s["nucleus"].any():
                ax.scatter(-s["y"][s["nucleus"]], s["x"][s["nucleus"]], s=2, c="w", marker=".")
            fig.colorbar(sc, ax=ax, shrink=0.85, label=label)
            ax.set_aspect("equal")
            ax.set_xlabel("right (mm), seen from cranial")
            ax.set_ylabel("anterior (mm)")
            ax.set_title(f"{level} mid-height section", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_stress_sections(config: Any, path: Path, segment: str = "L4-S1", force_N: float = 2000.0,
                        refine: int | None = None) -> dict[str, Any]:
    """Swell, compress by ``force_N`` (follower), and plot the mid-height sections (collective).

    Writes ``path`` (PNG) on rank 0; returns the section statistics per level.
    """
    from mpi4py import MPI

    from spinefem.errors import ConvergenceError
    from spinefem.segment import Segment

    seg = Segment(config, segment=segment, stage="intact", comm=MPI.COMM_WORLD, refine=refine)
    seg.swell()
    reached = 0.0
    note = ""
    if force_N > 0:
        try:
            states = seg.compression(force_N, follower=True,
                                     marks=[i / 10 for i in range(1, 11)])
            reached = states[-1].load if states else 0.0
        except ConvergenceError as exc:  # the last converged state is kept: plot that one
            reached = seg.states[-1].load if seg.states[-1].step == "compression" else 0.0
            note = f"compression stopped at {reached:g} N: {str(exc).splitlines()[0]}"
            log.warning("stress sections: %s", note)
    sections = stress_sections(seg)
    stats = {lv: {"cells": len(s["x"]),
                  "axial_nucleus_MPa": float(np.mean(s["axial"][s["nucleus"]]))
                  if s["nucleus"].any() else None,
                  "axial_max_MPa": float(np.max(s["axial"])) if len(s["x"]) else None,
                  "von_mises_max_MPa": float(np.max(s["von_mises"])) if len(s["x"]) else None}
             for lv, s in sections.items()}
    if MPI.COMM_WORLD.rank == 0:
        plot_stress_sections(sections, path, title=f"{segment} intact, swollen, "
                             f"{reached:g} N follower compression: mid-height sections")
    return {"segment": segment, "force_N": reached, "requested_force_N": force_N,
            "dofs": seg.dofs, "levels": stats, "note": note}


# ------------------------------------------------------------------------------------------------
# running what is missing


def run_missing(config: Any, out: Path, results: list[Result], directions: Sequence[str],
                moment_Nm: float = 10.0, refine: int | None = None,
                stepwise: bool = False) -> list[Result]:
    """Run the studies the table needs and ``results`` lack into ``out/runs`` (collective)."""
    from spinefem.study.rom import RomStudy

    runs = out / "runs"
    new: list[Result] = []

    def have(stage: str) -> bool:
        curves = _curves([*results, *new], stage)
        return all(_model_rotation(curves, d, moment_Nm)[0] is not None for d in directions)

    for stage in ("intact", "disc"):
        if not have(stage):
            log.info("report: running the %s L4-L5 range of motion", stage)
            study = RomStudy(config, segment=LEVEL, stage=stage, directions=directions,
                             moment_Nm=moment_Nm, refine=refine)
            study.run(runs / f"rom_{stage}_L4-L5", force=True)
            new.extend(find_results([runs / f"rom_{stage}_L4-L5"]))
    if not any(r.kind == "compression" for r in results):
        try:
            from spinefem.study.compression import CompressionStudy
        except ImportError:
            log.warning("report: no compression study available; pressure row left empty")
        else:
            log.info("report: running the 2000 N compression")
            comp = CompressionStudy(config, force_N=2000.0, follower=True, segment="L4-S1",
                                    stage="intact", refine=refine)
            comp.run(runs / "compression_2000N", force=True)
            new.extend(find_results([runs / "compression_2000N"]))
    if stepwise and not any(r.kind == "stepwise" for r in results):
        from spinefem.study.stepwise import StepwiseStudy

        log.info("report: running the step-wise protocol")
        StepwiseStudy(config, directions=directions, moment_Nm=moment_Nm,
                      refine=refine).run(runs / "stepwise", force=True)
        new.extend(find_results([runs / "stepwise"]))
    if not any(r.kind == "ligaments" for r in results):
        from mpi4py import MPI

        from spinefem.commands.ligaments import write_ligaments
        from spinefem.io.outputs import prepare_output_dir

        lig = prepare_output_dir(runs / "ligaments", force=True)
        roms = [str(r.path) for r in [*results, *new] if r.kind in ("rom", "stepwise")]
        if MPI.COMM_WORLD.rank == 0:
            write_ligaments(config, lig, ("L4-L5", "L5-S1"), None, 101, roms)
        MPI.COMM_WORLD.barrier()
        new.extend(find_results([lig]))
    return new


# ------------------------------------------------------------------------------------------------
# the report


FIGURES = {"rom": ["rom.png"], "stepwise": ["stepwise_*.png"],
           "compression": ["idp_force.png", "stress_path.png", "bulge.png", "*.png"],
           "disc_response": ["bulge.png", "idp.png"], "ligaments": ["ligaments.png"],
           "lifting": ["posture.png", "sectors.png"]}
TITLES = {"rom": "Range of motion (Figs. 5-7)", "stepwise": "Step-wise protocol (Figs. 5-6)",
          "compression": "Compression: pressure, height, bulge, stress path (Fig. 10)",
          "disc_response": "Bulge and pressure under moments (Figs. 8-9)",
          "ligaments": "Ligament force-elongation curves (Fig. 11)",
          "lifting": "Workers lifting and carrying: task figures"}


def _rom_figure(result: Result, figures: Path, experiments: Sequence[Any]) -> list[Path] | None:
    """A rom result's figure redrawn from its rom.csv with the shipped and the user's data.

    Only the data of the result's stage; None (the run's own figure is copied) without user
    data of that stage or without a rom.csv.
    """
    from spinefem.study.rom import plot_rom

    csv_path = result.path / "rom.csv"
    stage = str(result.summary.get("stage", "intact"))
    mine = [p for p in experiments if p.stage == stage]
    if not mine or not csv_path.exists():
        return None
    exps = [*shipped_rom(stage), *mine]
    dst = figures / f"{result.kind}_{result.path.name}_rom.png"
    plot_rom(read_rom_csv(csv_path), exps, dst,
             title=f"{result.summary.get('segment', '')} {stage}: spinefem vs experiments")
    return [dst]


def _copy_figures(result: Result, figures: Path) -> list[Path]:
    copied: list[Path] = []
    seen: set[str] = set()
    for pattern in FIGURES[result.kind]:
        for src in sorted(result.path.glob(pattern)):
            if src.name in seen:
                continue
            seen.add(src.name)
            dst = figures / f"{result.kind}_{result.path.name}_{src.name}"
            shutil.copyfile(src, dst)
            copied.append(dst)
    return copied


@dataclass
class ReportContent:
    """What :func:`write_report` puts in report.md."""

    results: list[Result]
    rows: list[AcceptanceRow]
    stress: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)
    #: the user's experimental ROM points (``report --experiments``)
    experiments: list[Any] = field(default_factory=list)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c).replace("|", "/") for c in r) + " |" for r in rows]
    return "\n".join(lines)


def write_report(out: Path, content: ReportContent, config: Any = None) -> str:
    """Write report.md (figures copied to out/figures) and report.json; returns the markdown."""
    from spinefem.io.outputs import atomic_write_json, atomic_write_text, provenance

    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    rows = content.rows
    passed = sum(r.passed is True for r in rows)
    failed = sum(r.passed is False for r in rows)
    missing = sum(r.passed is None for r in rows)
    md = ["# spinefem validation report", "",
          f"Model against experiment: **{passed} pass, {failed} fail, {missing} not run** "
          f"({len(rows)} targets; tolerances of the calibration issue: ROM intact +-20 %, "
          "disc alone +-30 %, pressure under 2000 N within mean +- SD, unloaded pressure "
          "0.05-0.2 MPa).", ""]
    md += ["## Model against experiment", "",
           _md_table(["quantity", "case", "model", "experiment", "difference", "tolerance",
                      "verdict", "source", "model result"], [r.cells() for r in rows]), "",
           "Units: degrees for rotations, MPa for pressures. ROM is the rotation of the level's "
           "cranial vertebra relative to its caudal one (L4 to L5, L5 to S1) at the experimental "
           "moment (model curve interpolated).", ""]
    stepwise = [r for r in content.results if r.kind == "stepwise"]
    for r in stepwise:
        s = r.summary
        md += [f"## Step-wise protocol: ROM at {s.get('peak_moment_Nm')} N m ({r.path})", ""]
        dirs = s.get("directions", [])
        table = []
        for stage in s.get("stages", []):
            for level, values in s["rom_deg"].get(stage, {}).items():
                table.append([stage, level, *(f"{values.get(d, float('nan')):.2f}"
                                              for d in dirs)])
        md += [_md_table(["stage", "level", *dirs], table), ""]
        v = s.get("stage_order_violations", [])
        md += ["Stage order (removing a structure never decreases the ROM): "
               + ("holds." if not v else "**violated** at " + "; ".join(
                   f"{x['stage_before']}->{x['stage_after']} {x['direction']} "
                   f"({x['rom_before_deg']:.2f}->{x['rom_after_deg']:.2f} deg)" for x in v)),
               ""]
    if content.stress is not None:
        st = content.stress
        md += ["## Stress in a mid-height section of each disc", "",
               f"{st['segment']} intact, swollen, then {st['force_N']:g} N follower compression "
               f"({st['dofs']} dofs). DG0 Cauchy stress at the centres of the disc cells cut by "
               "the mid-height plane; white dots mark nucleus cells."
               + (f" **{st['note']}** (requested {st['requested_force_N']:g} N)."
                  if st.get("note") else ""), "",
               "![mid-height stress](figures/stress_sections.png)", ""]
        md += [_md_table(["level", "cells", "mean axial stress in nucleus (MPa)",
                          "max axial (MPa)", "max von Mises (MPa)"],
                         [[lv, v["cells"], _fmt(v["axial_nucleus_MPa"]),
                           _fmt(v["axial_max_MPa"]), _fmt(v["von_mises_max_MPa"])]
                          for lv, v in st["levels"].items()]), ""]
    lifting = [r for r in content.results if r.kind == "lifting"]
    if lifting:
        md += ["## Workers lifting and carrying", "", lifting_table(lifting), "",
               "C, S, M: compression, shear and net moment of the link-segment load model at "
               "each level; IDP and the peaks from the FE segment at the end of its ramp (a ramp "
               "stopped early says so in the last column). Limits: NIOSH 1981 action limit 3400 N "
               "and maximum permissible 6400 N; the tissue limits are screening values with "
               "their sources in spinefem/lifting.py (TissueLimits).", ""]
    for kind in ("rom", "stepwise", "disc_response", "compression", "ligaments", "lifting"):
        mine = [r for r in content.results if r.kind == kind]
        if not mine:
            continue
        md += [f"## {TITLES[kind]}", ""]
        for r in mine:
            s = r.summary
            desc = ", ".join(f"{k} {s[k]}" for k in ("segment", "stage", "control",
                                                      "peak_moment_Nm", "force_N")
                             if k in s and not isinstance(s[k], dict | list))
            prov = {**(s.get("provenance") or {}), **s}
            md += [f"From `{r.path}`" + (f" ({desc})" if desc else "") +
                   f"; created {prov.get('created', '?')}, {prov.get('ranks', '?')} rank(s).", ""]
            figs = _rom_figure(r, figures, content.experiments) if kind == "rom" else None
            for fig in figs or _copy_figures(r, figures):
                md += [f"![{fig.stem}](figures/{fig.name})", ""]
            sources = s.get("experiment_sources")
            if figs:
                sources = sorted({*(sources or []),
                                  *(p.source for p in content.experiments
                                    if p.stage == s.get("stage"))})
            if sources:
                md += ["Experimental data: " + "; ".join(sources) + ".", ""]
            if kind == "rom":
                stage = str(s.get("stage"))
                covered = {p.level for p in [*shipped_rom(stage), *content.experiments]
                           if p.stage == stage}
                missing = [f"Note: {missing_rom_note(lv)}." for lv in s.get("rom_deg", {})
                           if lv not in covered]
                md += [*missing, ""] if missing else []
    md += ["## Experimental data (shipped with spinefem)", "",
           "- Intact L4-L5 ROM at 10 N m: Yamamoto I, Panjabi MM, Crisco T, Oxland T. Spine "
           "1989;14:1256-60.",
           "- L4-L5 disc alone: Han et al. 2010 polynomials (AnyBody Managed Model "
           "Repository), checked against Heuer et al. 2007, J Biomech 40:271-280.",
           "- Nucleus pressure under 2000 N: Adams MA, McNally DS, Dolan P. JBJS-Br "
           "1996;78:965 (1.74 +- 0.52 MPa).",
           "- Unloaded in vivo L4-L5 pressure (lying prone): Wilke et al. Spine 1999;24:755 "
           "(0.10 MPa).", ""]
    if content.notes:
        md += ["## Notes", "", *(f"- {n}" for n in content.notes), ""]
    text = "\n".join(md)
    atomic_write_text(out / "report.md", text)
    atomic_write_json(out / "report.json", {
        "rows": [r.__dict__ for r in rows],
        "results": [{"kind": r.kind, "path": str(r.path)} for r in content.results],
        "stress": content.stress, **provenance(config)})
    return text


def lifting_table(results: Sequence[Result]) -> str:
    """Markdown table of lifting results (``spinefem lifting`` summaries), one row per level."""
    rows = []
    for r in results:
        s = r.summary
        limits = (s.get("limits") or {}).get("niosh_N", {})
        action = limits.get("action_limit", 3400.0)
        permissible = limits.get("maximum_permissible_limit", 6400.0)
        sectors = s.get("sectors") or {}
        if not s.get("fe"):
            fe = "load model only"
        elif s.get("converged"):
            fe = "converged"
        else:
            fe = "stopped at load fraction " + ", ".join(
                f"{p.get('load_factor', float('nan')):.2f}" for p in s.get("postures", []))
        for level, loads in s["loads"].items():
            c = loads["compression_N"]
            niosh = ("above maximum permissible" if c > permissible else
                     "above action limit" if c > action else "below action limit")
            idp = (s.get("idp_MPa") or {}).get(level)
            by_sector = {k: v.get("fibre_stretch") for k, v in sectors.get(level, {}).items()
                         if v.get("fibre_stretch") is not None}
            where = max(by_sector, key=by_sector.get) if by_sector else None
            peak = f"{by_sector[where]:.3f} ({where})" if where else ""
            rows.append([s["task"].get("name", r.path.name), level, f"{c:.0f}",
                         f"{loads['shear_N']:.0f}", f"{loads['moment_Nm']:.1f}", niosh,
                         _fmt(idp), peak, fe])
    return _md_table(["task", "level", "C (N)", "S (N)", "M (N m)", "NIOSH", "IDP (MPa)",
                      "peak fibre stretch (sector)", "FE"], rows)


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def build_report(config: Any, out: str | Path, from_dirs: Sequence[str | Path] = (),
                 run: bool = False, stress: bool = True, directions: Sequence[str] | None = None,
                 moment_Nm: float = 10.0, refine: int | None = None, stepwise: bool = False,
                 force: bool = False, stress_segment: str = "L4-S1",
                 stress_force_N: float = 2000.0,
                 experiments: Sequence[Any] = ()) -> ReportContent:
    """Read (and with ``run``, complete) the studies and write the report (collective).

    ``experiments``: more experimental ROM points (:func:`spinefem.io.experiments.load_rom_csv`)
    for the table and the ROM figures' notes.
    """
    from mpi4py import MPI

    from spinefem.io.experiments import DIRECTIONS
    from spinefem.io.outputs import prepare_output_dir

    comm = MPI.COMM_WORLD
    path = prepare_output_dir(out, force=force, comm=comm)
    results = find_results(from_dirs) if comm.rank == 0 else None
    results = comm.bcast(results, root=0)
    notes = []
    if run:
        results = [*results, *run_missing(config, path, results,
                                          list(directions or DIRECTIONS), moment_Nm, refine,
                                          stepwise)]
    stress_record = None
    if stress:
        if comm.rank == 0:
            (path / "figures").mkdir(exist_ok=True)
        comm.barrier()
        stress_record = run_stress_sections(config, path / "figures" / "stress_sections.png",
                                            segment=stress_segment, force_N=stress_force_N,
                                            refine=refine)
    if not results:
        notes.append("No study results were given (--from) or run (--run).")
    content = ReportContent(results, acceptance_rows(results, experiments), stress_record,
                            notes, list(experiments))
    if comm.rank == 0:
        write_report(path, content, config)
    comm.barrier()
    return content
