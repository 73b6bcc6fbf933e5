"""Side-by-side comparison of the four canonical 50 kg tasks: figure, table, report.

Reads results/lifting/<task>/summary.json written by the four study scripts
(lifting_stoop_50kg.py, lifting_squat_50kg.py, carry_back_50kg.py, carry_shoulder_50kg.py) and
writes to --out (default results/lifting/comparison): lifting_comparison.png, lifting.csv (per
task and level: loads, IDP, the judged 95 % volume quantiles and the largest cell values of the
fibre strain and stress, margins, verdict), lifting_sectors.csv (the same per sector),
lifting_ligaments.csv (per ligament and level: force, elongation, failure force, fraction of
failure) and lifting.md (a markdown section for the report). A task whose summary is missing is
run with the load model only (``spinefem lifting --canonical TASK --no-fe``) so the table is
never silently short; an FE ramp that stopped early is shown with its load fraction.

Run: .venv/bin/python studies/lifting_comparison.py [--results results/lifting] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np

from spinefem.cli import main as cli
from spinefem.io.outputs import atomic_write_csv, atomic_write_text
from spinefem.names import LEVELS
from spinefem.occupational.lifting import TissueLimits

log = logging.getLogger("lifting_comparison")

TASKS = {"stoop_50kg": "stoop lift", "squat_50kg": "squat lift, load close",
         "carry_back_50kg": "carry on the back", "carry_shoulder_50kg": "carry on one shoulder"}


def load_summaries(results: Path) -> dict[str, dict]:
    """The four summaries (load model only for those not run yet)."""
    out = {}
    for name in TASKS:
        path = results / name / "summary.json"
        if not path.is_file():
            log.warning("%s missing: running the load model only", path)
            only = results / f"{name}_load_model_only"
            code = cli(["lifting", "--canonical", name, "--no-fe", "--force", "--out", str(only)])
            if code:
                raise SystemExit(code)
            path = only / "summary.json"
        out[name] = json.loads(path.read_text())
    return out


def _fe(s: dict) -> bool:
    return bool(s.get("fe")) and "sectors" in s


SECTORS = ["anterior", "antero-lateral", "lateral", "postero-lateral", "posterior"]


def _largest(secs: dict, key: str) -> tuple[str, float]:
    """(sector, value) of the largest ``key`` over a level's sectors."""
    top = max(secs, key=lambda k: secs[k][key])
    return top, float(secs[top][key])


def verdict(strain_p95: float, stress_p95_MPa: float, limits: TissueLimits) -> str:
    """What the judged values (95 % volume quantiles) say against the tissue limits."""
    over = [name for name, bad in (
        ("fibre strain", strain_p95 >= limits.fibre_failure_stretch),
        ("fibre stress", stress_p95_MPa >= limits.lamella_strength_MPa)) if bad]
    return "within the limits" if not over else " and ".join(over) + " at or above the limit"


def level_values(p: dict, lv: str, limits: TissueLimits) -> dict:
    """A posture's judged (p95) and largest (max) fibre strain and stress at one level.

    Strains in percent (stretch - 1); the margins are limit - p95 (the same quantity and
    measure as :func:`spinefem.occupational.lifting.margins`, at this level alone).
    """
    secs = p["sectors"][lv]
    s95, e95 = _largest(secs, "fibre_stretch_p95")
    smx, emx = _largest(secs, "fibre_stretch")
    t95, f95 = _largest(secs, "fibre_stress_MPa_p95")
    tmx, fmx = _largest(secs, "fibre_stress_MPa")
    return {"fibre_strain_p95_pct": 100 * (e95 - 1), "fibre_strain_p95_sector": s95,
            "fibre_strain_max_pct": 100 * (emx - 1), "fibre_strain_max_sector": smx,
            "fibre_stress_p95_MPa": f95, "fibre_stress_p95_sector": t95,
            "fibre_stress_max_MPa": fmx, "fibre_stress_max_sector": tmx,
            "strain_margin_pct": 100 * (limits.fibre_failure_stretch - e95),
            "stress_margin_MPa": limits.lamella_strength_MPa - f95,
            "verdict": verdict(e95, f95, limits)}


HEADER = ["task", "level", "compression_N", "shear_N", "shear_lateral_N", "moment_Nm",
          "axial_moment_load_model_Nm", "niosh_zone", "idp_MPa", "fibre_strain_p95_pct",
          "fibre_strain_p95_sector", "fibre_strain_max_pct", "fibre_strain_max_sector",
          "fibre_stress_p95_MPa", "fibre_stress_p95_sector", "fibre_stress_max_MPa",
          "fibre_stress_max_sector", "strain_margin_pct", "stress_margin_MPa", "verdict",
          "converged", "load_factor", "fe_seconds"]


def table_rows(summaries: dict[str, dict], limits: TissueLimits | None = None) -> list[list]:
    """One row per task and level (:data:`HEADER`)."""
    limits = limits or TissueLimits()
    rows = []
    for name, s in summaries.items():
        p = s["postures"][0]
        for lv in LEVELS:
            lo = p["loads"][lv]
            row = [name, lv, lo["compression_N"], lo["shear_N"], lo["shear_lateral_N"],
                   lo["moment_Nm"], lo["residual_moment_Nm"]["axial_rotation"], lo["niosh_zone"]]
            if _fe(s):
                v = level_values(p, lv, limits)
                row += [p["idp_MPa"][lv], *(v[k] for k in HEADER[9:20]), p["converged"],
                        p["load_factor"], p["seconds"]]
            else:
                row += [""] * (len(HEADER) - len(row))
            rows.append(row)
    return rows


SECTOR_HEADER = ["task", "level", "sector", "fibre_strain_p95_pct", "fibre_strain_max_pct",
                 "fibre_stress_p95_MPa", "fibre_stress_max_MPa"]


def sector_rows(summaries: dict[str, dict]) -> list[list]:
    """One row per task, level and sector: p95 and largest fibre strain (%) and stress (MPa)."""
    rows = []
    for name, s in summaries.items():
        if not _fe(s):
            continue
        for lv in LEVELS:
            for sec, v in s["postures"][0]["sectors"][lv].items():
                rows.append([name, lv, sec, 100 * (v["fibre_stretch_p95"] - 1),
                             100 * (v["fibre_stretch"] - 1), v["fibre_stress_MPa_p95"],
                             v["fibre_stress_MPa"]])
    return rows


LIGAMENT_HEADER = ["task", "level", "ligament", "force_N", "force_max_fibre_N", "elongation_mm",
                   "elongation_max_mm", "failure_N", "fraction_of_failure"]


def ligament_rows(summaries: dict[str, dict]) -> list[list]:
    """One row per task, level and ligament: its force against its failure force.

    The fraction of failure is the force of the most stretched fibre (``force_max_fibre_N``;
    a summary without it: the ligament's force) over the failure force
    (:func:`spinefem.validation.ligaments.failure_force_N`); elongations are blank in a
    summary that recorded forces only.
    """
    from spinefem.validation.ligaments import failure_force_N

    rows = []
    for name, s in summaries.items():
        if not _fe(s):
            continue
        p = s["postures"][0]
        states = p.get("ligaments") or {k: {"force_N": f} for k, f in p["ligaments_N"].items()}
        for key, st in states.items():
            level, lig = key.split()
            fmax = st.get("force_max_fibre_N", st["force_N"])
            failure = failure_force_N(lig, level)
            rows.append([name, level, lig, st["force_N"], fmax, st.get("elongation_mm", ""),
                         st.get("elongation_max_mm", ""), failure, fmax / failure])
    return rows


def largest_fractions(rows: list[list]) -> dict[str, list]:
    """Per ligament the row of :func:`ligament_rows` with the largest fraction of failure."""
    out: dict[str, list] = {}
    for r in rows:
        if r[2] not in out or r[8] > out[r[2]][8]:
            out[r[2]] = r
    return out


def _sector_bars(ax, summaries: dict[str, dict], q: str, title: str, limit: float) -> None:
    """Judged values (p95) as bars per sector (largest of both levels), the maxima as marks."""
    names = list(summaries)
    x = np.arange(len(names))
    ws = 0.8 / len(SECTORS)
    for j, sec in enumerate(SECTORS):
        p95, peak = [], []
        for n in names:
            s = summaries[n]
            if not _fe(s):
                p95.append(np.nan)
                peak.append(np.nan)
                continue
            vals = [s["postures"][0]["sectors"][lv][sec] for lv in LEVELS]
            off = 1.0 if q == "fibre_stretch" else 0.0
            scale = 100.0 if q == "fibre_stretch" else 1.0
            p95.append(scale * (max(v[f"{q}_p95"] for v in vals) - off))
            peak.append(scale * (max(v[q] for v in vals) - off))
        xs = x - 0.4 + (j + 0.5) * ws
        bars = ax.bar(xs, p95, ws, label=f"{sec} (p95)")
        ax.plot(xs, peak, "v", color=bars.patches[0].get_facecolor(), mec="k", ms=5,
                label="largest cell value (not judged)" if j == 0 else None)
    ax.axhline(limit, color="r", ls="--", label="limit (screening value)")
    ax.set_title(title, fontsize=10)


def plot(summaries: dict[str, dict], path: Path, limits: TissueLimits) -> None:
    """Compression, IDP, fibre strain and stress by sector (p95 judged, maxima marked) and
    the ligaments' fraction of failure, per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summaries)
    x = np.arange(len(names))
    w = 0.38
    fig, axes = plt.subplots(2, 3, figsize=(18, 8.5))
    ax = axes[0, 0]
    for k, lv in enumerate(LEVELS):
        ax.bar(x + (k - 0.5) * w, [summaries[n]["postures"][0]["loads"][lv]["compression_N"]
                                   for n in names], w, label=lv)
    ax.axhline(3400, color="orange", ls="--", label="NIOSH action limit 3400 N")
    ax.axhline(6400, color="r", ls="--", label="NIOSH max. permissible 6400 N")
    ax.set_title("disc compression (load model)", fontsize=10)
    ax.set_ylabel("N")
    ax = axes[0, 1]
    for k, lv in enumerate(LEVELS):
        vals = [summaries[n]["postures"][0]["idp_MPa"][lv] if _fe(summaries[n]) else np.nan
                for n in names]
        bars = ax.bar(x + (k - 0.5) * w, vals, w, label=lv)
        for b, n in zip(bars, names, strict=True):
            p = summaries[n]["postures"][0]
            if _fe(summaries[n]) and not p["converged"]:
                ax.text(b.get_x() + b.get_width() / 2, b.get_height(),
                        f"at {p['load_factor']:.0%}", ha="center", va="bottom", fontsize=7)
    ax.axhline(limits.idp_lifting_round_back_MPa, color="r", ls="--",
               label="in vivo, 20 kg, round back (Wilke 1999)")
    ax.axhline(limits.idp_lifting_bent_knees_MPa, color="orange", ls="--",
               label="in vivo, 20 kg, bent knees (Wilke 1999)")
    ax.set_title("nucleus pressure (FE)", fontsize=10)
    ax.set_ylabel("MPa")
    ax = axes[0, 2]
    rows = ligament_rows(summaries)
    ligs = sorted({r[2] for r in rows})
    wl = 0.8 / max(len(ligs), 1)
    for j, lig in enumerate(ligs):
        vals = [max((r[8] for r in rows if r[0] == n and r[2] == lig), default=np.nan)
                for n in names]
        ax.bar(x - 0.4 + (j + 0.5) * wl, vals, wl, label=lig)
    ax.axhline(1.0, color="r", ls="--", label="failure force (Pintar et al. 1992)")
    ax.set_title("ligament force / failure force (larger of both levels)", fontsize=10)
    _sector_bars(axes[1, 0], summaries, "fibre_stretch",
                 "fibre strain (%), 95 % volume quantile per sector (judged)",
                 100 * (limits.fibre_failure_stretch - 1.0))
    _sector_bars(axes[1, 1], summaries, "fibre_stress_MPa",
                 "fibre stress (MPa), 95 % volume quantile per sector (judged)",
                 limits.lamella_strength_MPa)
    axes[1, 2].axis("off")
    for ax in axes.flat[:5]:
        ax.set_xticks(x, [TASKS[n] for n in names], fontsize=8)
        ax.legend(fontsize=6)
    fig.suptitle("50 kg bag: four ways to lift or carry it (L4-S1 intact model, both levels)",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fe_cell(r: list) -> str:
    return (f"converged, {r[22]:.0f} s" if r[20] else f"stopped at {r[21]:.0%} of the load")


def markdown(summaries: dict[str, dict], rows: list[list], limits: TissueLimits) -> str:
    """The report section: loads and judged values per task and level, sectors, ligaments."""
    lines = ["## Workers lifting and carrying a 50 kg bag", "",
             "Four canonical tasks (spinefem/data/task_*.toml) through the link-segment load "
             "model (spinefem/occupational/loadmodel.py) and the intact L4-S1 FE model after "
             "swelling (spinefem/occupational/lifting.py: muscle compression as follower "
             "forces, weights as dead loads on L4 and L5, moments that leave only the residual "
             "axial moment about each disc, capped at "
             f"{next(iter(summaries.values()))['options']['axial_moment_cap_Nm']:g} N*m).", "",
             "The fibre strain and stress are judged on each sector's 95 % volume quantile "
             "(p95: exceeded by 5 % of the sector's annulus volume); the largest cell value "
             "(max) is shown beside it and not judged (spinefem/occupational/lifting.py says "
             "why; docs/validation/refinement.md).", "",
             "![comparison](lifting_comparison.png)", "",
             "| task | level | C (N) | S (N) | M (N*m) | NIOSH | IDP (MPa) | fibre strain p95 "
             "(sector) | max | fibre stress p95 MPa (sector) | max | margins: strain, stress "
             "| verdict (p95) | FE |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = (f"| {TASKS[r[0]]} | {r[1]} | {r[2]:.0f} | {r[3]:.0f} | {r[5]:.1f} | "
                f"{r[7].replace('_', ' ')} |")
        if r[8] == "":
            lines.append(head + " | | | | | | | load model only |")
            continue
        lines.append(head + f" {r[8]:.2f} | {r[9]:.1f} % ({r[10]}) | {r[11]:.1f} % ({r[12]}) | "
                     f"{r[13]:.2f} ({r[14]}) | {r[15]:.2f} ({r[16]}) | "
                     f"{r[17]:+.1f} %, {r[18]:+.2f} MPa | {r[19]} | {_fe_cell(r)} |")
    lines += ["", "Limits used (screening values, see spinefem/occupational/lifting.py "
              "TissueLimits): "
              f"fibre failure strain {limits.fibre_failure_stretch - 1:.0%}; weakest lamella "
              f"strength {limits.lamella_strength_MPa:g} MPa; in vivo IDP lifting 20 kg "
              f"{limits.idp_lifting_round_back_MPa:g} MPa (round back) and "
              f"{limits.idp_lifting_bent_knees_MPa:g} MPa (bent knees), Wilke et al. 1999, "
              "Spine 24:755; NIOSH 1981 action limit 3400 N, maximum permissible 6400 N. "
              "Margin = limit - p95.", ""]
    secs = sector_rows(summaries)
    if secs:
        lines += ["### Per sector: fibre strain (%) and fibre stress (MPa), p95 / max", "",
                  "| task | level | " + " | ".join(SECTORS) + " |",
                  "|---|---|" + "---|" * len(SECTORS)]
        for name in summaries:
            for lv in LEVELS:
                mine = {r[2]: r for r in secs if r[0] == name and r[1] == lv}
                if mine:
                    lines.append(f"| {TASKS[name]} | {lv} | " + " | ".join(
                        f"{mine[s][3]:.1f} / {mine[s][4]:.1f} %; {mine[s][5]:.2f} / "
                        f"{mine[s][6]:.2f}" for s in SECTORS) + " |")
        lines.append("")
    ligs = ligament_rows(summaries)
    if ligs:
        lines += ["### Ligament forces against their failure forces", "",
                  "Per ligament the largest force of the four tasks (the force of its most "
                  "stretched fibre where recorded) over the failure force of Pintar et al. "
                  "1992 (J Biomech 25:1351, mean failure point; the ITL: Chazal et al. 1985 "
                  "stiffness times failure elongation; spinefem/validation/ligaments.py).", "",
                  "| ligament | task | level | force (N) | elongation (mm) | failure (N) | "
                  "fraction of failure |", "|---|---|---|---|---|---|---|"]
        for lig, r in sorted(largest_fractions(ligs).items()):
            elong = "-" if r[6] == "" else f"{r[6]:.2f}"
            lines.append(f"| {lig} | {TASKS[r[0]]} | {r[1]} | {r[4]:.0f} | {elong} | "
                         f"{r[7]:.0f} | {r[8]:.2f} |")
        top = max(ligs, key=lambda r: r[8])
        lines += ["", ("No ligament reaches its failure force" if top[8] < 1 else
                       "**A ligament reaches its failure force**")
                  + f" (largest: {top[2]} at {top[1]}, {top[8]:.0%}, {TASKS[top[0]]}).", ""]
    for name, s in summaries.items():
        p = s["postures"][0]
        if _fe(s):
            a = p["applied"]
            lines.append(f"- {TASKS[name]}: axial moment of the load model "
                         + ", ".join(f"{lv} {v:.1f}" for lv, v in
                                     a["axial_moment_uncapped_Nm"].items())
                         + " N*m, applied " + ", ".join(f"{v:.1f}" for v in
                                                        a["axial_moment_Nm"].values())
                         + " N*m; level rotations (deg, x/y/z) "
                         + "; ".join(f"{lv} " + "/".join(f"{r:.1f}" for r in v)
                                     for lv, v in p["level_rotation_deg"].items()) + ".")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Read, tabulate, plot, write."""
    from spinefem.logs import setup_logging

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results/lifting")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    setup_logging()
    results = Path(args.results)
    out = Path(args.out) if args.out else results / "comparison"
    out.mkdir(parents=True, exist_ok=True)
    limits = TissueLimits()
    summaries = load_summaries(results)
    rows = table_rows(summaries, limits)
    atomic_write_csv(out / "lifting.csv", HEADER, rows)
    atomic_write_csv(out / "lifting_sectors.csv", SECTOR_HEADER, sector_rows(summaries))
    atomic_write_csv(out / "lifting_ligaments.csv", LIGAMENT_HEADER, ligament_rows(summaries))
    plot(summaries, out / "lifting_comparison.png", limits)
    atomic_write_text(out / "lifting.md", markdown(summaries, rows, limits))
    log.info("wrote %s", out)


if __name__ == "__main__":
    main()
