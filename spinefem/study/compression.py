"""The axial compression study: nucleus pressure, height loss, bulge and stress path.

One case (``DIR/cases/compression.json``, :class:`CompressionCase`): the swelling pre-step, then
a dead or follower compression ramp on a model spread over all ranks. The measurements are
those of :class:`spinefem.measures.disc.DiscMeasures`, the figures those of
:mod:`spinefem.plots.disc`.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from mpi4py import MPI

import numpy as np

from spinefem.measures.disc import BULGE_SECTORS, DiscMeasures, Snapshot
from spinefem.plots.disc import by_level, plot_bulge, plot_idp_force, plot_stress_path
from spinefem.study.base import Run, Study
from spinefem.study.store import CaseStore

log = logging.getLogger(__name__)

__all__ = ["ADAMS_FORCE_N", "MEASURE_DEFINITIONS", "NOT_SHIPPED", "CompressionCase",
           "CompressionStudy"]

#: What the bulge and IDP-under-moments figures have beside them (the bulge data the paper
#: compares with are not shipped).
NOT_SHIPPED = {
    "bulge": ("no experimental numbers shipped: the paper compares with Heuer et al. 2008 "
              "(L3-L4 disc, laser scanning), whose values are not in spinefem/data; it reports "
              "only that the experimental bulging was 12.8-30.6 % lower than its FE predictions "
              "at 7.5 N*m"),
    "idp": ("L4-L5 flexion and extension: the medians of Heuer et al. 2007b at every stage "
            "(spinefem/data/idp_stepwise_L4L5_heuer2007b.csv, drawn); lateral bending and axial "
            "rotation are given there only as regressions on the ROM, and L5-S1 not at all, so "
            "those bars have no data beside them"),
}

ADAMS_FORCE_N = 2000.0

#: what the summaries' sector and surface-strain entries are (compression, disc-response)
MEASURE_DEFINITIONS = {
    "sectors": "per annulus sector at the final load, from the DG0 cell fields: largest cell "
               "value (fibre_stretch: the more stretched fibre family; max_principal_MPa, "
               "von_mises_MPa, fibre_stress_MPa = a.sigma a) and its volume-weighted 95 % "
               "quantile over the sector (<name>_p95, the mesh-robust value); "
               "fibre_stretch_peak_s: height fraction of the largest fibre stretch",
    "annulus_surface_strain_pct": "Green-Lagrange strain (percent) on the outer annulus "
                                  "surface since the swollen state, along the disc axis "
                                  "(axial) and the outline (circumferential), at the facet "
                                  "midpoints, the 10 % of the disc height next to each "
                                  "endplate left out: largest and smallest",
}


def _adams() -> Any:
    from spinefem.io.experiments import pressure_targets

    return pressure_targets()["compression_2000N_nucleus_pressure"]


def _snapshot_arrays(snap: Snapshot) -> dict[str, np.ndarray]:
    """A Snapshot as named arrays (its radial values are this rank's), for a saved state."""
    out = {f"radial {lv}": np.asarray(v) for lv, v in snap.radial.items()}
    out.update({f"surface {lv}": np.asarray(v) for lv, v in snap.surface.items()})
    out.update({f"q {b}": np.asarray(v) for b, v in snap.q.items()})
    out.update({f"height {lv}": np.array(h) for lv, h in snap.height_mm.items()})
    return out


def _snapshot_from(arrays: dict[str, np.ndarray]) -> Snapshot:
    """The inverse of :func:`_snapshot_arrays`."""
    parts: dict[str, dict[str, Any]] = {"radial": {}, "q": {}, "height": {}, "surface": {}}
    for key, value in arrays.items():
        kind, name = key.split(" ", 1)
        parts[kind][name] = value
    return Snapshot(q={k: np.array(v, dtype=float) for k, v in parts["q"].items()},
                    radial={k: np.array(v, dtype=float) for k, v in parts["radial"].items()},
                    height_mm={k: float(v) for k, v in parts["height"].items()},
                    surface={k: np.array(v, dtype=float) for k, v in parts["surface"].items()})


# ------------------------------------------------------------------------------------------------
# The record of the case.


@dataclass(frozen=True)
class CompressionCase:
    """The record of the compression case, as ``DIR/cases/compression.json`` holds it.

    ``increments``: one row per converged increment (``force_N``, ``iterations``, ``idp_MPa``
    and ``height_loss_mm`` by level; the first is the swollen unloaded state); ``swelling``:
    the swollen state's measures. While the ramp runs (``complete`` false), ``resume`` says
    where the state of the last saved mark is (``state_dir``, ``mark``, ``n_rows``,
    ``newton_iterations``, ``progress``); once complete, the measures at the final force.
    """

    complete: bool
    params: Mapping[str, Any]
    increments: tuple[dict[str, Any], ...]
    swelling: dict[str, Any]
    seconds: float
    resume: dict[str, Any] | None = None
    idp_MPa: dict[str, float] = field(default_factory=dict)
    height_loss_mm: dict[str, float] = field(default_factory=dict)
    bulge_mm: dict[str, dict[str, float]] = field(default_factory=dict)
    bulge_max_mm: dict[str, dict[str, float]] = field(default_factory=dict)
    nucleus_stress: dict[str, dict[str, float]] = field(default_factory=dict)
    stress_path: tuple[dict[str, Any], ...] = ()
    sectors: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    surface_strain_pct: dict[str, dict[str, float]] = field(default_factory=dict)
    dofs: int | None = None
    newton_iterations: int = 0
    converged_increments: int = 0
    timings: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The record as written (the keys in the order of the file)."""
        if not self.complete:
            return {"complete": False, "params": self.params,
                    "increments": list(self.increments), "swelling": self.swelling,
                    "seconds": self.seconds, "resume": self.resume}
        return {"complete": True, "params": self.params, "increments": list(self.increments),
                "idp_MPa": self.idp_MPa, "height_loss_mm": self.height_loss_mm,
                "bulge_mm": self.bulge_mm, "bulge_max_mm": self.bulge_max_mm,
                "nucleus_stress": self.nucleus_stress, "stress_path": list(self.stress_path),
                "sectors": self.sectors, "surface_strain_pct": self.surface_strain_pct,
                "swelling": self.swelling, "dofs": self.dofs,
                "newton_iterations": self.newton_iterations,
                "converged_increments": self.converged_increments, "seconds": self.seconds,
                "timings": self.timings}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CompressionCase:
        """The record read from its file."""
        names = set(cls.__dataclass_fields__) - {"increments", "stress_path"}
        return cls(increments=tuple(data.get("increments", ())),
                   stress_path=tuple(data.get("stress_path", ())),
                   **{k: v for k, v in data.items() if k in names})


class _Ramp:
    """The swelling and the compression ramp of the case, its record and its marks.

    At each converged mark (after the swelling pre-step, then at every ramp point of the
    study's marks but the last) the model state and the swollen reference snapshot are saved
    (:meth:`CaseStore.save_mark`); between marks the record is rewritten after every
    increment.
    """

    def __init__(self, study: CompressionStudy, seg: Any, meas: DiscMeasures,
                 store: CaseStore, start: float) -> None:
        self.study, self.seg, self.meas, self.store, self.start = study, seg, meas, store, start
        self.params = study.params
        self.marks = study.marks()
        self.rows: list[dict[str, Any]] = []
        self.swelling: dict[str, Any] = {}
        self.ref = Snapshot(q={}, radial={}, height_mm={})  # the swollen state, once known
        # where the state of the last saved mark is: {"state_dir", "mark", "n_rows", ...}
        self.saved: dict[str, Any] = {}
        self.its0 = 0

    def swell(self) -> None:
        """The swelling pre-step; the swollen state is the reference of every measure."""
        seg, meas = self.seg, self.meas
        unswollen = meas.snapshot()
        seg.swell(self.study.swelling_dT)
        self.ref = meas.snapshot()
        self.swelling = {"idp_MPa": seg.nucleus_pressure(),
                         "height_gain_mm": {k: -v for k, v in
                                            meas.height_loss_mm(unswollen).items()},
                         "bulge_mm": {lv: {s: v["mean"] for s, v in d.items()}
                                      for lv, d in meas.bulge_mm(unswollen).items()},
                         "nucleus_stress": meas.nucleus_stress()}
        self.rows = [{"force_N": 0.0, "iterations": 0, "idp_MPa": self.swelling["idp_MPa"],
                      "height_loss_mm": {lv: 0.0 for lv in seg.levels}}]

    def continue_from(self, partial: Mapping[str, Any] | None) -> dict[str, Any] | None:
        """Load the last saved mark of an interrupted record ``partial`` (collective).

        Returns the progress for ``Segment.compression(resume=...)`` (None from the swollen
        state, mark 0); sets :attr:`saved` when the state fits this run, else leaves it empty
        (the case starts again).
        """
        if partial is None:
            return None
        info = partial["resume"]
        arrays = self.store.load_mark(self.seg, info, extra=True)
        if arrays is None:
            if self.seg.comm.rank == 0:
                log.info("compression: the saved state does not fit this run (another number "
                         "of ranks?); the study starts again")
            return None
        self.ref = _snapshot_from(arrays)
        self.swelling = partial["swelling"]
        self.rows = list(partial["increments"][: info["n_rows"]])
        self.saved = dict(info)
        if self.seg.comm.rank == 0:
            log.info("compression: continuing from %s (%d increments kept)",
                     f"mark {info['mark']}, {self.rows[-1]['force_N']:g} N" if info["mark"]
                     else "the swollen state", len(self.rows) - 1)
        if info["mark"] > 0:
            return {**info["progress"], "load_factor": self.seg.solver.load_factor}
        return None

    def record(self) -> CompressionCase:
        """The record of the ramp so far."""
        return CompressionCase(False, self.params, tuple(self.rows), self.swelling,
                               time.perf_counter() - self.start,
                               resume=dict(self.saved) or None)

    def save(self, mark: int) -> None:
        """Save the state of ``mark`` (0: the swollen state) and point the record to it."""
        if not self.store.active:
            return
        self.saved = {"state_dir": CaseStore.state_name("compression", mark), "mark": mark,
                      "n_rows": len(self.rows),
                      "newton_iterations": self.seg.solver.total_iterations - self.its0,
                      "progress": dict(self.seg.progress)}
        self.store.save_mark(self.seg, "compression", mark, self.record(),
                             extra=_snapshot_arrays(self.ref))

    def __call__(self, state: Any) -> None:
        self.rows.append({"force_N": state.load, "iterations": state.iterations,
                          "idp_MPa": state.idp_MPa,
                          "height_loss_mm": self.meas.height_loss_mm(self.ref)})
        lam = self.seg.solver.load_factor
        at = [k for k, m in enumerate(self.marks, start=1) if abs(lam - m) <= 1e-12]
        if at and at[0] < len(self.marks):  # the last mark ends the ramp: no state needed
            self.save(at[0])
        else:
            self.store.write("compression", self.record())


# ------------------------------------------------------------------------------------------------
# The study.


@dataclass
class CompressionStudy(Study):
    """Axial compression of a segment after the swelling pre-step (``spinefem compression``).

    Records every converged increment (force, IDP, height loss per level) and, at the final
    force, the IDP, height loss, bulge by sector, nucleus stresses and the mid-sagittal stress
    path of every disc. The single model runs on all ranks of COMM_WORLD.
    """

    record_keys: ClassVar[tuple[str, ...]] = ("increments",)

    config: Any
    force_N: float = 2000.0
    follower: bool = True
    segment: str = "L4-S1"
    stage: str = "intact"
    refine: int | None = None
    swelling_dT: float | None = None
    increments: int = 10
    path_points: int = 41
    result: CompressionCase | None = None
    summary: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from spinefem.errors import InputError
        from spinefem.names import parse_stage, parse_swelling_dT, segment_levels

        parse_stage(self.stage)
        segment_levels(self.segment)
        if not 0 < self.force_N <= 10000:
            raise InputError(f"--force-N {self.force_N:g} is out of range (0, 10000] N")
        if not 1 <= self.increments <= 200:
            raise InputError(f"--increments {self.increments} is out of range [1, 200]")
        if not 3 <= self.path_points <= 1000:
            raise InputError(f"--path-points {self.path_points} is out of range [3, 1000]")
        parse_swelling_dT(self.swelling_dT)

    @property
    def params(self) -> dict[str, Any]:
        """The options and the configuration that define the run (checked on --resume)."""
        from spinefem.study.store import config_sha256

        return {"force_N": self.force_N, "follower": self.follower, "segment": self.segment,
                "stage": self.stage, "refine": self.refine, "swelling_dT": self.swelling_dT,
                "increments": self.increments, "path_points": self.path_points,
                "config_sha256": config_sha256(self.config)}

    def case_names(self) -> list[str]:
        """The one case."""
        return ["compression"]

    def marks(self) -> list[float]:
        """Ramp fractions to land on: every 1/increments, and 2000 N (the Adams load)."""
        marks = {k / self.increments for k in range(1, self.increments + 1)}
        if ADAMS_FORCE_N < self.force_N:
            marks.add(ADAMS_FORCE_N / self.force_N)
        return sorted(marks)

    def _run_case(self, comm: MPI.Comm, store: CaseStore,
                  partial: Mapping[str, Any] | None = None) -> CompressionCase:
        """Swell, compress, measure (collective on ``comm``).

        An active ``store`` keeps the record ``compression.json``, rewritten after every
        increment, and the state of the last converged mark (:class:`_Ramp`). ``partial``:
        such a record of an interrupted run; the study continues from its last saved mark.
        """
        from spinefem.segment import Segment

        start = time.perf_counter()
        seg = Segment(self.config, segment=self.segment, stage=self.stage, comm=comm,
                      refine=self.refine)
        meas = DiscMeasures(seg, path_points=self.path_points)
        ramp = _Ramp(self, seg, meas, store.on(comm), start)
        resume = ramp.continue_from(partial)
        if not ramp.saved:
            ramp.swell()
        ramp.its0 = seg.solver.total_iterations - int(ramp.saved.get("newton_iterations", 0))
        if not ramp.saved:
            seg.progress = {}
            ramp.save(0)  # the swollen state
        seg.compression(self.force_N, follower=self.follower, marks=ramp.marks,
                        callback=self.tap_fields(seg, "compression", ramp, "force_N"),
                        resume=resume)
        self.close_fields("compression")
        from spinefem.measures.sectors import SectorFields

        bulge = meas.bulge_mm(ramp.ref)
        stress_path = meas.stress_path()
        sectors = SectorFields(seg).measure()
        return CompressionCase(
            complete=True, params=self.params, increments=tuple(ramp.rows),
            idp_MPa=seg.nucleus_pressure(), height_loss_mm=meas.height_loss_mm(ramp.ref),
            bulge_mm={lv: {s: v["mean"] for s, v in d.items()} for lv, d in bulge.items()},
            bulge_max_mm={lv: {s: v["max"] for s, v in d.items()} for lv, d in bulge.items()},
            nucleus_stress=meas.nucleus_stress(),
            stress_path=tuple(dataclasses.asdict(p) for p in stress_path),
            sectors=sectors, surface_strain_pct=meas.surface_strain_pct(ramp.ref),
            swelling=ramp.swelling, dofs=seg.dofs,
            newton_iterations=seg.solver.total_iterations - ramp.its0,
            converged_increments=len(ramp.rows) - 1, seconds=time.perf_counter() - start,
            timings=seg.solver.timings())

    def solve(self, run: Run) -> None:
        """The case kept from an earlier run, or solved (continued) on all ranks."""
        from spinefem.study.runner import run_cases

        done = run.done.get("compression")
        if done is not None:
            self.result = CompressionCase.from_json(done)
            return
        partial = run.partial.get("compression")
        self.result = run_cases(["compression"],
                                lambda _, sub: self._run_case(sub, run.store, partial),
                                ranks_per_case=run.comm.size, comm=run.comm)[0]
        run.store.complete("compression", self.result)

    @property
    def case(self) -> CompressionCase:
        """The record of the case of the last run."""
        if self.result is None:
            raise RuntimeError("CompressionStudy: no result before run()")
        return self.result

    def idp_at(self, force_N: float) -> dict[str, float]:
        """IDP per level at ``force_N`` (MPa), interpolated in the recorded increments."""
        rows = self.case.increments
        f = np.array([r["force_N"] for r in rows])
        return {lv: float(np.interp(force_N, f, [r["idp_MPa"][lv] for r in rows]))
                if f.min() <= force_N <= f.max() + 1e-9 else float("nan")
                for lv in rows[0]["idp_MPa"]}

    def _nucleus(self) -> dict[str, dict[str, Any]]:
        """The nucleus stresses of each level: on the stress path and over the volume."""
        r = self.case
        nucleus = {}
        for lv, pts in by_level(r.stress_path).items():
            inside = [p for p in pts if p["in_nucleus"]]
            h = float(np.mean([p["s_horizontal_MPa"] for p in inside])) if inside else None
            v = float(np.mean([p["s_vertical_MPa"] for p in inside])) if inside else None
            nucleus[lv] = {"path_horizontal_MPa": h, "path_vertical_MPa": v,
                           "path_points_in_nucleus": len(inside), **r.nucleus_stress[lv]}
            vol = r.nucleus_stress[lv]
            nucleus[lv]["horizontal_over_vertical"] = (
                vol["horizontal_MPa"] / vol["vertical_MPa"] if vol["vertical_MPa"] else None)
        return nucleus

    def collect(self, wall: float, ranks: int) -> None:
        """The summary of the case (every rank)."""
        from spinefem.io.outputs import provenance

        r = self.case
        adams = _adams()
        at = self.idp_at(ADAMS_FORCE_N)
        self.summary = {
            "force_N": self.force_N, "follower": self.follower, "segment": self.segment,
            "stage": self.stage,
            "idp_MPa": r.idp_MPa, "height_loss_mm": r.height_loss_mm,
            "bulge_mm": r.bulge_mm, "bulge_max_mm": r.bulge_max_mm,
            "nucleus_stress_MPa": self._nucleus(),
            "sectors": r.sectors, "annulus_surface_strain_pct": r.surface_strain_pct,
            "unloaded_idp_MPa": r.swelling["idp_MPa"],
            "unloaded": r.swelling,
            "experiment": {
                "source": adams.source, "level": adams.level, "load": adams.load,
                "value_MPa": adams.value_MPa, "sd_MPa": adams.sd_MPa,
                "model_idp_at_2000N_MPa": at,
                "within_1sd": {lv: bool(abs(v - adams.value_MPa) <= adams.sd_MPa)
                               if np.isfinite(v) else None for lv, v in at.items()},
            },
            "definitions": {
                "idp_MPa": "volume average of -tr(sigma)/3 over the nucleus",
                "height_loss_mm": "shortening of the disc axis between the interface planes at "
                                  "the disc centre since the swollen neutral state (rigid-body "
                                  "dofs)",
                "bulge_mm": "radial displacement of the outer annulus relative to the disc "
                            "frame carried by its vertebrae, since the swollen state; mean over "
                            "the mid-height ring of each sector (bulge_max_mm: max over the "
                            "sector)",
                "unloaded": "the swollen equilibrium before loading; its height_gain_mm and "
                            "bulge_mm are measured from the mesh geometry, so they include "
                            "any ligament pre-tension as well as the swelling",
                "stress_path": "mid-sagittal line at mid-height, DG0 Cauchy stress, "
                               "compression positive, in the disc frame at mid-height",
                **MEASURE_DEFINITIONS,
            },
            "dofs": r.dofs, "newton_iterations": r.newton_iterations,
            "converged_increments": r.converged_increments,
            "case_seconds": round(r.seconds, 2), "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": r.dofs,
                                            "refine": self.refine or self.config.mesh.refine},
                         ranks_per_model=ranks, timings=r.timings),
        }

    def print_table(self) -> None:
        """Print the disc measures beside Adams et al. 1996 on rank 0."""
        if MPI.COMM_WORLD.rank != 0:
            return
        from rich.console import Console
        from rich.table import Table

        s = self.summary
        exp = s["experiment"]
        table = Table(title=f"{self.segment} {self.stage}: {self.force_N:g} N "
                            f"{'follower' if self.follower else 'dead'} load")
        for col in ("level", "IDP (MPa)", "IDP at 2000 N", "S_hor / S_ver nucleus (MPa)",
                    "height loss (mm)", "lateral bulge mean / max (mm)"):
            table.add_column(col)
        for lv, idp in s["idp_MPa"].items():
            ns = s["nucleus_stress_MPa"][lv]
            table.add_row(lv, f"{idp:.3f}", f"{exp['model_idp_at_2000N_MPa'][lv]:.3f}",
                          f"{ns['horizontal_MPa']:.3f} / {ns['vertical_MPa']:.3f}",
                          f"{s['height_loss_mm'][lv]:.3f}",
                          f"{s['bulge_mm'][lv]['lateral']:.3f} / "
                          f"{s['bulge_max_mm'][lv]['lateral']:.3f}")
        console = Console()
        console.print(table)
        console.print(f"experiment: {exp['source']} ({exp['level']}, {exp['load']}): "
                      f"{exp['value_MPa']} +- {exp['sd_MPa']} MPa")

    def write(self, path: Path) -> None:
        """Write summary.json, increments.csv, stress_path.csv and the figures (rank 0)."""
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json

        r = self.case
        note = (f"spinefem compression: {self.segment} {self.stage}, "
                f"{'follower' if self.follower else 'dead'} load {self.force_N:g} N; "
                "provenance in summary.json")
        atomic_write_json(path / "summary.json", self.summary)
        atomic_write_csv(path / "increments.csv",
                         ["level", "force_N", "idp_MPa", "height_loss_mm", "iterations"],
                         [[lv, row["force_N"], row["idp_MPa"][lv], row["height_loss_mm"][lv],
                           row["iterations"]] for row in r.increments
                          for lv in row["idp_MPa"]],
                         comments=[note, "every converged increment; force_N = 0 is the "
                                         "swollen unloaded state"])
        atomic_write_csv(path / "stress_path.csv",
                         ["level", "x_mm", "s_horizontal_MPa", "s_vertical_MPa", "region",
                          "in_nucleus"],
                         [[p["level"], p["x_mm"], p["s_horizontal_MPa"], p["s_vertical_MPa"],
                           p["region"], int(p["in_nucleus"])] for p in r.stress_path],
                         comments=[note, "mid-sagittal path at mid-height, x_mm anterior "
                                         "positive from the disc centre; stresses compression "
                                         "positive (MPa) in the disc frame"])
        self.plot(path)

    def plot(self, path: Path) -> None:
        """idp_force.png, stress_path.png and bulge.png with the experiments and sources."""
        r = self.case
        adams = _adams()
        levels = list(r.idp_MPa)
        title = f"{self.segment} {self.stage}, {'follower' if self.follower else 'dead'} load"
        plot_idp_force(r.increments, levels, adams, ADAMS_FORCE_N, path / "idp_force.png",
                       title)
        plot_stress_path(r.stress_path, levels, adams, ADAMS_FORCE_N, self.force_N,
                         path / "stress_path.png", title)
        plot_bulge(r.bulge_mm, r.bulge_max_mm,
                   [s for s in BULGE_SECTORS if len(BULGE_SECTORS[s]) == 1], levels,
                   path / "bulge.png",
                   f"{title}, {self.force_N:g} N (no experimental bulge data shipped)")
