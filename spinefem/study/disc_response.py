"""The disc response study: nucleus pressure and bulge under pure moments."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.measures.disc import BULGE_SECTORS, DiscMeasures
from spinefem.study.compression import (
    NOT_SHIPPED,
    _check_resume,
    _plt,
)

log = logging.getLogger(__name__)

#: The one-sided bulge sectors written to disc_response.csv, in order.
_CSV_SECTORS = tuple(s for s, regs in BULGE_SECTORS.items() if len(regs) == 1)


@dataclass
class DiscResponseStudy:
    """IDP and bulge of the discs under pure moments (``spinefem disc-response``).

    The seed paper's Fig. 8 (L4-L5 lateral bulging at 7.5 N*m, ``disc`` and ``intact`` stages)
    and Fig. 9 (IDP of each disc at 7.5 N*m). One case per (stage, direction), run at the same
    time on the available ranks (:func:`spinefem.study.runner.run_cases`, one rank per case); each
    group swells its model once per stage and returns to the swollen neutral state before each
    direction. Bulge and height are measured from that neutral state.
    """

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
    results: list[dict[str, Any]] = field(default_factory=list)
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
        from spinefem.study.runner import config_sha256

        return {"segment": self.segment, "moment_Nm": self.moment_Nm, "refine": self.refine,
                "swelling_dT": self.swelling_dT, "config_sha256": config_sha256(self.config)}

    @property
    def cases(self) -> list[tuple[str, str]]:
        """(stage, direction) of every case, stages outermost."""
        return [(s, d) for s in self.stages for d in self.directions]

    def _run_case(self, case: tuple[str, str], comm: MPI.Comm, cache: dict, path: Any = None,
                  partial: dict[str, Any] | None = None) -> dict[str, Any]:
        """One (stage, direction) case on ``comm`` (collective on it).

        With ``path``, at each pure-moment mark below the peak the model state is saved to
        ``path/cases/<stage>_<direction>.state<k>`` and the case record
        ``<stage>_<direction>.json`` (incomplete) points to it. ``partial``: such a record of an
        interrupted run; the case continues from that mark (the swelling is solved again, the
        same on the same number of ranks, so the neutral state and the reference are the same).
        """
        import time

        from spinefem.io.outputs import atomic_write_json
        from spinefem.names import RECORD_MOMENTS_NM, primary_index, ramp_fractions
        from spinefem.segment import Segment
        from spinefem.study.runner import continue_from_mark, remove_states, save_mark_state

        stage, direction = case
        start = time.perf_counter()
        if cache.get("stage") != stage:
            cache.clear()
            seg = Segment(self.config, segment=self.segment, stage=stage, comm=comm,
                          refine=self.refine)
            meas = DiscMeasures(seg)
            seg.swell(self.swelling_dT)
            cache.update(stage=stage, segment=seg, measures=meas, neutral=seg.checkpoint(),
                         reference=meas.snapshot(), idp0=seg.nucleus_pressure())
        seg, meas, ref = cache["segment"], cache["measures"], cache["reference"]
        seg.restore(cache["neutral"])
        its0 = seg.solver.total_iterations
        index, sign = primary_index(direction)
        states: list[dict[str, Any]] = []
        name = "_".join(case)
        cases = None if path is None else path / "cases"
        marks = ramp_fractions(self.moment_Nm, RECORD_MOMENTS_NM)
        # where the state of the last saved mark is: {"state_dir", "n_states", "progress", ...}
        saved: dict[str, Any] = {}
        resume = None
        if partial is not None and cases is not None:
            states, saved, resume = continue_from_mark(seg, partial, cases, name)
            if resume is not None:
                its0 -= int(saved["newton_iterations"])

        def record(state: Any) -> None:
            states.append({
                "moment_Nm": sign * state.applied_moment_Nm[index],
                "rotation_deg": {lv: sign * r[index] for lv, r in
                                 state.level_rotation_deg.items()},
                "idp_MPa": state.idp_MPa, "height_loss_mm": meas.height_loss_mm(ref),
                "bulge_mm": meas.bulge_mm(ref)})
            k = seg.progress.get("mark_index") if seg.progress else None
            if cases is None or k is None or k == (saved.get("progress") or {}).get(
                    "mark_index") or k >= len(marks) - 1:
                return  # not a new mark, or the peak (which ends the case)
            state_dir = f"{name}.state{k}"
            save_mark_state(seg, cases / state_dir)
            saved.update(state_dir=state_dir, n_states=len(states), progress=dict(seg.progress),
                         newton_iterations=seg.solver.total_iterations - its0)
            if comm.rank == 0:
                atomic_write_json(cases / f"{name}.json",
                                  {"stage": stage, "direction": direction, "complete": False,
                                   "params": self.params, "states": states,
                                   "resume": dict(saved)})
                remove_states(cases, name, keep=state_dir)
            self._after_mark(case, k)

        seg.moment(direction, self.moment_Nm, marks=marks, callback=record, resume=resume)
        return {"stage": stage, "direction": direction, "complete": True, "params": self.params,
                "states": states, "unloaded_idp_MPa": cache["idp0"], "dofs": seg.dofs,
                "newton_iterations": seg.solver.total_iterations - its0,
                "seconds": time.perf_counter() - start}

    def _after_mark(self, case: tuple[str, str], mark_index: int) -> None:
        """Called once the state of a case's mark is on disk (a hook for tests of interruption)."""

    def run(self, out: Any = None, force: bool = False, resume: bool = False) -> dict[str, Any]:
        """Run every case (collective on COMM_WORLD) and write the results to ``out``.

        ``resume``: completed cases in ``out`` of the same options and configuration are kept,
        an interrupted one continues from the state of its last pure-moment mark (the same
        numbers as an uninterrupted run). A completed case removes its saved state. Other
        options or another configuration: an InputError, before any file changes.
        """
        import time

        from spinefem.io.outputs import atomic_write_json, prepare_output_dir
        from spinefem.study.runner import on_root, remove_states, remove_temporaries, run_cases

        comm = MPI.COMM_WORLD
        start = time.perf_counter()
        path = None
        done: dict[tuple[str, str], dict] = {}
        partial: dict[tuple[str, str], dict] = {}
        if out is not None:
            path = prepare_output_dir(out, force=force, resume=resume, comm=comm)

            def check() -> tuple[dict, dict]:
                (path / "cases").mkdir(exist_ok=True)
                for case in self.cases:
                    if not resume:  # a fresh run (--force): no earlier state may remain
                        remove_states(path / "cases", "_".join(case))
                        continue
                    data = _check_resume(path, "_".join(case), self.params)
                    if data is not None:
                        (done if data.get("complete") else partial)[case] = data
                if resume:  # every case checked: nothing changed on disk before
                    remove_temporaries(path, path / "cases")
                return done, partial

            done, partial = on_root(comm, check)
        todo = [c for c in self.cases if c not in done]
        cache: dict = {}

        def work(case: tuple[str, str], sub: MPI.Comm) -> dict[str, Any]:
            result = self._run_case(case, sub, cache, path, partial.get(case))
            if path is not None and sub.rank == 0:
                atomic_write_json(path / "cases" / f"{'_'.join(case)}.json", result)
                remove_states(path / "cases", "_".join(case))
            return result

        results = run_cases(todo, work)
        by_case = {**done, **dict(zip(todo, results, strict=True))}
        self.results = [by_case[c] for c in self.cases]
        self._summarise(time.perf_counter() - start)
        if path is not None and comm.rank == 0:
            self.write(path)
        comm.barrier()
        return self.summary

    def _summarise(self, wall: float) -> None:
        from spinefem.io.outputs import provenance

        idp: dict[str, dict[str, dict[str, float]]] = {}
        idp0: dict[str, dict[str, float]] = {}
        lateral: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
        bulge: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
        rotation: dict[str, dict[str, dict[str, float]]] = {}
        for res in self.results:
            st, d = res["stage"], res["direction"]
            peak = res["states"][-1]
            idp0[st] = res["unloaded_idp_MPa"]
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
        first = self.results[0] if self.results else {}
        self.summary = {
            "segment": self.segment, "stages": list(self.stages),
            "directions": list(self.directions), "moment_Nm": self.moment_Nm,
            "rotation_deg": rotation,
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
            },
            "dofs": first.get("dofs"),
            "newton_iterations": {"_".join((r["stage"], r["direction"])): r["newton_iterations"]
                                  for r in self.results},
            "case_seconds": {"_".join((r["stage"], r["direction"])): round(r["seconds"], 2)
                             for r in self.results},
            "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": first.get("dofs"),
                                            "refine": self.refine or self.config.mesh.refine}),
        }

    def rows(self) -> tuple[list[str], list[list[Any]]]:
        """The rows of ``disc_response.csv``: one per converged increment and level."""
        header = ["level", "stage", "direction", "moment_Nm", "rotation_deg", "idp_MPa",
                  "height_loss_mm", *[f"bulge_{s}_mm" for s in _CSV_SECTORS],
                  "bulge_lateral_max_mm"]
        rows = []
        for res in self.results:
            for st in res["states"]:
                for lv, b in st["bulge_mm"].items():
                    rows.append([lv, res["stage"], res["direction"], st["moment_Nm"],
                                 st["rotation_deg"][lv], st["idp_MPa"].get(lv, float("nan")),
                                 st["height_loss_mm"][lv],
                                 *[b[s]["mean"] for s in _CSV_SECTORS], b["lateral"]["max"]])
        return header, rows

    def write(self, path: Any) -> None:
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

    def _bars(self, target: Any, what: str) -> None:
        plt = _plt()
        levels = list(self.results[0]["states"][-1]["idp_MPa"] if what == "idp"
                      else self.results[0]["states"][-1]["bulge_mm"])
        if what == "bulge" and "L4-L5" in levels:
            levels = ["L4-L5"]  # the paper's Fig. 8
        fig, axes = plt.subplots(1, len(levels), figsize=(6.5 * len(levels), 4.2), squeeze=False)
        width = 0.8 / len(self.stages)
        for ax, lv in zip(axes[0], levels, strict=True):
            for k, stage in enumerate(self.stages):
                values = []
                for d in self.directions:
                    res = next(r for r in self.results
                               if r["stage"] == stage and r["direction"] == d)
                    peak = res["states"][-1]
                    values.append(peak["idp_MPa"].get(lv, float("nan")) if what == "idp"
                                  else peak["bulge_mm"][lv]["lateral"]["max"])
                ax.bar(np.arange(len(self.directions)) + k * width, values, width,
                       label=f"spinefem {stage}")
                if what == "idp":
                    ax.axhline(self.summary["unloaded_idp_MPa"][stage].get(lv, np.nan),
                               ls="--", lw=0.8, color=f"C{k}",
                               label=f"unloaded (swollen), {stage}")
            ax.set_xticks(np.arange(len(self.directions)) + 0.4 - width / 2,
                          [d.replace("_", "\n") for d in self.directions], fontsize=7)
            ax.set_ylabel("intradiscal pressure (MPa)" if what == "idp"
                          else "max lateral bulge (mm, outward +)")
            ax.set_title(f"{lv}, {self.segment} segment, {self.moment_Nm:g} N*m", fontsize=9)
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, hi + 0.3 * (hi - lo))  # room for the note
            ax.text(0.01, 0.98, "\n".join(_wrap(NOT_SHIPPED[what], 90)), fontsize=6,
                    va="top", transform=ax.transAxes)
            ax.grid(alpha=0.3, axis="y")
            ax.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        fig.savefig(target, dpi=120)
        plt.close(fig)


def _wrap(text: str, width: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width)
