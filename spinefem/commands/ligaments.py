"""Ligament force-elongation curves of the model (the seed paper's Fig. 11), ROM operating points.

For each ligament (ALL, PLL, LF, CL, ISL, SSL, ITL) and level, the law the Segment uses
(config.ligaments.law(name, level): data set and calibration factors of the configuration) on the
ligament's landmark fibres: every fibre i stretched by the same elongation d beyond its slack
length l0_i = L_i (1 + reference strain), the ligament force F(d) = (1/n) sum_i F_i(l0_i + d)
(the element's force with n parallel fibres). With --from-rom DIR (a `spinefem rom` or
`spinefem stepwise` result), the elongations and forces the ligaments reached at every converged
increment of that run are added as points.

Writes DIR/ligaments.csv (level,ligament,elongation_mm,force_N,stiffness_N_per_mm),
DIR/operating_points.csv (level,ligament,stage,direction,moment_Nm,elongation_mm,force_N; with
--from-rom), DIR/ligaments.png and DIR/summary.json (laws, reference and slack lengths, peak
operating forces, provenance).
"""

from __future__ import annotations

import argparse

# the library functions of this command, importable from here as well
from spinefem.measures.ligaments import ligament_curves, write_ligaments
from spinefem.names import LEVELS

__all__ = ["add_arguments", "ligament_curves", "run", "write_ligaments"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem ligaments``."""
    parser.add_argument("--levels", default="L4-L5,L5-S1",
                        help="comma-separated levels (default L4-L5,L5-S1)")
    parser.add_argument("--max-elongation-mm", type=float, default=None,
                        help="largest elongation beyond the slack length plotted (default 5 mm, "
                             "or beyond the largest operating point of --from-rom)")
    parser.add_argument("--points", type=int, default=101,
                        help="points per curve (default 101)")
    parser.add_argument("--from-rom", metavar="DIR", action="append", default=[],
                        help="a rom or stepwise result directory whose ligament states are "
                             "added as operating points; may be repeated")


def run(args: argparse.Namespace) -> int:
    """Plot the ligament laws of the configured model."""
    from mpi4py import MPI

    from spinefem.config import load_config
    from spinefem.errors import InputError
    from spinefem.io.outputs import prepare_output_dir

    config = load_config(args.config)
    levels = tuple(lv.strip() for lv in args.levels.split(",") if lv.strip())
    for lv in levels:
        if lv not in LEVELS:
            raise InputError(f"--levels: {lv!r} is not one of L4-L5, L5-S1")
    if not levels:
        raise InputError("--levels: name at least one of L4-L5, L5-S1")
    if args.max_elongation_mm is not None and not 0 < args.max_elongation_mm <= 50:
        raise InputError(f"--max-elongation-mm {args.max_elongation_mm:g} is out of range "
                         "(0, 50] mm")
    if not 2 <= args.points <= 10000:
        raise InputError(f"--points {args.points} is out of range [2, 10000]")
    comm = MPI.COMM_WORLD
    out = prepare_output_dir(args.out, force=args.force, comm=comm)
    error = None
    if comm.rank == 0:  # cheap and serial: rank 0 computes and writes
        try:
            write_ligaments(config, out, levels, args.max_elongation_mm, args.points,
                            args.from_rom)
        except InputError as exc:
            error = str(exc)
    error = comm.bcast(error, root=0)
    if error:
        raise InputError(error)
    return 0
