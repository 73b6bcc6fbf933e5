"""The step-wise calibration: stages in order, each fitted by Nelder-Mead within a budget.

The seed paper (section 2.4) calibrated L4-L5 in the order opposite to the step-wise reduction
experiments: the annulus alone first, then the nucleus, each ligament, the facet springs, each
stage varying only the structure it adds (:mod:`.parameters`), the earlier ones frozen.
:class:`Calibration` does the same over :data:`spinefem.names.STAGES`, then fits the L5-S1
facet springs of the intact L5-S1 level (:data:`.data.L5S1_STAGE`).

Stages without data. A stage keeps its parameters at their starting values when no data is given
for it; with ``carry=True`` (default) those parameters are varied at the next stage that has data,
together with that stage's own (with the shipped data: a1/a2 scales and dT at ``disc``; every
ligament scale and facet spring at ``intact``). ``carry=False`` keeps them at their defaults.

Optimiser: :func:`scipy.optimize.minimize` (Nelder-Mead with bounds) on the unit cube, each
parameter mapped to its bounds (:class:`.parameters.Parameter`). Stops on ``xatol``/``fatol`` or
when the budget of evaluations per stage is used up (a hard limit: the best point seen is
returned). Each evaluation is the forward model (:mod:`.forward`) and the objective
(:mod:`.objective`), stored as it completes and replayed on resume (:mod:`.store`).

Coarse to fine (:attr:`Calibration.fine`, output space mapping): after the fit of a stage on a
coarse configuration, its best point is evaluated on the fine one; the differences fine - coarse
of every model value are added to the coarse model and the fit repeated from that point, at
most :attr:`Calibration.refine` fine evaluations in all (fewer when the corrected coarse model
has no better point than the last fine one).

Parallel: the cases of one parameter vector run at the same time on the rank groups; every rank
runs the optimiser identically.
"""

from __future__ import annotations

import dataclasses
import datetime
import fnmatch
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinefem.errors import InputError

from .data import CALIBRATION_STAGES, StageData
from .forward import ModelCache, cases_of, evaluate_cases
from .objective import objective
from .parameters import (
    CORRIDOR_DATASET,
    LIGAMENT_OF_STAGE,
    Parameter,
    config_with,
    stage_parameters,
)
from .store import EvaluationStore, evaluation_key

log = logging.getLogger(__name__)

__all__ = ["Calibration", "StageResult"]

#: One evaluation of a stage's fit: (objective, parameter values, evaluation key).
History = list[tuple[float, list[float], str]]


@dataclass
class StageResult:
    """Outcome of one stage."""

    stage: str
    parameters: list[str]
    initial: list[float]
    best: list[float]
    objective_initial: float | None
    objective_best: float | None
    evaluations: int
    replayed: int
    stop: str
    sources: list[str]
    best_key: str | None = None
    initial_key: str | None = None


class _Budget(Exception):
    """The evaluation budget of a stage is used up."""


def _log_cases(results: Sequence[dict[str, Any]]) -> None:
    t0 = min(r["started"] for r in results)
    for r in results:
        log.info("  %-28s world rank %d (group of %d): %6.1f s -> %6.1f s, %s Newton its%s",
                 r["case"], r["world_rank"], r["group_size"], r["started"] - t0,
                 r["finished"] - t0, r.get("newton_iterations", "?"),
                 "" if r["ok"] else f"  NOT CONVERGED: {r['message']}")


@dataclass
class Calibration:
    """The step-wise calibration (see the module docstring and ``spinefem calibrate --help``).

    Collective on COMM_WORLD: every rank runs the optimiser identically and takes part in the
    evaluations (run on the rank groups of :func:`spinefem.study.runner.run_cases`).
    """

    config: Any
    out: Path
    stages: Sequence[str] = CALIBRATION_STAGES
    data: dict[str, StageData] = field(default_factory=dict)
    budget: int = 20
    tol: float = 1e-3
    xtol: float = 1e-3
    carry: bool = True
    sector_factors: bool = False
    facet_gaps: bool = False
    matrix: bool = False
    norm: str = "mean"
    only: Sequence[str] = ()
    #: name patterns of parameters of earlier stages fitted again at every stage run
    also: Sequence[str] = ()
    pressure_weight: float = 1.0
    increments: int = 16
    resume: bool = False
    one_side: bool = False
    step: float = 0.15
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    fine: Calibration | None = None
    refine: int | dict[str, int] = 2
    label: str = ""
    results: list[StageResult] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.budget < 1:
            raise InputError(f"--budget {self.budget} must be >= 1")
        if not 4 <= self.increments <= 200:
            raise InputError(f"increments {self.increments} is out of range [4, 200]")
        order = list(CALIBRATION_STAGES)
        if not 0 < self.step <= 0.5:
            raise InputError(f"simplex step {self.step:g} is out of range (0, 0.5]")
        for s in self.stages:
            if s not in CALIBRATION_STAGES:
                raise InputError(f"stage {s!r} is not one of {', '.join(CALIBRATION_STAGES)}")
        self.stages = sorted(dict.fromkeys(self.stages), key=order.index)
        ligament_stages = [s for s in self.stages if s in LIGAMENT_OF_STAGE]
        if ligament_stages and self.config.ligaments.dataset != CORRIDOR_DATASET:
            raise InputError(
                f"calibrate: stages {', '.join(ligament_stages)} scale each ligament within its "
                f"Pintar 1992 corridor, defined for ligaments.dataset = {CORRIDOR_DATASET!r} "
                f"(the configuration has {self.config.ligaments.dataset!r}); set it in --config "
                "or leave those stages out")
        for s in self.stages:  # --also names parameters of earlier stages: checked up front
            self._free_parameters(s)
        self.store = EvaluationStore(self.out)
        #: the model kept between evaluations; one for the coarse and the fine configuration,
        #: so that at most one model is alive
        self.models = ModelCache()
        if self.fine is not None:
            self.fine.models = self.models
        self._evaluations = 0
        self._count = 0
        self.offsets: dict[str, list[float]] = {}

    def load_evaluation(self, key: str | None, collective: bool = True
                        ) -> dict[str, Any] | None:
        """A stored evaluation, or None; collective: rank 0 reads, every rank gets it."""
        return self.store.load(key, collective)

    # -------------------------------------------------------------- one evaluation
    def _objective(self, stage: str, results: Sequence[dict[str, Any]]
                   ) -> tuple[float, list[dict[str, Any]]]:
        return objective(results, self.data[stage], self.pressure_weight, self.one_side,
                         self.offsets.get(stage), self.norm)

    def evaluate(self, stage: str, config: Any, params: Sequence[Parameter],
                 values: Sequence[float]) -> dict[str, Any]:
        """Evaluate (or replay) one parameter vector of ``stage``; stored as it completes."""
        from mpi4py import MPI

        from spinefem.config import config_to_dict

        base = config_to_dict(config)
        key = evaluation_key(stage, base, params, values, self.data[stage], self.increments,
                             self.one_side, self.pressure_weight)
        rec = self.store.replay(key, self.resume)
        if rec is not None:
            rec["objective"], rec["residuals"] = self._objective(stage, rec["cases"])
            log.info("stage %s eval %d: replayed %s  f = %.6g", stage, self._count + 1, key,
                     rec["objective"])
            return rec
        start = time.perf_counter()
        trial = config_with(config, params, values)
        log.info("stage %s eval %d: %s", stage, self._count + 1,
                 ", ".join(f"{p.name}={v:.5g}" for p, v in zip(params, values, strict=True)))
        results = evaluate_cases(trial, stage, self.data[stage], self.increments,
                                 one_side=self.one_side, models=self.models)
        f, rows = self._objective(stage, results)
        rec = {"key": key, "stage": stage, "parameters": {p.name: float(v) for p, v in
                                                          zip(params, values, strict=True)},
               "objective": f, "residuals": rows, "cases": results,
               "seconds": time.perf_counter() - start, "ranks": MPI.COMM_WORLD.size,
               "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}
        self.store.save(key, {**rec, "offsets": self.offsets.get(stage)})
        self._evaluations += 1
        _log_cases(results)
        log.info("stage %s eval %d: f = %.6g (%.1f s wall, %d cases on %d ranks)", stage,
                 self._count + 1, f, rec["seconds"], len(results), MPI.COMM_WORLD.size)
        return rec

    # -------------------------------------------------------------- one stage
    def _minimize(self, stage: str, config: Any, params: list[Parameter], x0: Sequence[float],
                  budget: int, step: float) -> tuple[History, str]:
        """Nelder-Mead from ``x0``; returns the history (f, values, key) and the stop reason."""
        from scipy.optimize import minimize

        u0 = np.array([p.to_unit(v) for p, v in zip(params, x0, strict=True)])
        history: History = []
        self._count = 0

        def fun(u: np.ndarray) -> float:
            if self._count >= budget:
                raise _Budget
            values = [p.from_unit(x) for p, x in zip(params, u, strict=True)]
            rec = self.evaluate(stage, config, params, values)
            self._count += 1
            history.append((float(rec["objective"]), values, rec["key"]))
            return float(rec["objective"])

        n = len(params)
        # initial simplex: a step in the unit cube, towards the interior
        simplex = [u0.copy()]
        for i in range(n):
            v = u0.copy()
            v[i] += step if u0[i] <= 1.0 - step else -step
            simplex.append(v)
        stop = "tolerance"
        try:
            res = minimize(fun, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
                           options={"initial_simplex": np.array(simplex),
                                    "xatol": self.xtol, "fatol": self.tol,
                                    "maxfev": 10 * budget + n + 1})
            if not res.success:
                stop = f"optimiser: {res.message}"
        except _Budget:
            stop = f"budget of {budget} evaluations"
        return history, stop

    def fit_stage(self, stage: str, config: Any, params: list[Parameter],
                  fine_config: Any = None) -> tuple[Any, StageResult]:
        """Fit ``params`` at ``stage``; returns the updated config and the stage result.

        With :attr:`fine` (coarse to fine, output space mapping): after the fit on this
        (coarse) configuration, the best point is evaluated on ``fine_config``; the differences
        fine - coarse of every model value are added to the coarse model and the fit repeated
        from that point (half the budget, at least twice the simplex), at most :attr:`refine`
        fine evaluations in all (the mapping stops when the refit finds no better point). The
        stage result of :attr:`fine` holds the best fine evaluation.
        """
        from spinefem.config import config_to_dict

        base = config_to_dict(config)
        x0 = [p.initial(base) for p in params]
        replayed0 = self.store.replayed
        self.offsets.pop(stage, None)
        history, stop = self._minimize(stage, config, params, x0, self.budget, self.step)
        f_best, best, best_key = min(history, key=lambda h: h[0])
        result = StageResult(stage, [p.name for p in params], list(x0), best,
                             history[0][0], f_best, len(history),
                             self.store.replayed - replayed0, stop,
                             self.data[stage].sources(), best_key=best_key,
                             initial_key=history[0][2])
        log.info("stage %s: f %.6g -> %.6g after %d evaluations (%d replayed), stop: %s; %s",
                 stage, result.objective_initial, f_best, len(history), result.replayed, stop,
                 ", ".join(f"{p.name}={v:.5g}" for p, v in zip(params, best, strict=True)))
        if self.fine is None:
            return config_with(config, params, best), result
        fx = self._space_mapping(stage, config, params, x0, best, fine_config)
        return config_with(config, params, fx), result

    def _refine_count(self, stage: str) -> int:
        """The number of fine evaluations of ``stage`` (:attr:`refine`)."""
        return (self.refine if isinstance(self.refine, int)
                else int(self.refine.get(stage, self.refine.get("*", 2))))

    def _space_mapping(self, stage: str, config: Any, params: list[Parameter],
                       x0: Sequence[float], best: list[float], fine_config: Any
                       ) -> list[float]:
        """The fine evaluations of ``stage`` from the coarse optimum ``best`` (see fit_stage).

        Appends the stage result to :attr:`fine`, sets the fine configuration of the best fine
        evaluation, and returns its parameter values.
        """
        assert self.fine is not None
        fine = self.fine
        fine.data[stage] = self.data[stage]
        fine._count = 0
        fine_hist: History = []
        x = best
        replayed_f = fine.store.replayed
        refine = self._refine_count(stage)
        for k in range(refine):
            rec_f = fine.evaluate(stage, fine_config, params, x)
            fine._count += 1
            fine_hist.append((float(rec_f["objective"]), list(x), rec_f["key"]))
            log.info("stage %s: fine evaluation %d of %d: f = %.6g", stage, k + 1, refine,
                     rec_f["objective"])
            if k == refine - 1:
                break
            self.offsets.pop(stage, None)
            rec_c = self.evaluate(stage, config, params, x)
            self.offsets[stage] = [float(a["model"]) - float(b["model"]) for a, b in zip(
                rec_f["residuals"], rec_c["residuals"], strict=True)]
            log.info("stage %s: space mapping offsets (fine - coarse): %s", stage,
                     " ".join(f"{o:+.3g}" for o in self.offsets[stage]))
            # the refit gets past its initial simplex (n + 1 points) however small the budget
            budget = max(self.budget // 2, 2 * (len(params) + 1))
            hist, _ = self._minimize(stage, config, params, x, budget, 0.05)
            f_start = hist[0][0]  # the corrected coarse model at x equals the fine value there
            f_refit, x_refit, _ = min(hist, key=lambda h: h[0])
            if not f_refit < f_start:
                # no better point: a next fine evaluation would repeat this one (x only
                # round-tripped through the unit cube), so the mapping has converged
                log.info("stage %s: the corrected coarse model has no better point; space "
                         "mapping stops after %d fine evaluations", stage, k + 1)
                break
            x = x_refit
        ff, fx, fkey = min(fine_hist, key=lambda h: h[0])
        fine.results.append(StageResult(
            stage, [p.name for p in params], list(x0), fx, fine_hist[0][0], ff, len(fine_hist),
            fine.store.replayed - replayed_f, f"space mapping, {len(fine_hist)} fine evaluations",
            self.data[stage].sources(), best_key=fkey, initial_key=fine_hist[0][2]))
        self._fine_config = config_with(fine_config, params, fx)
        return fx

    def parameters_of(self, stage: str) -> list[Parameter]:
        """The parameters of ``stage`` with this calibration's options (before --params)."""
        return stage_parameters(stage, self.sector_factors, self.facet_gaps, self.matrix)

    def known_parameters(self) -> dict[str, Parameter]:
        """Every parameter this calibration can fit, by name, within :attr:`bounds`.

        Each stage's own (with this calibration's options) and those :attr:`also` names.
        """
        known = {p.name: self.bounded(p) for s in CALIBRATION_STAGES
                 for p in self.parameters_of(s)}
        for p in self._also_named(CALIBRATION_STAGES):
            known.setdefault(p.name, p)
        return known

    def _also_named(self, stages: Sequence[str]) -> list[Parameter]:
        """The parameters of ``stages`` (every option's) that :attr:`also` names, bounded."""
        return [self.bounded(p) for s in stages
                for p in stage_parameters(s, sector_factors=True, facet_gaps=True, matrix=True)
                if any(fnmatch.fnmatch(p.name, pat) for pat in self.also)]

    def bounded(self, p: Parameter) -> Parameter:
        """``p`` with the bounds given for it in :attr:`bounds` (within its own)."""
        if p.name not in self.bounds:
            return p
        lo, hi = (float(b) for b in self.bounds[p.name])
        if not (p.lo <= lo < hi <= p.hi):
            raise InputError(f"bounds of {p.name} [{lo:g}, {hi:g}] must be an interval within "
                             f"[{p.lo:g}, {p.hi:g}]")
        return dataclasses.replace(p, lo=lo, hi=hi)

    # -------------------------------------------------------------- all stages
    def _free_parameters(self, stage: str) -> list[Parameter]:
        """The parameters fitted at ``stage``: its own and the earlier ones :attr:`also` names.

        Its own within :attr:`bounds` and restricted to :attr:`only`.
        """
        own = [self.bounded(p) for p in self.parameters_of(stage)]
        if self.only:
            own = [p for p in own if any(fnmatch.fnmatch(p.name, pat) for pat in self.only)]
        return own + self._earlier_parameters(stage, {p.name for p in own})

    def _earlier_parameters(self, stage: str, taken: set[str]) -> list[Parameter]:
        """Parameters of the stages before ``stage`` matching :attr:`also`, fitted at ``stage``.

        A structure's own stage fits it first; fitting one of its values again with a later
        structure lets two that act together (the facet contact in extension and the LF's
        pre-tension) share what the later stage's data ask of them. Every option's parameters
        count (facet gaps, matrix and sector factors), each within its bounds.
        """
        if not self.also:
            return []
        earlier = CALIBRATION_STAGES[:list(CALIBRATION_STAGES).index(stage)]
        out = []
        for p in self._also_named(earlier):
            if p.name not in taken:
                out.append(dataclasses.replace(p, stage=stage))
                taken.add(p.name)
        for pat in self.also:
            if not any(fnmatch.fnmatch(p.name, pat) for p in out):
                raise InputError(f"--also {pat!r} names no parameter of the stages before "
                                 f"{stage} (or one it already fits); name a parameter of an "
                                 "earlier stage, e.g. facets.l4_l5.gap_offset_extension")
        return out

    def _keep(self, stage: str, config: Any, own: list[Parameter]) -> None:
        """Record a stage without data: its parameters keep their starting values."""
        from spinefem.config import config_to_dict

        if own:
            log.info("stage %s: no data; %s keep their starting values%s", stage,
                     ", ".join(p.name for p in own),
                     " (varied at the next stage with data)" if self.carry else "")
        base = config_to_dict(config)
        init = [p.initial(base) for p in own]
        for cal in (self, self.fine):
            if cal is not None:
                cal.results.append(StageResult(stage, [p.name for p in own], init,
                                               init, None, None, 0, 0, "no data", []))

    def run(self) -> Any:
        """Run the stages in order; returns the calibrated configuration (collective)."""
        try:
            return self._run()
        finally:
            self.models.clear()

    def _run(self) -> Any:
        config = self.config
        fine_config = self.fine.config if self.fine is not None else None
        pending: list[Parameter] = []
        for stage in self.stages:
            own = self._free_parameters(stage)
            data = self.data.get(stage) or StageData(stage)
            self.data[stage] = data
            if data.empty:
                self._keep(stage, config, own)
                if self.carry:
                    pending += own
                continue
            params = pending + own
            pending = []
            if not params:
                log.info("stage %s: data but no free parameters; skipped", stage)
                continue
            log.info("stage %s: fitting %s to %d ROM points and %d pressures (%d cases per "
                     "evaluation, budget %d)", stage, ", ".join(p.name for p in params),
                     len(data.rom), len(data.pressures) + len(data.moment_pressures),
                     len(cases_of(data, self.one_side)), self.budget)
            config, result = self.fit_stage(stage, config, params, fine_config)
            self.results.append(result)
            if self.fine is not None:
                fine_config = self._fine_config
        if pending:
            log.info("calibration: %s not fitted (no later stage with data)",
                     ", ".join(p.name for p in pending))
        self.calibrated = config
        if self.fine is not None:
            self.fine.calibrated = fine_config
            return fine_config
        return config
