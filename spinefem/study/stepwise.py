"""The step-wise protocol: range of motion at every stage, from the annulus alone to intact.

The seed paper calibrated L4-L5 stage by stage (its Figs. 5-6, 9) on the step-wise experiments of
Heuer et al. 2007: the annulus alone, then the nucleus, each ligament, the vertebral arches, up to
the intact segment (:data:`spinefem.names.STAGES`, each stage one experimental condition).
:class:`StepwiseStudy` runs one :class:`spinefem.study.rom.RomStudy` per stage (each stage's
directions run at the same time on the available ranks) into ``DIR/stages/STAGE/`` and gathers
the curves:

- ``DIR/rom.csv``: ``level,direction,stage,moment_Nm,rotation_deg,coupled_*_deg,idp_MPa``, all
  stages;
- ``DIR/summary.json``: ROM at the peak moment by stage, level and direction, neutral zones, the
  stage-order check (adding a structure must not increase the ROM), model against experiment at
  every experimental moment, each stage's neutral flexion and lordosis change beside Heuer's
  (:func:`neutral_shift`), the step-wise acceptance when ``acceptance`` is given (``spinefem
  stepwise`` gives :func:`spinefem.validation.stepwise.evaluate_stepwise`), provenance;
- ``DIR/stepwise_DIRECTION.png``: one figure per direction, one curve per stage, with the Heuer
  et al. 2007 medians (from each stage's own neutral position) and the user's points;
- ``DIR/stepwise_rom.png``: ROM at the peak moment per stage, model against the medians, with
  the intact specimens' range;
- ``DIR/stepwise_idp.png``: the nucleus pressure against the moment under flexion and extension
  per stage, with Heuer et al. 2007b.

By default the four directions Heuer et al. tabulate run (flexion, extension,
lateral_bending_right, axial_rotation_left).

Each stage directory is a complete ``spinefem rom`` result (its own rom.csv, summary.json,
rom.png and cases/), so ``resume`` continues a killed study direction by direction.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinefem.io.experiments import STAGES, RomPoint
from spinefem.measures.rom import RomCurve, rom_table, rotation_at
from spinefem.plots.stepwise import plot_stepwise, plot_stepwise_idp, plot_stepwise_rom
from spinefem.study.base import Run, Study

log = logging.getLogger(__name__)

__all__ = ["HEUER_DIRECTIONS", "ORDER_RTOL", "StepwiseStudy", "compare_with_experiments",
           "heuer_points", "neutral_shift", "plot_stepwise", "stage_order_check"]

#: The directions Heuer et al. 2007 tabulate (the study's default).
HEUER_DIRECTIONS = ("flexion", "extension", "lateral_bending_right", "axial_rotation_left")
#: Relative slack (of the larger ROM) allowed by the stage-order check, for solver tolerances.
ORDER_RTOL = 1e-3


def neutral_shift(studies: dict[str, Any]) -> dict[str, Any]:
    """Each stage's neutral flexion and its lordosis change against Heuer et al. 2007.

    ``neutral_flexion_deg``: stage -> level -> the flexion component (deg, + towards flexion)
    of the swollen neutral position (section 7.1 of docs/theory.md) from the reference
    geometry; ``lordosis_change_deg``: the same less the intact stage's (when it ran), the
    model's prediction of Heuer's lordosis change (``lordosis_change_heuer_deg``, L4-L5).
    """
    from spinefem.io.reference import heuer_rom

    neutral: dict[str, dict[str, float]] = {}
    for stage, study in studies.items():
        case = next((c for c in study.cases.values() if c.swelling), None)
        if case is not None:  # flexion is about the level frame's y axis
            neutral[stage] = {lv: float(r[1]) for lv, r in
                              case.swelling.get("level_rotation_deg", {}).items()}
    out: dict[str, Any] = {"neutral_flexion_deg": neutral}
    if "intact" in neutral:
        out["lordosis_change_deg"] = {
            s: {lv: v - neutral["intact"][lv] for lv, v in n.items()}
            for s, n in neutral.items()}
        out["lordosis_change_heuer_deg"] = {p.stage: p.lordosis_change_deg
                                            for p in heuer_rom() if p.stage in neutral}
    return out


def heuer_points(stage: str) -> list[RomPoint]:
    """Heuer et al. 2007 points of ``stage``, from the stage's own neutral position."""
    from spinefem.io.reference import heuer_rom

    return [p.rom_point() for p in heuer_rom() if p.stage == stage]


def compare_with_experiments(curves: Sequence[RomCurve], points: Sequence[RomPoint],
                             ) -> list[dict[str, Any]]:
    """Model rotation at each experimental moment (linear interpolation of the model curve).

    One row per experimental point that has a model curve of the same level, direction and
    stage: ``level, direction, stage, moment_Nm, model_deg, experiment_deg, difference``
    (relative, (model - exp)/exp) and ``source``. NaN model where the curve stops short.
    """
    rows = []
    for p in points:
        for c in curves:
            if (c.level, c.direction, c.stage) != (p.level, p.direction, p.stage):
                continue
            model = rotation_at(c.moment_Nm, c.rotation_deg, p.moment_Nm)
            diff = (model - p.rotation_deg) / p.rotation_deg if p.rotation_deg else float("nan")
            rows.append({"level": p.level, "direction": p.direction, "stage": p.stage,
                         "moment_Nm": p.moment_Nm, "model_deg": model,
                         "experiment_deg": p.rotation_deg, "difference": diff,
                         "source": p.source})
    return rows


def stage_order_check(rom: dict[str, dict[str, dict[str, float]]],
                      stages: Sequence[str]) -> list[dict[str, Any]]:
    """Pairs of consecutive stages where adding a structure increased the ROM.

    ``rom[stage][level][direction]`` at the peak moment. Removing structures must never
    decrease the ROM, i.e. ROM(stage k+1) <= ROM(stage k) (1 + ORDER_RTOL) for the stages in
    protocol order. Returns the violations (empty when the order holds).
    """
    order = [s for s in STAGES if s in stages]
    out = []
    for before, after in itertools.pairwise(order):
        for level, dirs in rom.get(after, {}).items():
            for direction, value in dirs.items():
                prev = rom.get(before, {}).get(level, {}).get(direction)
                if prev is None or not np.isfinite(prev) or not np.isfinite(value):
                    continue
                if value > prev + ORDER_RTOL * max(abs(prev), abs(value)):
                    out.append({"level": level, "direction": direction, "stage_before": before,
                                "stage_after": after, "rom_before_deg": prev,
                                "rom_after_deg": value})
    return out


@dataclass
class StepwiseStudy(Study):
    """The step-wise protocol (see ``spinefem stepwise --help``): one ROM study per stage.

    ``experiments``: extra experimental points (any stages; each stage's points are plotted
    with it). The points of Heuer et al. 2007 (:func:`heuer_points`) are always added.
    ``acceptance``: evaluates the curves of every stage into a verdict with ``to_json()``,
    ``lines`` and ``sources`` (:func:`spinefem.validation.stepwise.evaluate_stepwise`, which
    ``spinefem stepwise`` gives; the validation layer sits above the studies), written to the
    summary under ``"acceptance"``.
    """

    config: Any
    segment: str = "L4-L5"
    stages: Sequence[str] = STAGES
    directions: Sequence[str] = HEUER_DIRECTIONS
    moment_Nm: float = 10.0
    control: str = "moment"
    max_rotation_deg: float = 20.0
    refine: int | None = None
    swelling_dT: float | None = None
    experiments: Sequence[RomPoint] = ()
    acceptance: Callable[[Sequence[RomCurve]], Any] | None = None
    curves: list[RomCurve] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    studies: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from spinefem.errors import InputError
        from spinefem.names import parse_directions, parse_stage

        stages = [parse_stage(s) for s in self.stages]
        if not stages:
            raise InputError(f"--stages: name at least one of {', '.join(STAGES)}")
        self.stages = [s for s in STAGES if s in stages]  # protocol order, no repeats
        self.directions = parse_directions(list(self.directions))
        # validate every option now, before any collective work
        self._study(self.stages[0])

    def _study(self, stage: str) -> Any:
        from spinefem.study.rom import RomStudy

        return RomStudy(self.config, segment=self.segment, stage=stage,
                        directions=self.directions, moment_Nm=self.moment_Nm,
                        control=self.control, max_rotation_deg=self.max_rotation_deg,
                        refine=self.refine, swelling_dT=self.swelling_dT,
                        experiments=[*heuer_points(stage),
                                     *(p for p in self.experiments if p.stage == stage)])

    def all_experiments(self) -> list[RomPoint]:
        """The Heuer et al. 2007 points of the stages run, then the user's."""
        return [*(p for s in self.stages for p in heuer_points(s)),
                *(p for p in self.experiments if p.stage in self.stages)]

    @property
    def params(self) -> dict[str, Any]:
        """What defines the run: each stage's (checked by its own records)."""
        return {stage: self._study(stage).params for stage in self.stages}

    def open(self, out: str | Path | None, force: bool, resume: bool, comm: Any) -> Run:
        """Prepare ``out``; on --resume check the records of every stage before any runs.

        Each stage is a ``spinefem rom`` run in ``out/stages/STAGE`` with its own case store
        (:meth:`spinefem.study.rom.RomStudy.run`); other options or another configuration are
        an InputError before any file changes. The study itself keeps no case records.
        """
        from spinefem.io.outputs import prepare_output_dir
        from spinefem.study.runner import on_root
        from spinefem.study.store import CaseStore, remove_temporaries

        path = None
        if out is not None:
            path = prepare_output_dir(out, force=force, resume=resume, comm=comm)
        if path is not None and resume:
            def check() -> None:
                for stage in self.stages:
                    study = self._study(stage)
                    CaseStore(path / "stages" / stage / "cases", study.params,
                              required=study.record_keys).read_cases(
                        study.case_names(), study.keep)
                remove_temporaries(path)  # the stages' own: by their RomStudy.run

            on_root(comm, check)
        return Run(path, force, resume, comm, CaseStore(None, {}, comm))

    def solve(self, run: Run) -> None:
        """Run every stage's ROM study, in protocol order, into ``stages/STAGE``."""
        self.curves = []
        for stage in self.stages:
            study = self._study(stage)
            log.info("step-wise protocol: stage %s (%d directions)", stage,
                     len(self.directions))
            study.run(None if run.path is None else run.path / "stages" / stage,
                      force=run.force, resume=run.resume, fields=self.fields_dir is not None)
            self.studies[stage] = study
            self.curves.extend(study.curves)

    def collect(self, wall: float, ranks: int) -> None:
        """The summary of every stage's study (every rank)."""
        from spinefem.io.outputs import provenance

        rom = {s: st.summary["rom_deg"] for s, st in self.studies.items()}
        nz = {s: st.summary["neutral_zone_deg"] for s, st in self.studies.items()}
        exps = self.all_experiments()
        verdict = self.acceptance(self.curves) if self.acceptance is not None else None
        self.summary = {
            "rom_deg": rom, "neutral_zone_deg": nz, "peak_moment_Nm": self.moment_Nm,
            "segment": self.segment, "stages": list(self.stages),
            "directions": list(self.directions), "control": self.control,
            "stage_order_violations": stage_order_check(rom, self.stages),
            "model_vs_experiment": compare_with_experiments(self.curves, exps),
            "experiment_sources": sorted({*(p.source for p in exps),
                                          *(verdict.sources if verdict is not None else ())}),
            **({"acceptance": verdict.to_json()} if verdict is not None else {}),
            "dofs": {s: st.summary.get("dofs") for s, st in self.studies.items()},
            "ranks": ranks,
            "newton_iterations": {s: st.summary.get("newton_iterations")
                                  for s, st in self.studies.items()},
            "case_seconds": {s: st.summary.get("case_seconds")
                             for s, st in self.studies.items()},
            "unloaded_idp_MPa": {s: st.summary.get("swelling", {}).get("idp_MPa")
                                 for s, st in self.studies.items()},
            **neutral_shift(self.studies),
            "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": {s: st.summary.get("dofs")
                                                     for s, st in self.studies.items()},
                                            "refine": self.refine or self.config.mesh.refine}),
        }
        for v in self.summary["stage_order_violations"]:
            log.warning("ROM rises from %s to %s in %s %s: %.3f -> %.3f deg",
                        v["stage_before"], v["stage_after"], v["level"], v["direction"],
                        v["rom_before_deg"], v["rom_after_deg"])
        for line in verdict.lines if verdict is not None else ():
            log.info("step-wise acceptance %s: %s (%s): %s", line.name, line.text, line.target,
                     {True: "pass", False: "fail", None: "not run"}[line.passed])

    def write(self, path: Path) -> None:
        """Write rom.csv, summary.json and the figures of :meth:`figures` (rank 0)."""
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json
        from spinefem.io.reference import (
            HEUER_IDP,
            HEUER_ROM,
            heuer_pressure,
            heuer_rom,
            source_of,
        )

        header, rows = rom_table(self.curves)
        atomic_write_csv(path / "rom.csv", header, rows,
                         comments=[f"spinefem stepwise: segment {self.segment}, stages "
                                   f"{' '.join(self.stages)}, {self.control} control; see "
                                   "summary.json for provenance",
                                   "moment_Nm: applied moment about the primary axis; "
                                   "rotation_deg: cranial relative to caudal vertebra, "
                                   "idp_MPa: the level's nucleus pressure (empty: no nucleus)"])
        atomic_write_json(path / "summary.json", self.summary)
        exps = self.all_experiments()
        title = f"{self.segment} step-wise protocol, {self.control} control"
        for direction in self.directions:
            plot_stepwise(self.curves, exps, direction, path / f"stepwise_{direction}.png",
                          title=f"{title}, to {self.moment_Nm:g} N m")
        plot_stepwise_rom(self.curves, heuer_rom(), self.directions, self.moment_Nm,
                          path / "stepwise_rom.png", source_of(HEUER_ROM),
                          title=f"{title}: ROM at {self.moment_Nm:g} N m per stage")
        plot_stepwise_idp(self.curves, heuer_pressure(), path / "stepwise_idp.png",
                          source_of(HEUER_IDP), title=f"{title}: nucleus pressure")

    def figures(self, path: str | Path) -> list[Path]:
        """The figure files :meth:`write` makes in ``path``."""
        return [*(Path(path) / f"stepwise_{d}.png" for d in self.directions),
                Path(path) / "stepwise_rom.png", Path(path) / "stepwise_idp.png"]
