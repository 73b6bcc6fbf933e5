"""Side-by-side comparison of the four canonical 50 kg tasks: figure, table, report.

Reads results/lifting/<task>/summary.json written by the four study scripts
(lifting_stoop_50kg.py, lifting_squat_50kg.py, carry_back_50kg.py, carry_shoulder_50kg.py) and
writes to --out (default results/lifting/comparison): lifting_comparison.png, lifting.csv and
lifting.md (a markdown section for the report). A task whose summary is missing is run with the
load model only (``spinefem lifting --canonical TASK --no-fe``) so the table is never silently
short; an FE ramp that stopped early is shown with its load fraction.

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
            out = results / f"{name}_load_model_only"
            code = cli(["lifting", "--canonical", name, "--no-fe", "--force", "--out", str(out)])
            if code:
                raise SystemExit(code)
            path = out / "summary.json"
        out[name] = json.loads(path.read_text())
    return out


def _fe(s: dict) -> bool:
    return bool(s.get("fe")) and "sectors" in s


def table_rows(summaries: dict[str, dict]) -> list[list]:
    """One row per task and level."""
    rows = []
    for name, s in summaries.items():
        p = s["postures"][0]
        for lv in LEVELS:
            lo = p["loads"][lv]
            row = [name, lv, lo["compression_N"], lo["shear_N"], lo["shear_lateral_N"],
                   lo["moment_Nm"], lo["residual_moment_Nm"]["axial_rotation"], lo["niosh_zone"]]
            if _fe(s):
                secs = p["sectors"][lv]
                top = max(secs, key=lambda k: secs[k]["fibre_stretch"])
                tops = max(secs, key=lambda k: secs[k]["fibre_stress_MPa"])
                row += [p["idp_MPa"][lv], secs[top]["fibre_stretch"], top,
                        secs[tops]["fibre_stress_MPa"], tops, p["converged"], p["load_factor"],
                        p["seconds"]]
            else:
                row += [""] * 8
            rows.append(row)
    return rows


HEADER = ["task", "level", "compression_N", "shear_N", "shear_lateral_N", "moment_Nm",
          "axial_moment_load_model_Nm", "niosh_zone", "idp_MPa", "fibre_stretch_peak",
          "fibre_stretch_sector", "fibre_stress_peak_MPa", "fibre_stress_sector", "converged",
          "load_factor", "fe_seconds"]


def plot(summaries: dict[str, dict], path: Path, limits: TissueLimits) -> None:
    """Compression, IDP, peak fibre strain by sector and fibre stress by sector, per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summaries)
    x = np.arange(len(names))
    w = 0.38
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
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
    sectors = ["anterior", "antero-lateral", "lateral", "postero-lateral", "posterior"]
    for ax, q, title, lim in ((axes[1, 0], "fibre_stretch", "peak fibre strain (both levels)",
                               limits.fibre_failure_stretch - 1.0),
                              (axes[1, 1], "fibre_stress_MPa", "peak fibre stress (MPa)",
                               limits.lamella_strength_MPa)):
        ws = 0.8 / len(sectors)
        for j, sec in enumerate(sectors):
            vals = []
            for n in names:
                s = summaries[n]
                if not _fe(s):
                    vals.append(np.nan)
                    continue
                v = max(s["postures"][0]["sectors"][lv][sec][q] for lv in LEVELS)
                vals.append(v - 1.0 if q == "fibre_stretch" else v)
            ax.bar(x - 0.4 + (j + 0.5) * ws, vals, ws, label=sec)
        ax.axhline(lim, color="r", ls="--", label="limit (screening value)")
        ax.set_title(title, fontsize=10)
    for ax in axes.flat:
        ax.set_xticks(x, [TASKS[n] for n in names], fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle("50 kg bag: four ways to lift or carry it (L4-S1 intact model)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def markdown(summaries: dict[str, dict], rows: list[list], limits: TissueLimits) -> str:
    """The report section."""
    lines = ["## Workers lifting and carrying a 50 kg bag", "",
             "Four canonical tasks (spinefem/data/task_*.toml) through the link-segment load "
             "model (spinefem/occupational/loadmodel.py) and the intact L4-S1 FE model after "
             "swelling (spinefem/occupational/lifting.py: muscle compression as follower "
             "forces, weights as dead loads on L4 and L5, moments that leave only the residual "
             "axial moment about each disc, capped at "
             f"{next(iter(summaries.values()))['options']['axial_moment_cap_Nm']:g} N*m).", "",
             "![comparison](lifting_comparison.png)", "",
             "| task | level | C (N) | S (N) | M (N*m) | NIOSH | IDP (MPa) | peak fibre strain "
             "(sector) | peak fibre stress MPa (sector) | FE |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        fe = "load model only" if r[8] == "" else (
            f"converged, {r[15]:.0f} s" if r[13] else f"stopped at {r[14]:.0%} of the load")
        idp = "" if r[8] == "" else f"{r[8]:.2f}"
        fs = "" if r[8] == "" else f"{r[9] - 1:.1%} ({r[10]})"
        ss = "" if r[8] == "" else f"{r[11]:.2f} ({r[12]})"
        lines.append(f"| {TASKS[r[0]]} | {r[1]} | {r[2]:.0f} | {r[3]:.0f} | {r[5]:.1f} | "
                     f"{r[7].replace('_', ' ')} | {idp} | {fs} | {ss} | {fe} |")
    lines += ["", "Limits used (screening values, see spinefem/occupational/lifting.py "
              "TissueLimits): "
              f"fibre failure strain {limits.fibre_failure_stretch - 1:.0%}; weakest lamella "
              f"strength {limits.lamella_strength_MPa:g} MPa; in vivo IDP lifting 20 kg "
              f"{limits.idp_lifting_round_back_MPa:g} MPa (round back) and "
              f"{limits.idp_lifting_bent_knees_MPa:g} MPa (bent knees), Wilke et al. 1999, "
              "Spine 24:755; NIOSH 1981 action limit 3400 N, maximum permissible 6400 N.", ""]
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
    rows = table_rows(summaries)
    atomic_write_csv(out / "lifting.csv", HEADER, rows)
    plot(summaries, out / "lifting_comparison.png", limits)
    atomic_write_text(out / "lifting.md", markdown(summaries, rows, limits))
    log.info("wrote %s", out)


if __name__ == "__main__":
    main()
