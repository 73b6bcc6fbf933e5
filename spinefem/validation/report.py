"""The validation report: the studies' results beside the experiments, with pass/fail.

:func:`build_report` reads the result directories of ``spinefem rom``, ``stepwise``,
``compression``, ``disc-response``, ``ligaments`` and ``lifting`` (each recognised by its
summary.json: :mod:`spinefem.validation.results`), runs the missing ones on request, and writes
``DIR/report.md`` with every figure (copied to ``DIR/figures/``), the table of model against
experiment with the targets and tolerances of :mod:`spinefem.validation.acceptance`, and a
picture of the stress in a mid-height section of each disc
(:mod:`spinefem.measures.sections`).
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinefem.io.experiments import missing_rom_note, shipped_rom
from spinefem.io.reference import reference_rom
from spinefem.names import LEVELS
from spinefem.validation.acceptance import (
    L5S1_SDS,
    LEVEL,
    PREDICTION,
    TARGET,
    USER,
    AcceptanceRow,
    acceptance_rows,
    tally,
    tolerance_summary,
)
from spinefem.validation.results import (
    Result,
    curves_of,
    find_results,
    model_rotation,
    read_rom_csv,
)

log = logging.getLogger(__name__)

__all__ = ["ReportContent", "build_report", "lifting_table", "run_missing", "write_report"]


# ------------------------------------------------------------------------------------------------
# running what is missing


def run_missing(config: Any, out: Path, results: list[Result], directions: Sequence[str],
                moment_Nm: float = 10.0, refine: int | None = None,
                stepwise: bool = False) -> list[Result]:
    """Run the studies the table needs and ``results`` lack into ``out/runs`` (collective)."""
    from spinefem.study.rom import RomStudy

    runs = out / "runs"
    new: list[Result] = []

    def have(stage: str, level: str = LEVEL, preload_N: float = 0.0) -> bool:
        curves = curves_of([*results, *new], stage, level, preload_N)
        return all(model_rotation(curves, d, moment_Nm)[0] is not None for d in directions)

    # the intact segment without a preload (L4-L5 against Heuer and Yamamoto, L5-S1 against
    # Guan, the ligaments of both levels), with Panjabi's 100 N preload, and the disc alone
    # (stage, segment, preload, the levels compared, directory)
    runs_needed = [("intact", "L4-S1", 0.0, LEVELS, "rom_intact_L4-S1"),
                   ("intact", "L4-S1", 100.0, (LEVELS[1],), "rom_intact_L4-S1_preload100"),
                   ("disc", LEVEL, 0.0, (LEVEL,), "rom_disc_L4-L5")]
    for stage, segment, preload, levels, name in runs_needed:
        if all(have(stage, lv, preload) for lv in levels):
            continue
        log.info("report: running the %s %s range of motion%s", stage, segment,
                 f" with a {preload:g} N preload" if preload else "")
        study = RomStudy(config, segment=segment, stage=stage, directions=directions,
                         moment_Nm=moment_Nm, refine=refine, preload_N=preload)
        study.run(runs / name, force=True)
        new.extend(find_results([runs / name]))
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
        from spinefem.validation.stepwise import evaluate_stepwise

        StepwiseStudy(config, directions=directions, moment_Nm=moment_Nm, refine=refine,
                      acceptance=evaluate_stepwise).run(runs / "stepwise", force=True)
        new.extend(find_results([runs / "stepwise"]))
    if not any(r.kind == "ligaments" for r in results):
        from mpi4py import MPI

        from spinefem.io.outputs import prepare_output_dir
        from spinefem.measures.ligaments import write_ligaments

        lig = prepare_output_dir(runs / "ligaments", force=True)
        # the failure check of the acceptance: the intact ramps (both levels, with and without
        # the preload), not the stages with structures removed
        roms = [str(r.path) for r in [*results, *new]
                if r.kind == "rom" and r.summary.get("stage") == "intact"]
        if MPI.COMM_WORLD.rank == 0:
            write_ligaments(config, lig, LEVELS, None, 101, roms)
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
    from spinefem.plots.rom import plot_rom

    csv_path = result.path / "rom.csv"
    stage = str(result.summary.get("stage", "intact"))
    mine = [p for p in experiments if p.stage == stage]
    if not mine or not csv_path.exists():
        return None
    preload = float(result.summary.get("preload_N") or 0.0)
    exps = [*reference_rom(stage, preload), *shipped_rom(stage), *mine]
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


def _stepwise_section(r: Result) -> list[str]:
    """The ROM table of a step-wise result, the stage order and the step-wise acceptance.

    The acceptance (:func:`spinefem.validation.stepwise.evaluate_stepwise`) is evaluated on the
    result's rom.csv, so that a result written before it existed is judged the same way.
    """
    from spinefem.validation.stepwise import evaluate_stepwise, stepwise_rows_markdown

    s = r.summary
    md = [f"## Step-wise protocol: ROM at {s.get('peak_moment_Nm')} N m ({r.path})", ""]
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
    if (r.path / "rom.csv").exists():
        verdict = evaluate_stepwise(read_rom_csv(r.path / "rom.csv"))
        md += ["### Step-wise acceptance (Heuer et al. 2007)", "",
               stepwise_rows_markdown(verdict), ""]
    return md


def _stress_section(st: dict[str, Any]) -> list[str]:
    """The mid-height stress picture and its table (``st``: the stress record)."""
    md = ["## Stress in a mid-height section of each disc", "",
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
    return md


def _result_section(r: Result, figures: Path, experiments: Sequence[Any]) -> list[str]:
    """Where a result comes from, its figures, the sources of its data and missing data."""
    s = r.summary
    desc = ", ".join(f"{k} {s[k]}" for k in ("segment", "stage", "control",
                                              "peak_moment_Nm", "force_N")
                     if k in s and not isinstance(s[k], dict | list))
    prov = {**(s.get("provenance") or {}), **s}
    md = [f"From `{r.path}`" + (f" ({desc})" if desc else "") +
          f"; created {prov.get('created', '?')}, {prov.get('ranks', '?')} rank(s).", ""]
    figs = _rom_figure(r, figures, experiments) if r.kind == "rom" else None
    drawn = _lifting_figures(r, figures) if r.kind == "lifting" else None
    for fig in figs or drawn or _copy_figures(r, figures):
        md += [f"![{fig.stem}](figures/{fig.name})", ""]
    sources = s.get("experiment_sources")
    if figs:
        sources = sorted({*(sources or []),
                          *(p.source for p in experiments if p.stage == s.get("stage"))})
    if sources:
        md += ["Experimental data: " + "; ".join(sources) + ".", ""]
    if r.kind == "rom":
        stage = str(s.get("stage"))
        preload = float(s.get("preload_N") or 0.0)
        covered = {p.level for p in [*reference_rom(stage, preload), *shipped_rom(stage),
                                     *experiments] if p.stage == stage}
        missing = [f"Note: {missing_rom_note(lv)}." for lv in s.get("rom_deg", {})
                   if lv not in covered]
        md += [*missing, ""] if missing else []
    return md


#: The shipped experimental data, as the last section of the report lists it.
SHIPPED_DATA = [
    "- Intact L4-L5 ROM at 10 N m (prediction): Yamamoto I, Panjabi MM, Crisco T, Oxland T. Spine "
    "1989;14:1256-60.",
    "- L4-L5 disc alone (prediction): Han et al. 2010 polynomials (AnyBody Managed Model "
    "Repository), checked against Heuer et al. 2007, J Biomech 40:271-280.",
    "- L4-L5 ROM at every step-wise condition, 1-10 N m: Heuer F, Schmidt H, Klezl Z, Claes L, "
    "Wilke HJ. J Biomech 2007;40:271-280 (Table 1, medians of 8 specimens); nucleus pressure "
    "under flexion and extension at the same conditions: Heuer et al. J Biomech 2007;40:795-803 "
    "(Figs. 7-8).",
    "- Intact L5-S1 ROM: Panjabi MM, Oxland TR, Yamamoto I, Crisco JJ. JBJS-Am 1994;76:413-24 "
    "(10 N m, 100 N preload, mean +- SD of 9 specimens); Guan Y, Yoganandan N, Moore J, et al. "
    "J Biomech 2007;40:1975-80 (0.5-4 N m, no preload, mean +- SD of 10 columns).",
    "- Ligament force-elongation curves to failure: Pintar FA, Yoganandan N, Myers T, Elhagediab "
    "A, Sances A. J Biomech 1992;25:1351-6 (Fig. 1, L4-S1 group); ITL: Chazal et al. 1985.",
    "- Nucleus pressure under 2000 N: Adams MA, McNally DS, Dolan P. JBJS-Br "
    "1996;78:965 (1.74 +- 0.52 MPa).",
    "- Unloaded in vivo L4-L5 pressure (lying prone): Wilke et al. Spine 1999;24:755 "
    "(0.10 MPa)."]

LIFTING_NOTE = (
    "C, S, M: compression, shear and net moment of the link-segment load model at "
    "each level; IDP and the fibre values from the FE segment at the end of its ramp (a ramp "
    "stopped early says so in the last column). The fibre strain and stress are judged on "
    "the sectors' 95 % volume quantiles (p95); the largest cell value (max) is shown beside "
    "it, not judged (spinefem/occupational/lifting.py says why). Limits: NIOSH 1981 action "
    "limit 3400 N and maximum permissible 6400 N; the tissue limits are screening values with "
    "their sources in spinefem/occupational/lifting.py (TissueLimits).")


def report_markdown(content: ReportContent, figures: Path) -> str:
    """The text of report.md; copies (or draws) each result's figures into ``figures``."""
    header = ["quantity", "case", "model", "experiment", "difference", "tolerance", "verdict",
              "source", "model result"]
    groups = {g: [r for r in content.rows if r.group == g] for g in (TARGET, PREDICTION, USER)}
    counts = {g: "{} pass, {} fail, {} not run".format(*tally(rows))
              for g, rows in groups.items()}
    md = ["# spinefem validation report", "",
          f"Targets (what the model is calibrated on and must meet): **{counts[TARGET]}** "
          f"({len(groups[TARGET])} rows). Predictions (published data the calibration did not "
          f"use): **{counts[PREDICTION]}** ({len(groups[PREDICTION])} rows)."
          + (f" User data: **{counts[USER]}** ({len(groups[USER])} rows)." if groups[USER]
             else "")
          + f" Tolerances: {tolerance_summary()}.", ""]
    md += ["## Targets", "", _md_table(header, [r.cells() for r in groups[TARGET]]), "",
           "A step-wise line counts points (the misses are listed in the step-wise section); "
           "the L5-S1 rows without a preload count Guan et al.'s points of one direction within "
           f"{L5S1_SDS:g} SD and give the farthest in SDs (+ more flexible than the mean).", ""]
    md += ["## Predictions (not used by the calibration)", "",
           _md_table(header, [r.cells() for r in groups[PREDICTION]]), ""]
    if groups[USER]:
        md += ["## User data (report --experiments)", "",
               _md_table(header, [r.cells() for r in groups[USER]]), ""]
    md += ["Units: degrees for rotations, MPa for pressures, N for forces. ROM is the rotation of "
           "the level's cranial vertebra relative to its caudal one (L4 to L5, L5 to S1) at the "
           "experimental moment (model curve interpolated), from runs with the experiment's "
           "axial preload.", ""]
    for r in content.results:
        if r.kind == "stepwise":
            md += _stepwise_section(r)
    if content.stress is not None:
        md += _stress_section(content.stress)
    lifting = [r for r in content.results if r.kind == "lifting"]
    if lifting:
        md += ["## Workers lifting and carrying", "", lifting_table(lifting), "", LIFTING_NOTE,
               ""]
    for kind in ("rom", "stepwise", "disc_response", "compression", "ligaments", "lifting"):
        mine = [r for r in content.results if r.kind == kind]
        if not mine:
            continue
        md += [f"## {TITLES[kind]}", ""]
        for r in mine:
            md += _result_section(r, figures, content.experiments)
    md += ["## Experimental data (shipped with spinefem)", "", *SHIPPED_DATA, ""]
    if content.notes:
        md += ["## Notes", "", *(f"- {n}" for n in content.notes), ""]
    return "\n".join(md)


def write_report(out: Path, content: ReportContent, config: Any = None) -> str:
    """Write report.md (figures copied to out/figures) and report.json; returns the markdown."""
    from spinefem.io.outputs import atomic_write_json, atomic_write_text, provenance

    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    text = report_markdown(content, figures)
    atomic_write_text(out / "report.md", text)
    atomic_write_json(out / "report.json", {
        "rows": [r.__dict__ for r in content.rows],
        "results": [{"kind": r.kind, "path": str(r.path)} for r in content.results],
        "stress": content.stress, **provenance(config)})
    return text


def _largest(sectors: dict[str, dict[str, float]], key: str, scale: float = 1.0,
             zero: float = 0.0) -> str:
    """``value (sector)`` of the largest ``key`` over a level's sectors ("-" if absent)."""
    have = {k: v[key] for k, v in sectors.items() if v.get(key) is not None}
    if not have:
        return "-"
    where = max(have, key=lambda k: have[k])
    return f"{scale * (have[where] - zero):.3g} ({where})"


def lifting_table(results: Sequence[Result]) -> str:
    """Markdown table of lifting results (``spinefem lifting`` summaries), one row per level.

    The fibre strain (%) and fibre stress (MPa) of each level: the largest 95 % volume
    quantile over the sectors (p95, the value the margins judge) and the largest cell value
    (max, shown, not judged); the last columns give the task's judged margins.
    """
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
        judged = _judged(s.get("margins") or {})
        for level, loads in s["loads"].items():
            c = loads["compression_N"]
            niosh = ("above maximum permissible" if c > permissible else
                     "above action limit" if c > action else "below action limit")
            idp = (s.get("idp_MPa") or {}).get(level)
            secs = sectors.get(level, {})
            rows.append([s["task"].get("name", r.path.name), level, f"{c:.0f}",
                         f"{loads['shear_N']:.0f}", f"{loads['moment_Nm']:.1f}", niosh,
                         _fmt(idp), _largest(secs, "fibre_stretch_p95", 100.0, 1.0),
                         _largest(secs, "fibre_stretch", 100.0, 1.0),
                         _largest(secs, "fibre_stress_MPa_p95"),
                         _largest(secs, "fibre_stress_MPa"), judged, fe])
    return _md_table(["task", "level", "C (N)", "S (N)", "M (N m)", "NIOSH", "IDP (MPa)",
                      "fibre strain p95 % (sector)", "fibre strain max %",
                      "fibre stress p95 MPa (sector)", "fibre stress max MPa",
                      "judged (p95, both levels): fraction of limit", "FE"], rows)


def _judged(margins: dict[str, Any]) -> str:
    """The task's judged fractions of the strain and stress limits (the p95 measure)."""
    parts = []
    for key, label in (("fibre_stretch", "strain"), ("fibre_stress_MPa", "stress")):
        m = margins.get(key)
        if m and m.get("measure") == "p95":
            parts.append(f"{label} {m['fraction_of_limit']:.0%}"
                         + (" (at or above)" if m["fraction_of_limit"] >= 1.0 else ""))
    return ", ".join(parts) or "-"


def _lifting_figures(result: Result, figures: Path) -> list[Path]:
    """A lifting result's posture figure copied and its sector figure redrawn from summary.json.

    Redrawn so that every run shows the judged 95 % quantiles beside the largest values,
    whichever version of the figure its run wrote.
    """
    from spinefem.occupational.lifting import TissueLimits
    from spinefem.plots.lifting import plot_sectors

    s = result.summary
    out = []
    src = result.path / "posture.png"
    if src.exists():
        out.append(figures / f"lifting_{result.path.name}_posture.png")
        shutil.copyfile(src, out[-1])
    if s.get("fe") and s.get("sectors"):
        tissue = (s.get("limits") or {}).get("tissue") or {}
        out.append(figures / f"lifting_{result.path.name}_sectors.png")
        plot_sectors(s, out[-1], TissueLimits(**tissue))
    return out


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def _stress_sections(config: Any, path: Path, segment: str, force_N: float,
                     refine: int | None) -> dict[str, Any]:
    """Compute the mid-height sections and draw them into ``path`` (collective; rank 0 draws).

    Returns the record report.json stores (:meth:`StressSections.to_json`).
    """
    from mpi4py import MPI

    from spinefem.measures.sections import run_stress_sections
    from spinefem.plots.report import plot_stress_sections

    result = run_stress_sections(config, segment=segment, force_N=force_N, refine=refine)
    record = result.to_json()
    if MPI.COMM_WORLD.rank == 0:
        plot_stress_sections(result.sections, path, title=f"{segment} intact, swollen, "
                             f"{result.force_N:g} N follower compression: mid-height sections")
    return record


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

    from spinefem.io.outputs import prepare_output_dir
    from spinefem.names import DIRECTIONS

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
        stress_record = _stress_sections(config, path / "figures" / "stress_sections.png",
                                         stress_segment, stress_force_N, refine)
    if not results:
        notes.append("No study results were given (--from) or run (--run).")
    content = ReportContent(results, acceptance_rows(results, experiments), stress_record,
                            notes, list(experiments))
    if comm.rank == 0:
        write_report(path, content, config)
    comm.barrier()
    return content
