"""Validation report: the studies' figures and a table of model against experiment, pass or fail.

Reads the result directories given with --from (spinefem rom, stepwise, compression,
disc-response, ligaments and lifting outputs, each recognised by its summary.json; a directory's
immediate subdirectories are searched too) and, with --run, runs the missing studies the table
needs into DIR/runs/ (intact L4-S1 ROM without and with a 100 N preload, disc-alone L4-L5 ROM,
2000 N compression, ligament curves; --run-stepwise adds the step-wise protocol). Then builds
the intact segment, swells it, compresses it (--stress-force-N) and plots the stress in a
mid-height section of each disc.

Table, targets (what the calibration fits and must meet): the step-wise lines against Heuer et
al. 2007 (ROM of every stage from its own neutral, >= 90 % of the points within max(0.5 deg,
25 %); intact within the specimens' range; removing a structure never lowers the ROM) and Heuer
et al. 2007b (pressure under flexion, 30 % or 0.05 MPa), from a stepwise run; nucleus pressure
under 2000 N vs Adams et al. 1996 (mean +- SD); unloaded pressure vs Wilke et al. 1999 (0.05-0.2
MPa); intact L5-S1 vs Panjabi et al. 1994 (10 N*m, from a run with --preload 100) and Guan et
al. 2007 (0.5-4 N*m, no preload), within 1 SD; ligament curves inside Pintar et al. 1992's
corridors (mean +- 2 SD) and ligament forces on the ROM ramps below failure, from a ligaments
run. Predictions (published data the calibration does not use): intact L4-L5 at 10 N*m vs
Yamamoto et al. 1989 (+-20 %), disc alone at 2.5-10 N*m vs Han et al. 2010 (+-30 %). With
--experiments CSV (e.g. curves of another study), every point at 2.5 N*m or more is compared
with the model curve of its stage and level (+-30 % for the disc alone, +-20 % otherwise; rows
of another level than L4-L5 are marked predictions) and drawn in the ROM figures.

Writes DIR/report.md, DIR/report.json (the table and provenance) and DIR/figures/*.png.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem report``."""
    parser.add_argument("--from", dest="from_dirs", metavar="DIR", action="append", default=[],
                        help="a study's --out directory (or a folder of them); may be repeated")
    parser.add_argument("--run", action="store_true",
                        help="run the studies the table needs that --from does not provide")
    parser.add_argument("--run-stepwise", action="store_true",
                        help="with --run: also run the step-wise protocol")
    parser.add_argument("--directions", default="all",
                        help="directions of the ROM studies run by --run (default all)")
    parser.add_argument("--moment-Nm", type=float, default=10.0, dest="moment_Nm",
                        help="peak moment of the ROM studies run by --run (default 10)")
    parser.add_argument("--refine", type=int, default=None,
                        help="mesh refinement of the studies run here (default: the config's)")
    parser.add_argument("--experiments", metavar="CSV", action="append", default=[],
                        help="more experimental ROM data (format of spinefem/data/rom_*.csv, "
                        "rows without a stage column are intact), e.g. L5-S1 curves; compared "
                        "in the table at moments >= 2.5 N*m and drawn in the ROM figures; may "
                        "be repeated")
    parser.add_argument("--stress", action=argparse.BooleanOptionalAction, default=True,
                        help="make the mid-height stress section picture (default on)")
    parser.add_argument("--stress-segment", choices=["L4-L5", "L5-S1", "L4-S1"],
                        default="L4-S1", help="segment of the stress sections (default L4-S1)")
    parser.add_argument("--stress-force-N", type=float, default=2000.0,
                        help="follower compression of the stress sections (default 2000 N)")


def run(args: argparse.Namespace) -> int:
    """Write the validation report."""
    from spinefem.config import load_config
    from spinefem.errors import InputError
    from spinefem.io.experiments import load_rom_csv
    from spinefem.names import parse_directions
    from spinefem.validation.report import build_report

    config = load_config(args.config)
    directions = parse_directions(args.directions)
    experiments = [p for path in args.experiments for p in load_rom_csv(path, stage="intact")]
    if not 0 < args.moment_Nm <= 50:
        raise InputError(f"--moment-Nm {args.moment_Nm:g} is out of range (0, 50] N*m")
    if not 0 <= args.stress_force_N <= 10000:
        raise InputError(f"--stress-force-N {args.stress_force_N:g} is out of range "
                         "[0, 10000] N")
    content = build_report(config, args.out, from_dirs=args.from_dirs, run=args.run,
                           stress=args.stress, directions=directions, moment_Nm=args.moment_Nm,
                           refine=args.refine, stepwise=args.run_stepwise, force=args.force,
                           stress_segment=args.stress_segment,
                           stress_force_N=args.stress_force_N, experiments=experiments)
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        from rich.console import Console
        from rich.table import Table

        table = Table(title="spinefem: model against experiment")
        for col in ("group", "quantity", "case", "model", "experiment", "tolerance", "verdict"):
            table.add_column(col)
        for row in content.rows:
            cells = row.cells()
            table.add_row(row.group, cells[0], cells[1], cells[2], cells[3], cells[5],
                          cells[6].strip("*"))
        Console(width=150).print(table)
    return 0
