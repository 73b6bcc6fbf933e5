"""``spinefem calibrate``: a calibration run from its options to the files in its output directory.

Writes ``OUT/calibrated.toml`` (the overlay), ``OUT/config.toml`` (the fitted values for
``--config``), ``OUT/summary.json`` (the stage results, the values and their provenance),
``OUT/report.md`` with ``OUT/fit_<stage>.png`` and ``OUT/evaluations/*.json``; coarse to fine,
the coarse fit's outputs go to ``OUT/coarse/``. With ``install`` the overlay is also written
into the package defaults or a given file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spinefem.names import STAGES

from .data import collect_data
from .optimiser import Calibration
from .overlay import config_text, overlay_text, provenance_texts
from .overlay import install as install_overlay
from .report import mesh_of, write_report

__all__ = ["run_calibration", "write_outputs"]


def write_outputs(cal: Calibration, config: Any, out: Path, extra: Sequence[str] = ()
                  ) -> tuple[dict[str, float], dict[str, str]]:
    """Write the outputs of one calibration into ``out`` (collective; rank 0 writes)."""
    from mpi4py import MPI

    from spinefem.io.outputs import atomic_write_json, atomic_write_text, provenance

    mesh = mesh_of(cal, config)
    values, texts = provenance_texts(cal, mesh)
    if MPI.COMM_WORLD.rank == 0:
        atomic_write_text(out / "calibrated.toml", overlay_text(values, texts))
        atomic_write_text(out / "config.toml", config_text(config, values, texts))
        atomic_write_json(out / "summary.json", {
            "stages": [dataclasses.asdict(r) for r in cal.results], "values": values,
            "provenance_of_values": texts,
            **provenance(cal.calibrated, mesh={"description": mesh})})
        write_report(cal, out, mesh, extra)
    MPI.COMM_WORLD.barrier()
    return values, texts


def _coarse_to_fine(full: Any, coarse: str, from_defaults: bool, out: Path, budget: int,
                    refine: int | dict[str, int], stage_data: Any, common: dict[str, Any],
                    notes: list[str]) -> Calibration:
    """Fit on the ``coarse`` configuration, refining on ``full``; returns the fine calibration.

    The coarse calibration's outputs are written to ``out/coarse``; a note on the method is
    appended to ``notes``.
    """
    from mpi4py import MPI

    from spinefem.config import load_config

    cfg_coarse = load_config(coarse, calibrated=not from_defaults)
    if MPI.COMM_WORLD.rank == 0:
        (out / "coarse").mkdir(exist_ok=True)
    MPI.COMM_WORLD.barrier()
    k_max = refine if isinstance(refine, int) else max(refine.values())
    how = [common.pop("label")] if "label" in common else []
    label = "; ".join([f"coarse to fine (output space mapping, {refine} evaluations per "
                       "stage on this mesh)", *how])
    fine = Calibration(full, out, data=stage_data(), budget=k_max, label=label, **common)
    cal = Calibration(cfg_coarse, out / "coarse", data=stage_data(), budget=budget,
                      fine=fine, refine=refine, label=label, **common)
    cal.run()
    write_outputs(cal, cfg_coarse, out / "coarse")
    notes.append(f"Coarse to fine: up to {budget} evaluations per stage on "
                 f"{mesh_of(cal, cfg_coarse)} (see coarse/report.md); then {refine} "
                 "evaluations per stage on this mesh by output space mapping (the coarse "
                 "model corrected by fine - coarse at the last fine point and refitted); "
                 "'first' is the coarse optimum evaluated on this mesh.")
    return fine


def run_calibration(config_path: str | None, out: str | Path, stages: Sequence[str] = STAGES,
                    data: Sequence[tuple[str | None, str]] = (), shipped: bool = True,
                    pressures: bool = True, budget: int = 20, tol: float = 1e-3,
                    only: Sequence[str] = (), also: Sequence[str] = (), carry: bool = True,
                    sector_factors: bool = False, facet_gaps: bool = False,
                    matrix: bool = False, one_side: bool = False,
                    min_moment_Nm: float = 0.0, norm: str = "mean",
                    pressure_weight: float = 1.0, increments: int = 16,
                    from_defaults: bool = False, coarse: str | None = None,
                    refine: int | dict[str, int] = 2,
                    resume: bool = False, force: bool = False,
                    install: bool | str | Path | None = None) -> Any:
    """``spinefem calibrate`` (collective): returns the calibrated configuration.

    ``install``: True writes the package overlay ``spinefem/data/calibrated.toml``; a path writes
    the overlay there; None writes only into ``out``.
    """
    from spinefem.config import load_config
    from spinefem.io.experiments import load_rom_csv
    from spinefem.io.outputs import prepare_output_dir

    out = prepare_output_dir(out, force=force, resume=resume)
    extra = [p for stage, path in data for p in load_rom_csv(path, stage=stage)]
    full = load_config(config_path, calibrated=not from_defaults)
    common: dict[str, Any] = dict(
        stages=stages, tol=tol, only=only, also=also, carry=carry, sector_factors=sector_factors,
        facet_gaps=facet_gaps, matrix=matrix, norm=norm, one_side=one_side,
        pressure_weight=pressure_weight, increments=increments, resume=resume)

    def stage_data():
        return collect_data(stages, extra, shipped=shipped, pressures=pressures,
                            min_moment_Nm=min_moment_Nm)

    notes: list[str] = []
    how = []  # what the provenance of every fitted value says about this run
    if config_path is not None:
        how.append(f"started from --config {Path(config_path).name}")
    if min_moment_Nm > 0:
        notes.append(f"ROM points below {min_moment_Nm:g} N*m are left out of the objective "
                     "(--min-moment-Nm).")
        how.append(f"ROM points from {min_moment_Nm:g} N*m")
    if how:
        common["label"] = ", ".join(how)
    if coarse is not None:
        cal = _coarse_to_fine(full, coarse, from_defaults, out, budget, refine, stage_data,
                              common, notes)
    else:
        cal = Calibration(full, out, data=stage_data(), budget=budget, **common)
        cal.run()
    values, texts = write_outputs(cal, full, out, notes)
    if install:
        install_overlay(install, values, texts)
    return cal.calibrated
