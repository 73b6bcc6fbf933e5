"""Disc loads and stresses of a worker lifting or carrying (load model, then the FE segment).

The task comes from --task FILE (TOML, see spinefem/occupational/task.py and
spinefem/data/task_*.toml) or --canonical NAME, and the options below override it (or build it
from the defaults). The load model gives compression, shear and moments at L4-L5 and L5-S1
(with the NIOSH limits); unless --no-fe, the intact L4-S1 model is swollen and loaded with them
(see spinefem/occupational/lifting.py).

Writes DIR/summary.json (loads, idp_MPa, sector peaks and 95 % volume quantiles, the
outer-annulus surface strain, limits and margins judged on the quantiles, provenance),
DIR/postures.csv, DIR/posture_<i>.csv (every increment of each posture), DIR/posture.png
(sketch with the forces) and DIR/sectors.png (bar charts by sector). A ramp that does not
converge is reported at its last converged load fraction (exit code 3).

Each posture's ramp lands on the load fractions 0.25, 0.5, 0.75 and 1. While it runs,
DIR/cases holds the run record (lifting.json: the options), one record per posture
(posture_<i>.json), the swollen state (swelling.state) and the model state at the last of
those fractions the current posture reached (posture_<i>.state<k>), each written then renamed.
--resume continues the run in DIR: completed postures are kept (converged or not), an
interrupted one (killed, or stopped by --max-minutes) continues from its last saved fraction
with the same numbers as an uninterrupted run (on the same number of ranks; otherwise it starts
again), and the swelling is not solved again. The states are removed once every posture is
complete. --resume with other options or another configuration (the values --config resolves
to) than the stored run is an error (exit code 2).
"""

from __future__ import annotations

import argparse

from spinefem.io import fields
from spinefem.occupational.task import CANONICAL_TASKS, HOLDS, POSTURE_KINDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem lifting``."""
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--task", metavar="FILE", help="task TOML file")
    src.add_argument("--canonical", choices=list(CANONICAL_TASKS),
                     help="one of the canonical tasks shipped with spinefem")
    parser.add_argument("--mass-kg", type=float, help="load mass (kg)")
    parser.add_argument("--hold", choices=HOLDS, help="how the load is held")
    parser.add_argument("--side", choices=("right", "left"), help="side of an asymmetric hold")
    parser.add_argument("--posture", choices=POSTURE_KINDS, help="lifting technique")
    parser.add_argument("--trunk-flexion-deg", type=float, help="trunk inclination (deg)")
    parser.add_argument("--load-distance-mm", type=float,
                        help="horizontal distance of the load in front of L5-S1 (mm)")
    parser.add_argument("--lateral-lean-deg", type=float, help="sideways lean, + right (deg)")
    parser.add_argument("--twist-deg", type=float, help="axial twist, + left (deg)")
    parser.add_argument("--body-mass-kg", type=float, help="worker body mass (kg)")
    parser.add_argument("--stature-mm", type=float, help="worker stature (mm)")
    parser.add_argument("--fe", action=argparse.BooleanOptionalAction, default=True,
                        help="run the FE model (default) or the load model only (--no-fe)")
    parser.add_argument("--axial-moment-cap-Nm", type=float, default=None,
                        help="cap on the passive axial moment (N*m, default 10; see "
                             "spinefem/occupational/lifting.py)")
    parser.add_argument("--max-minutes", type=float, default=None,
                        help="wall-time budget: a ramp still running then stops and is reported "
                             "at its last converged load fraction (exit code 3); --resume "
                             "continues it")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out (same options and configuration): "
                             "completed postures are kept, an interrupted one continues from "
                             "its last saved load fraction (states in DIR/cases, removed once "
                             "complete)")
    fields.add_argument(parser, "the load fraction of the posture (0 to 1)")


def build_task(args: argparse.Namespace):
    """The task of the command line (file or canonical, then option overrides)."""
    from spinefem.occupational.task import Task, load_task, task_from_options

    base = (load_task(args.task) if args.task else
            Task.canonical(args.canonical) if args.canonical else None)
    return task_from_options(
        base, mass_kg=args.mass_kg, hold=args.hold, side=args.side, posture=args.posture,
        trunk_flexion_deg=args.trunk_flexion_deg, load_distance_mm=args.load_distance_mm,
        lateral_lean_deg=args.lateral_lean_deg, twist_deg=args.twist_deg,
        body_mass_kg=args.body_mass_kg, stature_mm=args.stature_mm)


def run(args: argparse.Namespace) -> int:
    """Run the lifting study."""
    import logging

    from spinefem.config import load_config
    from spinefem.occupational.lifting import LiftingOptions
    from spinefem.study.lifting import run_task

    if args.fields and not args.fe:
        from spinefem.errors import InputError

        raise InputError("--fields writes the FE model's fields: drop --no-fe")
    task = build_task(args)
    options = (LiftingOptions() if args.axial_moment_cap_Nm is None
               else LiftingOptions(axial_moment_cap_Nm=args.axial_moment_cap_Nm))
    config = load_config(args.config)
    summary = run_task(task, args.out, config=config, fe=args.fe, options=options,
                       force=args.force, resume=args.resume, fields=args.fields,
                       max_seconds=None if args.max_minutes is None else 60.0 * args.max_minutes)
    log = logging.getLogger(__name__)
    for p in summary["postures"]:
        for lv, loads in p["loads"].items():
            idp = p.get("idp_MPa", {}).get(lv)
            log.info("posture %d %s: C %.0f N, S %.0f N, M %.1f N*m%s", p["index"], lv,
                     loads["compression_N"], loads["shear_N"], loads["moment_Nm"],
                     "" if idp is None else f", IDP {idp:.2f} MPa")
    if args.fe and not summary["converged"]:
        bad = [p for p in summary["postures"] if not p["converged"]]
        log.error("%d posture(s) did not converge (first stopped at lambda = %.3g); results "
                  "at the last converged load are in %s", len(bad), bad[0]["load_factor"],
                  args.out)
        return 3
    return 0
