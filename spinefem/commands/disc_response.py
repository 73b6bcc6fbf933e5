"""Disc response to pure moments: nucleus pressure and lateral bulge (the paper's Figs. 8 and 9).

Swells the discs (the pre-step), then loads the cranial vertebra with a pure moment in each
direction (caudal vertebra fixed), for each stage. Cases (stage x direction) run at the same
time on the available ranks. The seed paper's Fig. 8 is
``--segment L4-L5 --stages disc,intact --quantity bulge`` (L4-L5 lateral bulge at 7.5 N*m,
reduced and intact); its Fig. 9 is ``--segment L4-S1 --stages intact --quantity idp``.

Writes DIR/disc_response.csv (level,stage,direction,moment_Nm,rotation_deg,idp_MPa,
height_loss_mm,bulge_<sector>_mm...,bulge_lateral_max_mm; one row per converged increment and
level), DIR/summary.json (values at the peak moment, provenance), DIR/bulge.png and/or
DIR/idp.png, and DIR/cases/<stage>_<direction>.json (one record per case).
No experimental bulge or IDP-under-moment numbers are shipped; the figures and summary say so.

While a case runs, the model state at each pure moment it records below the peak (1, 2.5, 5,
... N*m) is saved to DIR/cases/<stage>_<direction>.state<k> (written then renamed; only the
latest is kept, and a completed case removes it). --resume keeps the completed cases and
continues an interrupted one from its last saved moment, with the same numbers as an
uninterrupted run (on the same number of ranks; otherwise the case starts again).
--resume with other options or another configuration (the values --config resolves to) than
the stored run is an error (exit code 2).
"""

from __future__ import annotations

import argparse

from spinefem.io import fields
from spinefem.io.experiments import DIRECTIONS
from spinefem.names import SEGMENTS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem disc-response``."""
    parser.add_argument("--quantity", choices=["bulge", "idp", "both"], default="both",
                        help="what to plot and summarise (default both; both are measured)")
    parser.add_argument("--segment", choices=list(SEGMENTS), default="L4-L5",
                        help="segment to load (default L4-L5)")
    parser.add_argument("--stages", default="disc,intact",
                        help="comma-separated stages (default disc,intact)")
    parser.add_argument("--directions", default="all",
                        help=f"comma-separated directions or 'all' ({', '.join(DIRECTIONS)})")
    parser.add_argument("--moment-Nm", type=float, default=7.5, dest="moment_Nm",
                        help="peak pure moment in N*m (default 7.5)")
    parser.add_argument("--refine", type=int, default=None,
                        help="mesh refinement (default: the configuration's, 1)")
    parser.add_argument("--swelling-dT", type=float, default=None,
                        help="swelling pre-step size in degC (default: the configuration's)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out (same options and configuration): "
                             "completed cases are kept, an interrupted one continues from its "
                             "last saved moment (states in DIR/cases, removed once complete)")
    fields.add_argument(parser, "the moment in N*m")


def run(args: argparse.Namespace) -> int:
    """Run the disc-response study."""
    from spinefem.config import load_config
    from spinefem.names import parse_directions
    from spinefem.study.disc_response import DiscResponseStudy

    config = load_config(args.config)
    study = DiscResponseStudy(config, segment=args.segment,
                              stages=[s.strip() for s in args.stages.split(",") if s.strip()],
                              directions=parse_directions(args.directions),
                              moment_Nm=args.moment_Nm, refine=args.refine,
                              swelling_dT=args.swelling_dT, quantity=args.quantity)
    study.run(args.out, force=args.force, resume=args.resume, fields=args.fields)
    return 0
