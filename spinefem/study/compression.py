"""The axial compression study: nucleus pressure, height loss, bulge and stress path."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.measures.disc import BULGE_SECTORS, DiscMeasures, Snapshot

log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------------------------
# Studies: axial compression (IDP, height loss, bulge, stress path) and disc response to moments.

#: The experimental bulge and IDP-under-moments data the paper compares with, not shipped here.
NOT_SHIPPED = {
    "bulge": ("no experimental numbers shipped: the paper compares with Heuer et al. 2008 "
              "(L3-L4 disc, laser scanning), whose values are not in spinefem/data; it reports "
              "only that the experimental bulging was 12.8-30.6 % lower than its FE predictions "
              "at 7.5 N*m"),
    "idp": ("no experimental numbers shipped: the paper compares with the median and range of "
            "Heuer et al. 2007 (L4-L5, L5-S1), whose values are not in spinefem/data"),
}

ADAMS_FORCE_N = 2000.0


def _adams() -> Any:
    from spinefem.io.experiments import pressure_targets

    return pressure_targets()["compression_2000N_nucleus_pressure"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _check_resume(path: Any, name: str, params: dict[str, Any]) -> dict[str, Any] | None:
    """The case record ``path/cases/name.json`` of the same parameters, or None (rank 0 only).

    None when there is no record, or it is incomplete and saved no state to continue from. A
    complete record is kept; an incomplete one carries ``resume`` (where the state of its last
    converged mark is). A record of other parameters (options or configuration) is an
    InputError (:func:`spinefem.study.runner.check_resume_params`).
    """
    import json

    from spinefem.study.runner import check_resume_params

    case = path / "cases" / f"{name}.json"
    if not case.exists():
        return None
    data = json.loads(case.read_text())
    check_resume_params(case, data.get("params"), params)
    if not data.get("complete") and not data.get("resume"):
        return None
    return data


def _snapshot_arrays(snap: Snapshot) -> dict[str, np.ndarray]:
    """A Snapshot as named arrays (its radial values are this rank's), for a saved state."""
    out = {f"radial {lv}": np.asarray(v) for lv, v in snap.radial.items()}
    out.update({f"q {b}": np.asarray(v) for b, v in snap.q.items()})
    out.update({f"height {lv}": np.array(h) for lv, h in snap.height_mm.items()})
    return out


def _snapshot_from(arrays: dict[str, np.ndarray]) -> Snapshot:
    """The inverse of :func:`_snapshot_arrays`."""
    parts: dict[str, dict[str, Any]] = {"radial": {}, "q": {}, "height": {}}
    for key, value in arrays.items():
        kind, name = key.split(" ", 1)
        parts[kind][name] = value
    return Snapshot(q={k: np.array(v, dtype=float) for k, v in parts["q"].items()},
                    radial={k: np.array(v, dtype=float) for k, v in parts["radial"].items()},
                    height_mm={k: float(v) for k, v in parts["height"].items()})


@dataclass
class CompressionStudy:
    """Axial compression of a segment after the swelling pre-step (``spinefem compression``).

    Records every converged increment (force, IDP, height loss per level) and, at the final
    force, the IDP, height loss, bulge by sector, nucleus stresses and the mid-sagittal stress
    path of every disc. The single model runs on all ranks of COMM_WORLD.
    """

    config: Any
    force_N: float = 2000.0
    follower: bool = True
    segment: str = "L4-S1"
    stage: str = "intact"
    refine: int | None = None
    swelling_dT: float | None = None
    increments: int = 10
    path_points: int = 41
    result: dict[str, Any] = field(default_factory=dict)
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
        from spinefem.study.runner import config_sha256

        return {"force_N": self.force_N, "follower": self.follower, "segment": self.segment,
                "stage": self.stage, "refine": self.refine, "swelling_dT": self.swelling_dT,
                "increments": self.increments, "path_points": self.path_points,
                "config_sha256": config_sha256(self.config)}

    def marks(self) -> list[float]:
        """Ramp fractions to land on: every 1/increments, and 2000 N (the Adams load)."""
        marks = {k / self.increments for k in range(1, self.increments + 1)}
        if ADAMS_FORCE_N < self.force_N:
            marks.add(ADAMS_FORCE_N / self.force_N)
        return sorted(marks)

    def _run_case(self, comm: MPI.Comm, path: Any = None,
                  partial: dict[str, Any] | None = None) -> dict[str, Any]:
        """Swell, compress, measure (collective on ``comm``).

        With ``path``, the case record ``path/cases/compression.json`` is rewritten after every
        increment, and at each converged mark (after the swelling pre-step, then at every ramp
        point of :meth:`marks`) the model state and the swollen reference snapshot are saved to
        ``path/cases/compression.state<k>`` (the record says which). ``partial``: such a record
        of an interrupted run; the study continues from its last saved mark.
        """
        import time

        from spinefem.io.outputs import atomic_write_json
        from spinefem.segment import Segment
        from spinefem.study.runner import load_mark_state, remove_states, save_mark_state

        start = time.perf_counter()
        seg = Segment(self.config, segment=self.segment, stage=self.stage, comm=comm,
                      refine=self.refine)
        meas = DiscMeasures(seg, path_points=self.path_points)
        cases = None if path is None else path / "cases"
        marks = self.marks()
        # where the state of the last saved mark is: {"state_dir", "mark", "n_rows", ...}
        saved: dict[str, Any] = {}
        resume = None
        arrays = None
        if partial is not None and cases is not None:
            info = partial["resume"]
            arrays = load_mark_state(seg, cases / info["state_dir"], extra=True)
            if arrays is None and comm.rank == 0:
                log.info("compression: the saved state does not fit this run (another number "
                         "of ranks?); the study starts again")
        if arrays is not None:
            ref = _snapshot_from(arrays)
            swelling = partial["swelling"]
            rows = list(partial["increments"][: info["n_rows"]])
            saved = dict(info)
            if info["mark"] > 0:
                resume = {**info["progress"], "load_factor": seg.solver.load_factor}
            if comm.rank == 0:
                log.info("compression: continuing from %s (%d increments kept)",
                         f"mark {info['mark']}, {rows[-1]['force_N']:g} N" if info["mark"]
                         else "the swollen state", len(rows) - 1)
        else:
            unswollen = meas.snapshot()
            seg.swell(self.swelling_dT)
            ref = meas.snapshot()
            swelling = {"idp_MPa": seg.nucleus_pressure(),
                        "height_gain_mm": {k: -v for k, v in
                                           meas.height_loss_mm(unswollen).items()},
                        "bulge_mm": {lv: {s: v["mean"] for s, v in d.items()}
                                     for lv, d in meas.bulge_mm(unswollen).items()},
                        "nucleus_stress": meas.nucleus_stress()}
            rows = [{"force_N": 0.0, "iterations": 0, "idp_MPa": swelling["idp_MPa"],
                     "height_loss_mm": {lv: 0.0 for lv in seg.levels}}]
        its0 = seg.solver.total_iterations - int(saved.get("newton_iterations", 0))

        def write(complete: bool = False) -> None:
            if cases is not None and comm.rank == 0:  # progress of a long run, kept on failure
                atomic_write_json(cases / "compression.json",
                                  {"complete": complete, "params": self.params,
                                   "increments": rows, "swelling": swelling,
                                   "seconds": time.perf_counter() - start,
                                   "resume": dict(saved) or None})

        def save(mark: int) -> None:
            if cases is None:
                return
            name = f"compression.state{mark}"
            save_mark_state(seg, cases / name, extra=_snapshot_arrays(ref))
            saved.update(state_dir=name, mark=mark, n_rows=len(rows),
                         newton_iterations=seg.solver.total_iterations - its0,
                         progress=dict(seg.progress))
            write()
            if comm.rank == 0:
                remove_states(cases, "compression", keep=name)
            self._after_mark(mark)

        def record(state: Any) -> None:
            rows.append({"force_N": state.load, "iterations": state.iterations,
                         "idp_MPa": state.idp_MPa, "height_loss_mm": meas.height_loss_mm(ref)})
            lam = seg.solver.load_factor
            at = [k for k, m in enumerate(marks, start=1) if abs(lam - m) <= 1e-12]
            if at and at[0] < len(marks):  # the last mark ends the ramp: no state needed
                save(at[0])
            else:
                write()

        if not saved:
            seg.progress = {}
            save(0)  # the swollen state
        seg.compression(self.force_N, follower=self.follower, marks=marks,
                        callback=record, resume=resume)
        bulge = meas.bulge_mm(ref)
        stress_path = meas.stress_path()
        return {
            "complete": True, "params": self.params, "increments": rows,
            "idp_MPa": seg.nucleus_pressure(), "height_loss_mm": meas.height_loss_mm(ref),
            "bulge_mm": {lv: {s: v["mean"] for s, v in d.items()} for lv, d in bulge.items()},
            "bulge_max_mm": {lv: {s: v["max"] for s, v in d.items()} for lv, d in bulge.items()},
            "nucleus_stress": meas.nucleus_stress(),
            "stress_path": [dataclasses_asdict(p) for p in stress_path],
            "swelling": swelling, "dofs": seg.dofs,
            "newton_iterations": seg.solver.total_iterations - its0,
            "converged_increments": len(rows) - 1,
            "seconds": time.perf_counter() - start, "timings": seg.solver.timings(),
        }

    def _after_mark(self, mark: int) -> None:
        """Called once the state of mark ``mark`` is on disk (mark 0: the swollen state).

        A hook for tests of interruption.
        """

    def run(self, out: Any = None, force: bool = False, resume: bool = False) -> dict[str, Any]:
        """Run the study (collective on COMM_WORLD) and write the results to ``out``.

        ``resume``: a completed run in ``out`` of the same options and configuration is reused;
        an interrupted one continues from the state of its last converged mark (the same
        numbers as an uninterrupted run). A completed run removes its saved states. Other
        options or another configuration: an InputError, before any file changes.
        """
        import time

        from spinefem.io.outputs import atomic_write_json, prepare_output_dir
        from spinefem.study.runner import on_root, remove_states, remove_temporaries, run_cases

        comm = MPI.COMM_WORLD
        start = time.perf_counter()
        path = None
        done = None
        if out is not None:
            path = prepare_output_dir(out, force=force, resume=resume, comm=comm)

            def check() -> dict | None:
                (path / "cases").mkdir(exist_ok=True)
                if not resume:  # a fresh run (--force): no state of an earlier one may remain
                    remove_states(path / "cases", "compression")
                    return None
                stored = _check_resume(path, "compression", self.params)
                remove_temporaries(path, path / "cases")
                return stored

            done = on_root(comm, check)
        partial = None
        if done is not None and not done.get("complete"):
            partial, done = done, None
        if done is None:
            done = run_cases(["compression"],
                             lambda _, sub: self._run_case(sub, path, partial),
                             ranks_per_case=comm.size)[0]
            if path is not None and comm.rank == 0:
                atomic_write_json(path / "cases" / "compression.json", done)
                remove_states(path / "cases", "compression")
        self.result = done
        self._summarise(time.perf_counter() - start, comm.size)
        if path is not None and comm.rank == 0:
            self.write(path)
        comm.barrier()
        return self.summary

    def idp_at(self, force_N: float) -> dict[str, float]:
        """IDP per level at ``force_N`` (MPa), interpolated in the recorded increments."""
        rows = self.result["increments"]
        f = np.array([r["force_N"] for r in rows])
        return {lv: float(np.interp(force_N, f, [r["idp_MPa"][lv] for r in rows]))
                if f.min() <= force_N <= f.max() + 1e-9 else float("nan")
                for lv in rows[0]["idp_MPa"]}

    def _summarise(self, wall: float, ranks: int) -> None:
        from spinefem.io.outputs import provenance

        r = self.result
        adams = _adams()
        at = self.idp_at(ADAMS_FORCE_N)
        nucleus = {}
        for lv, pts in _path_by_level(r["stress_path"]).items():
            inside = [p for p in pts if p["in_nucleus"]]
            h = float(np.mean([p["s_horizontal_MPa"] for p in inside])) if inside else None
            v = float(np.mean([p["s_vertical_MPa"] for p in inside])) if inside else None
            nucleus[lv] = {"path_horizontal_MPa": h, "path_vertical_MPa": v,
                           "path_points_in_nucleus": len(inside), **r["nucleus_stress"][lv]}
            vol = r["nucleus_stress"][lv]
            nucleus[lv]["horizontal_over_vertical"] = (
                vol["horizontal_MPa"] / vol["vertical_MPa"] if vol["vertical_MPa"] else None)
        self.summary = {
            "force_N": self.force_N, "follower": self.follower, "segment": self.segment,
            "stage": self.stage,
            "idp_MPa": r["idp_MPa"], "height_loss_mm": r["height_loss_mm"],
            "bulge_mm": r["bulge_mm"], "bulge_max_mm": r["bulge_max_mm"],
            "nucleus_stress_MPa": nucleus,
            "unloaded_idp_MPa": r["swelling"]["idp_MPa"],
            "unloaded": r["swelling"],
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
            },
            "dofs": r["dofs"], "newton_iterations": r["newton_iterations"],
            "converged_increments": r["converged_increments"],
            "case_seconds": round(r["seconds"], 2), "wall_time_s": round(wall, 2),
            **provenance(self.config, mesh={"dofs": r["dofs"],
                                            "refine": self.refine or self.config.mesh.refine},
                         ranks_per_model=ranks, timings=r["timings"]),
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

    def write(self, path: Any) -> None:
        """Write summary.json, increments.csv, stress_path.csv and the figures (rank 0)."""
        from spinefem.io.outputs import atomic_write_csv, atomic_write_json

        r = self.result
        note = (f"spinefem compression: {self.segment} {self.stage}, "
                f"{'follower' if self.follower else 'dead'} load {self.force_N:g} N; "
                "provenance in summary.json")
        atomic_write_json(path / "summary.json", self.summary)
        atomic_write_csv(path / "increments.csv",
                         ["level", "force_N", "idp_MPa", "height_loss_mm", "iterations"],
                         [[lv, row["force_N"], row["idp_MPa"][lv], row["height_loss_mm"][lv],
                           row["iterations"]] for row in r["increments"]
                          for lv in row["idp_MPa"]],
                         comments=[note, "every converged increment; force_N = 0 is the "
                                         "swollen unloaded state"])
        atomic_write_csv(path / "stress_path.csv",
                         ["level", "x_mm", "s_horizontal_MPa", "s_vertical_MPa", "region",
                          "in_nucleus"],
                         [[p["level"], p["x_mm"], p["s_horizontal_MPa"], p["s_vertical_MPa"],
                           p["region"], int(p["in_nucleus"])] for p in r["stress_path"]],
                         comments=[note, "mid-sagittal path at mid-height, x_mm anterior "
                                         "positive from the disc centre; stresses compression "
                                         "positive (MPa) in the disc frame"])
        self.plot(path)

    def plot(self, path: Any) -> None:
        """idp_force.png, stress_path.png and bulge.png with the experiments and sources."""
        plt = _plt()
        r = self.result
        adams = _adams()
        levels = list(r["idp_MPa"])
        title = f"{self.segment} {self.stage}, {'follower' if self.follower else 'dead'} load"

        fig, ax = plt.subplots(figsize=(5, 4))
        for lv in levels:
            ax.plot([row["force_N"] for row in r["increments"]],
                    [row["idp_MPa"][lv] for row in r["increments"]], "-o", ms=3,
                    label=f"spinefem {lv}")
        ax.errorbar([ADAMS_FORCE_N], [adams.value_MPa], yerr=[adams.sd_MPa], fmt="s", color="k",
                    capsize=4, label=f"{adams.source} ({adams.level}, mean +- SD)")
        ax.set_xlabel("compressive force (N)")
        ax.set_ylabel("intradiscal pressure (MPa)")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path / "idp_force.png", dpi=120)
        plt.close(fig)

        by_level = _path_by_level(r["stress_path"])
        fig, axes = plt.subplots(1, len(levels), figsize=(5 * len(levels), 4), squeeze=False)
        for ax, lv in zip(axes[0], levels, strict=True):
            pts = by_level[lv]
            x = [p["x_mm"] for p in pts]
            ax.axhspan(adams.value_MPa - adams.sd_MPa, adams.value_MPa + adams.sd_MPa,
                       color="0.85", label=f"{adams.source}: {adams.value_MPa} +- "
                                           f"{adams.sd_MPa} MPa at 2000 N")
            ax.plot(x, [p["s_horizontal_MPa"] for p in pts], "-o", ms=3, label="S_Hor")
            ax.plot(x, [p["s_vertical_MPa"] for p in pts], "-s", ms=3, label="S_Ver")
            ax.set_xlabel("antero-posterior position x (mm, anterior +)")
            ax.set_ylabel("compressive stress (MPa)")
            ax.set_title(f"{lv}: {self.force_N:g} N", fontsize=9)
            if abs(self.force_N - ADAMS_FORCE_N) > 1e-9:
                ax.text(0.02, 0.02, "the experimental band is for 2000 N", fontsize=7,
                        transform=ax.transAxes)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(path / "stress_path.png", dpi=120)
        plt.close(fig)

        sectors = [s for s in BULGE_SECTORS if len(BULGE_SECTORS[s]) == 1]
        fig, ax = plt.subplots(figsize=(7, 4))
        width = 0.8 / len(levels)
        for k, lv in enumerate(levels):
            pos = np.arange(len(sectors)) + k * width
            ax.bar(pos, [r["bulge_mm"][lv][s] for s in sectors], width, label=f"{lv} mean")
            ax.plot(pos, [r["bulge_max_mm"][lv][s] for s in sectors], "k_", ms=10)
        ax.plot([], [], "k_", label="max")
        ax.set_xticks(np.arange(len(sectors)) + 0.4 - width / 2,
                      [s.replace("_", "\n") for s in sectors], fontsize=7)
        ax.set_ylabel("radial bulge (mm, outward +)")
        ax.set_title(f"{title}, {self.force_N:g} N (no experimental bulge data shipped)",
                     fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path / "bulge.png", dpi=120)
        plt.close(fig)


def dataclasses_asdict(obj: Any) -> dict[str, Any]:
    """A dataclass as a dict (JSON-ready)."""
    import dataclasses

    return dataclasses.asdict(obj)


def _path_by_level(points: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for p in points:
        out.setdefault(p["level"], []).append(p)
    return out
