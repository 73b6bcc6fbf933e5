"""Calibrate stage by stage as the seed paper did: L4-L5 on the step-wise data, then L5-S1.

Stages from annulus_only to intact, each varying the parameters of the structures it adds
(annulus fibre and matrix scales, swelling dT, each ligament's force factor, the ITL with the
five facet springs and, with --facet-gaps, their gaps), the earlier ones frozen; then L5-S1, its
five facet springs alone. Shipped data: each L4-L5 stage's condition of the step-wise reduction
(Heuer 2007: ROM at 2.5-10 N*m in four directions, from the stage's own neutral position) and the
nucleus pressure under flexion (Heuer 2007b); at the disc stage also the pressure under 2000 N
(Adams 1996) and unloaded (Wilke 1999); at L5-S1 Panjabi 1994 (10 N*m, 100 N follower preload)
and Guan 2007. Each miss counts in units of its tolerance (max(0.5 deg, 25 %), max(0.05 MPa,
30 %), one SD at L5-S1). A ligament's factor keeps its curve within Pintar 1992's corridor
(mean +- 2 SD). The ROM is computed in rotation control, the moment read out and the rotation
interpolated at the target moments. The cases of one evaluation (directions, pressure) run at
the same time on the available ranks.

Writes DIR/calibrated.toml (overlay: [values.*] and [provenance]), DIR/config.toml (the fitted
values for --config, with provenance comments), DIR/report.md and DIR/fit_<stage>.png (before
and after), DIR/summary.json and DIR/evaluations/*.json (each evaluation as it completes;
--resume replays them). --install also writes spinefem/data/calibrated.toml (the package
defaults; or --install-to FILE).

Coarse to fine: --coarse FILE runs each stage's fit on that configuration first (e.g.
tests/data/coarse.toml), then --full-evaluations K on the full configuration by output space
mapping: the coarse optimum is evaluated on the full mesh, the coarse model is corrected by the
differences (full - coarse) and refitted from there, and so on, up to K full-mesh evaluations
(fewer when the refit finds no better point); the best full-mesh evaluation is the stage's
result (and the start of the next stage).
"""

from __future__ import annotations

import argparse

from spinefem.names import CALIBRATION_STAGES


def _data_arg(text: str) -> tuple[str | None, str]:
    if "=" in text:
        stage, path = text.split("=", 1)
        return stage, path
    return None, text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``spinefem calibrate``."""
    parser.add_argument("--stages", nargs="+", default=list(CALIBRATION_STAGES),
                        metavar="STAGE",
                        help="stages to run, in protocol order (default: all): "
                             f"{', '.join(CALIBRATION_STAGES)}")
    parser.add_argument("--data", action="append", default=[], metavar="[STAGE=]CSV",
                        type=_data_arg,
                        help="ROM data (format of spinefem/data/rom_*.csv), for STAGE or with "
                             "a stage column; may be repeated")
    parser.add_argument("--no-shipped", action="store_true",
                        help="do not use the shipped step-wise and L5-S1 data (only --data)")
    parser.add_argument("--min-moment-Nm", type=float, default=0.0, metavar="M",
                        help="fit only the --data ROM points at moments >= M (e.g. 2.5: "
                             "outside the neutral zone; default 0: every point; the shipped "
                             "step-wise points are those at 2.5-10 N*m)")
    parser.add_argument("--no-pressure", action="store_true",
                        help="do not fit nucleus pressures (under flexion, under 2000 N, "
                             "unloaded)")
    parser.add_argument("--budget", type=int, default=20,
                        help="evaluations per stage (a hard limit; default 20)")
    parser.add_argument("--tol", type=float, default=1e-3,
                        help="stop when the objective varies less than this over the simplex")
    parser.add_argument("--params", default="",
                        help="comma-separated name patterns restricting the free parameters "
                             "(e.g. 'swelling.*,annulus.a1_scale'); the others keep their values")
    parser.add_argument("--also", default="", metavar="PARAMS",
                        help="comma-separated name patterns of parameters of earlier stages to "
                             "fit again with each stage run (e.g. --stages LF --also "
                             "facets.l4_l5.gap_offset_extension: the LF and the facet contact "
                             "in extension together), each within its bounds")
    parser.add_argument("--no-carry", action="store_true",
                        help="parameters of stages without data keep their defaults (instead "
                             "of being varied at the next stage with data)")
    parser.add_argument("--sector-factors", action="store_true",
                        help="also fit one factor per annulus sector")
    parser.add_argument("--matrix", action="store_true",
                        help="also fit scales of the annulus matrix coefficients c1 and c3")
    parser.add_argument("--facet-gaps", action="store_true",
                        help="also fit the gap of each facet spring (facets.l4_l5.gap_offset_*)")
    parser.add_argument("--one-side", action="store_true",
                        help="compute lateral bending and axial rotation to the left only and "
                             "use it for both sides (the model is left-right symmetric)")
    parser.add_argument("--objective", choices=("mean", "max", "excess"), default="mean",
                        help="combine the squared misses (in tolerances) by their mean (least "
                             "squares, default), their maximum (the worst point: minimax) or "
                             "their excess over the tolerances (the points outside them, as the "
                             "step-wise acceptance counts; ties broken by least squares)")
    parser.add_argument("--pressure-weight", type=float, default=1.0,
                        help="weight of the pressure misfit against the ROM misfit (default 1)")
    parser.add_argument("--increments", type=int, default=16,
                        help="rotation-control increments to the rotation limit (default 16)")
    parser.add_argument("--from-defaults", action="store_true",
                        help="start from the literature defaults, ignoring the shipped "
                             "calibration")
    parser.add_argument("--coarse", metavar="FILE", default=None,
                        help="fit first on this configuration (a coarse mesh), then refine")
    parser.add_argument("--full-evaluations", "--refine", dest="refine", default="2",
                        metavar="K",
                        help="with --coarse: evaluations per stage on the full configuration "
                             "(at most), K or STAGE=K,... (default 2; --refine is its old "
                             "name: it is not a mesh refinement)")
    parser.add_argument("--resume", action="store_true",
                        help="continue in --out: stored evaluations are replayed")
    parser.add_argument("--install", action="store_true",
                        help="write the result into the package defaults "
                             "(spinefem/data/calibrated.toml)")
    parser.add_argument("--install-to", metavar="FILE", default=None,
                        help="write the overlay to FILE instead of the package")


def run(args: argparse.Namespace) -> int:
    """Run the calibration."""
    from spinefem.calibration import run_calibration
    from spinefem.errors import InputError

    for stage in args.stages:
        if stage not in CALIBRATION_STAGES:
            raise InputError(f"--stages: {stage!r} is not one of "
                             f"{', '.join(CALIBRATION_STAGES)}")
    try:
        refine: int | dict[str, int] = (
            int(args.refine) if "=" not in args.refine else
            {k.strip(): int(v) for k, v in (i.split("=", 1) for i in args.refine.split(","))})
    except ValueError:
        raise InputError(f"--full-evaluations {args.refine!r} must be K or STAGE=K,...") from None
    if min([refine] if isinstance(refine, int) else refine.values()) < 1:
        raise InputError(f"--full-evaluations {args.refine} must be >= 1")
    if not 0 <= args.pressure_weight <= 1e3:
        raise InputError(f"--pressure-weight {args.pressure_weight:g} is out of range [0, 1000]")
    run_calibration(
        config_path=args.config, out=args.out, stages=args.stages, data=args.data,
        shipped=not args.no_shipped, pressures=not args.no_pressure, budget=args.budget,
        tol=args.tol, only=[p for p in args.params.split(",") if p.strip()],
        also=[p.strip() for p in args.also.split(",") if p.strip()],
        carry=not args.no_carry, sector_factors=args.sector_factors,
        facet_gaps=args.facet_gaps, matrix=args.matrix, min_moment_Nm=args.min_moment_Nm,
        norm=args.objective,
        one_side=args.one_side,
        pressure_weight=args.pressure_weight, increments=args.increments,
        from_defaults=args.from_defaults, coarse=args.coarse, refine=refine,
        resume=args.resume, force=args.force,
        install=args.install_to if args.install_to else (True if args.install else None))
    return 0
