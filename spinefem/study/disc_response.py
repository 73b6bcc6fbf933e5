"""The disc response study: nucleus pressure and bulge under pure moments.

One case per (stage, direction) (``DIR/cases/<stage>_<direction>.json``, :class:`DiscCase`),
dealt to the ranks; the measurements are those of :class:`spinefem.measures.disc.DiscMeasures`,
the figures those of :mod:`spinefem.plots.disc`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from mpi4py import MPI

from spinefem.io.reference import HEUER_IDP, heuer_pressure, source_of
from spinefem.measures.disc import BULGE_SECTORS, DiscMeasures
from spinefem.measures.sectors import SectorFields
from spinefem.names import LEVELS
from spinefem.plots.disc import plot_peak_bars
from spinefem.study.base import Run, Study
from spinefem.study.compression import MEASURE_DEFINITIONS, NOT_SHIPPED
from spinefem.study.store import CaseStore

log = logging.getLogger(__name__)

__all__ = ["DiscCase", "DiscResponseStudy"]

#: The one-sided bulge sectors written to disc_response.csv, in order.
_CSV_SECTORS = tuple(s for s, regs in BULGE_SECTORS.items() if len(regs) == 1)


@dataclass(frozen=True)
class DiscCase:
    """The record of one (stage, direction) case, as ``DIR/cases/<stage>_<direction>.json``.

    ``states``: one per converged increment (``moment_Nm``, and by level ``rotation_deg``,
    ``idp_MPa``, ``height_loss_mm``, ``bulge_mm``). While the ramp runs (``complete`` false),
    ``resume`` says where the state of the last saved mark is (``state_dir``, ``n_states``,
    ``progress``, ``newton_iterations``); once complete, the swollen unloaded pressure and the
    solver's counts.
    """

    stage: str
    direction: str
    complete: bool
    params: Mapping[str, Any]
    states: tuple[dict[str, Any], ...]
    resume: dict[str, Any] | None = None
    unloaded_idp_MPa: dict[str, float] | None = None
    dofs: int | None = None
    newton_iterations: int = 0
    seconds: float = 0.0
    sectors: dict[str, dict[str, dict[str, float]]] | None = None
    surface_strain_pct: dict[str, dict[str, float]] | None = None

    @property
    def name(self) -> str:
        """The case's record name, ``<stage>_<direction>``."""
        return f"{self.stage}_{self.direction}"

    def to_json(self) -> dict[str, Any]:
        """The record as written (the keys in the order of the file)."""
        out: dict[str, Any] = {"stage": self.stage, "direction": self.direction,
                               "complete": self.complete, "params": self.params,
                               "states": list(self.states)}
        if not self.complete:
            out["resume"] = self.resume
            return out
        out.update(unloaded_idp_MPa=self.unloaded_idp_MPa, dofs=self.dofs,
                   newton_iterations=self.newton_iterations, seconds=self.seconds,
                   sectors=self.sectors, surface_strain_pct=self.surface_strain_pct)
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> DiscCase:
        """The record read from its file."""
        names = set(cls.__dataclass_fields__) - {"states"}
        return cls(states=tuple(data.get("states", ())),
                   **{k: v for k, v in data.items() if k in names})


@dataclass
class DiscResponseStudy(Study):
    """IDP and bulge of the discs under pure moments (``spinefem disc-response``).

    The seed paper's Fig. 8 (L4-L5 lateral bulging at 7.5 N*m, ``disc`` and ``intact`` stages)
    and Fig. 9 (IDP of each disc at 7.5 N*m). One case per (stage, direction), run at the same
    time on the available ranks (:func:`spinefem.study.runner.run_cases`, one rank per case); each
    group swells its model once per stage and returns to the swollen neutral state before each
    direction. Bulge and height are measured from that neutral state.
    """

    record_keys: ClassVar[tuple[str, ...]] = ("states",)

    config: Any
    segment: str = "L4-L5"
    stages: Sequence[str] = ("disc", "intact")
    directions: Sequence[str] = ("flexion", "extension", "lateral_bending_left",
                                 "lateral_bending_right", "axial_rotation_left",
                                 "axial_rotation_right")
    moment_Nm: float = 7.5
    refine: int | None = None
    swelling_dT: float | None = None
    quantity: str = "both"
    results: list[DiscCase] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from spinefem.errors import InputError
        from spinefem.names import (
            parse_directions,
            parse_stage,
            parse_swelling_dT,
            segment_levels,
        )

        segment_levels(self.segment)
        self.stages = [parse_stage(s) for s in self.stages]
        if not self.stages:
            raise InputError("--stages is empty; name at least one stage")
        self.directions = parse_directions(list(self.directions))
        if not 0 < self.moment_Nm <= 50:
            raise InputError(f"--moment-Nm {self.moment_Nm:g} is out of range (0, 50] N*m")
        if self.quantity not in ("bulge", "idp", "both"):
            raise InputError(f"--quantity {self.quantity!r} must be bulge, idp or both")
        parse_swelling_dT(self.swelling_dT)

    @property
    def params(self) -> dict[str, Any]:
        """The options and the configuration that define a case (checked on --resume)."""
        from spinefem.study.store import config_sha256

        return {"segment": self.segment, "moment_Nm": self.moment_Nm, "refine": self.refine,
                "swelling_dT": self.swelling_dT, "config_sha256": config_sha256(self.config)}

    @property
    def cases(self) -> list[tuple[str, str]]:
        """(stage, direction) of every case, stages outermost."""
        return [(s, d) for s in self.stages for d in self.directions]

    def case_names(self) -> list[str]:
        """``<stage>_<direction>`` of every case."""
        return ["_".join(case) for case in self.cases]

    def _model(self, stage: str, comm: MPI.Comm, cache: dict) -> tuple[Any, DiscMeasures]:
        """The group's model of ``stage`` (built and swollen once), back at the swollen state."""
        from spinefem.segment import Segment

        if cache.get("stage") != stage:
            cache.clear()
            seg = Segment(self.config, segment=self.segment, stage=stage, comm=comm,
                          refine=self.refine)
            meas = DiscMeasures(seg)
            seg.swell(self.swelling_dT)
            cache.update(stage=stage, segment=seg, measures=meas, neutral=seg.checkpoint(),
                         sectors=SectorFields(seg),
                         reference=meas.snapshot(), idp0=seg.nucleus_pressure())
        seg = cache["segment"]
        seg.restore(cache["neutral"])
        return seg, cache["measures"]

    def _run_case(self, case: tuple[str, str], comm: MPI.Comm, cache: dict,
                  store: CaseStore, partial: Mapping[str, Any] | None = None) -> DiscCase:
        """One (stage, direction) case on ``comm`` (collective on it).

        With an active ``store``, at each pure-moment mark below the peak the model state is
        saved to ``<stage>_<direction>.state<k>`` and the case record (incomplete) points to
        it. ``partial``: such a record of an interrupted run; the case continues from that mark
        (the swelling is solved again, the same on the same number of ranks, so the neutral
        state and the reference are the same).
        """
        from spinefem.names import RECORD_MOMENTS_NM, primary_index, ramp_fractions

        stage, direction = case
        start = time.perf_counter()
        seg, meas = self._model(stage, comm, cache)
        ref = cache["reference"]
        its0 = seg.solver.total_iterations
        index, sign = primary_index(direction)
        states: list[dict[str, Any]] = []
        name = "_".join(case)
        store = store.on(comm)
        params = self.params
        marks = ramp_fractions(self.moment_Nm, RECORD_MOMENTS_NM)
        # where the state of the last saved mark is: {"state_dir", "n_states", "progress", ...}
        saved: dict[str, Any] = {}
        resume = None
        if partial is not None and store.active:
            states, saved, resume = store.continue_from_mark(seg, partial, name)
            if resume is not None:
                its0 -= int(saved["newton_iterations"])

        def record(state: Any) -> None:
            nonlocal saved
            states.append({
                "moment_Nm": sign * state.applied_moment_Nm[index],
                "rotation_deg": {lv: sign * r[index] for lv, r in
                                 state.level_rotation_deg.items()},
                "idp_MPa": state.idp_MPa, "height_loss_mm": meas.height_loss_mm(ref),
                "bulge_mm": meas.bulge_mm(ref)})
            k = seg.progress.get("mark_index") if seg.progress else None
            if not store.active or k is None or k == (saved.get("progress") or {}).get(
                    "mark_index") or k >= len(marks) - 1:
                return  # not a new mark, or the peak (which ends the case)
            saved = {"state_dir": CaseStore.state_name(name, k), "n_states": len(states),
                     "progress": dict(seg.progress),
                     "newton_iterations": seg.solver.total_iterations - its0}
            store.save_mark(seg, name, k, DiscCase(stage, direction, False, params,
                                                   tuple(states), resume=dict(saved)))

        seg.moment(direction, self.moment_Nm, marks=marks, resume=resume,
                   callback=self.tap_fields(seg, name, record, "moment_Nm"))
        self.close_fields(name)
        return DiscCase(stage, direction, True, params, tuple(states),
                        unloaded_idp_MPa=cache["idp0"], dofs=seg.dofs,
                        newton_iterations=seg.solver.total_iterations - its0,
                        seconds=time.perf_counter() - start,
                        sectors=cache["sectors"].measure(),
                        surface_strain_pct=meas.surface_strain_pct(ref))

    def solve(self, run: Run) -> None:
        """The cases kept from an earlier run, the others solved (continued) on the ranks."""
        from spinefem.study.runner import run_cases

        done = {n: DiscCase.from_json(r) for n, r in run.done.items()}
        todo = [c for c in self.cases if "_".join(c) not in done]
        cache: dict = {}

        def work(case: tuple[str, str], sub: MPI.Comm) -> DiscCase:
            result = self._run_case(case, sub, cache, run.store, run.partial.get("_".join(case)))
            run.store.on(sub).complete(result.name, result)
            return result

        results = run_cases(todo, work, comm=run.comm)
        by_case = {**done, **{r.name: r for r in results}}
        self.results = [by_case["_".join(c)] for c in self.cases]

    def collect(self, wall: float, ranks: int) -> None:
        """The summary of the values at the peak moment (every rank)."""
        from spinefem.io.outputs import provenance

        idp: dict[str, dict[str, dict[str, float]]] = {}
        idp0: dict[str, dict[str, float] | None] = {}
        lateral: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
        bulge: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
        rotation: dict[str, dict[str, dict[str, float]]] = {}
        fibres: dict[str, dict[str, dict[str, Any]]] = {}
        surface: dict[str, dict[str, dict[str, Any]]] = {}
        for res in self.results:
            st, d = res.stage, res.direction
            peak = res.states[-1]
            for lv, by_sector in (res.sectors or {}).items():
                fibres.setdefault(st, {}).setdefault(lv, {})[d] = by_sector
            for lv, strain in (res.surface_strain_pct or {}).items():
                surface.setdefault(st, {}).setdefault(lv, {})[d] = strain
            idp0[st] = res.unloaded_idp_MPa
            for lv, value in peak["idp_MPa"].items():
                idp.setdefault(st, {}).setdefault(lv, {})[d] = value
            for lv, value in peak["rotation_deg"].items():
                rotation.setdefault(st, {}).setdefault(lv, {})[d] = value
            for lv, sectors in peak["bulge_mm"].items():
                lateral.setdefault(st, {}).setdefault(lv, {})[d] = {
                    "left_mean": sectors["lateral_left"]["mean"],
                    "right_mean": sectors["lateral_right"]["mean"],
                    "max": sectors["lateral"]["max"]}
                bulge.setdefault(st, {}).setdefault(lv, {})[d] = {
                    s: v["mean"] for s, v in sectors.items()}
        dofs = self.results[0].dofs if self.results else None
        self.summary = {
            "segment": self.segment, "stages": list(self.stages),
            "directions": list(self.directions), "moment_Nm": self.moment_Nm,
            "rotation_deg": rotation,
            "sectors": fibres, "annulus_surface_strain_pct": surface,
            **({"idp_MPa": idp, "unloaded_idp_MPa": idp0} if self.quantity != "bulge" else {}),
            **({"lateral_bulge_mm": lateral, "bulge_mm": bulge}
               if self.quantity != "idp" else {}),
            "experiment": {k: v for k, v in NOT_SHIPPED.items()
                           if self.quantity in (k, "both")},
            "definitions": {
                "idp_MPa": "volume average of -tr(sigma)/3 over the nucleus at the peak moment",
                "lateral_bulge_mm": "radial displacement of the lateral outer annulus relative "
                                    "to the disc frame carried by its vertebrae, since the "
                                    "swollen neutral state: mean over the mid-height ring of "
                                    "each side, max over both lateral sectors",
                **MEASURE_DEFINITIONS,
            },
            "dofs": dofs,
            "newton_iterations": {r.name: r.newton_iterations for r in self.results},
            "case_seconds": {r.name: round(r.seconds, 2) for r in self.results},
            "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": dofs,
                                            "refine": self.refine or self.config.mesh.refine}),
        }

    def rows(self) -> tuple[list[str], list[list[Any]]]:
        """The rows of ``disc_response.csv``: one per converged increment and level."""
        header = ["level", "stage", "direction", "moment_Nm", "rotation_deg", "idp_MPa",
                  "height_loss_mm", *[f"bulge_{s}_mm" for s in _CSV_SECTORS],
                  "bulge_lateral_max_mm"]
        rows = []
        for res in self.results:
            for st in res.states:
                for lv, b in st["bulge_mm"].items():
                    rows.append([lv, res.stage, res.direction, st["moment_Nm"],
                                 st["rotation_deg"][lv], st["idp_MPa"].get(lv, float("nan")),
                                 st["height_loss_mm"][lv],
                                 *[b[s]["mean"] for s in _CSV_SECTORS], b["lateral"]["max"]])
        return header, rows

    def write(self, path: Path) -> None:
        """Write disc_response.csv, summary.json, bulge.png and/or idp.png (rank 0)."""
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json

        header, rows = self.rows()
        atomic_write_csv(path / "disc_response.csv", header, rows, comments=[
            f"spinefem disc-response: segment {self.segment}, pure moments to "
            f"{self.moment_Nm:g} N*m; provenance in summary.json",
            "bulge_*_mm: mean radial bulge of the mid-height ring of each sector since the "
            "swollen neutral state (outward +); idp_MPa: nucleus pressure"])
        atomic_write_json(path / "summary.json", self.summary)
        if self.quantity in ("bulge", "both"):
            self._bars(path / "bulge.png", "bulge")
        if self.quantity in ("idp", "both"):
            self._bars(path / "idp.png", "idp")

    def _peak(self, stage: str, direction: str) -> dict[str, Any]:
        """The state at the peak moment of a case."""
        res = next(r for r in self.results if r.stage == stage and r.direction == direction)
        return res.states[-1]

    def _bars(self, target: Path, what: str) -> None:
        """bulge.png (each lateral side's bulge; L4-L5 only when present) or idp.png.

        The bulge bars are the mean over the mid-height ring of the left and of the right
        lateral sector: bending to one side bulges that side and draws the other in, so the
        largest over both sides would rank lateral bending first whatever a one-sided scanner
        sees (docs/validation/README.md). The pressure bars carry Heuer et al. 2007b's medians
        (L4-L5, flexion and extension) where the stage and moment have one.
        """
        first = self.results[0].states[-1]
        levels = list(first["idp_MPa"] if what == "idp" else first["bulge_mm"])
        if what == "bulge" and "L4-L5" in levels:
            levels = ["L4-L5"]  # the paper's Fig. 8
        if what == "idp":
            values = {lv: {st: [self._peak(st, d)["idp_MPa"].get(lv, float("nan"))
                                for d in self.directions] for st in self.stages}
                      for lv in levels}
            heuer = self._heuer_pressure(levels)
            plot_peak_bars(values, self.directions, "intradiscal pressure (MPa)",
                           f"{self.segment} segment, {self.moment_Nm:g} N*m", NOT_SHIPPED["idp"],
                           target,
                           unloaded=self.summary["unloaded_idp_MPa"], experiment=heuer,
                           experiment_label=f"{source_of(HEUER_IDP)}, median")
            return
        sides = {"left": "lateral_left", "right": "lateral_right"}
        values = {lv: {f"{st}, {side} side": [self._peak(st, d)["bulge_mm"][lv][sector]["mean"]
                                              for d in self.directions]
                       for st in self.stages for side, sector in sides.items()}
                  for lv in levels}
        plot_peak_bars(values, self.directions,
                       "lateral bulge, mid-height mean of one side (mm, outward +)",
                       f"{self.segment} segment, {self.moment_Nm:g} N*m", NOT_SHIPPED["bulge"],
                       target)

    def _heuer_pressure(self, levels: list[str]) -> dict[str, dict[str, list[float]]]:
        """Heuer et al. 2007b's median pressure per stage and direction at the peak moment."""
        data = {(p.stage, p.direction): p.idp_MPa for p in heuer_pressure()
                if abs(p.moment_Nm - self.moment_Nm) < 1e-9}
        return {lv: {st: [data.get((st, d), float("nan")) if lv == LEVELS[0] else float("nan")
                          for d in self.directions] for st in self.stages} for lv in levels}
