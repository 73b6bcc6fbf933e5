"""The converged state of a segment: in memory (checkpoint, restore) and on disk (save, load).

In memory a checkpoint is a copy of the solver's reduced unknowns z: enough to return to a state
of the same load path (the body dof modes and loads are the caller's).

On disk a state is a directory with one ``rank{r}of{n}.npz`` per rank, holding that rank's part
of z in this distribution plus everything the next increment depends on:

==================  ===========================================================================
``z``               the rank's reduced unknowns
``bodies``          the body names, sorted
``modes``           the dof modes of each body (``fixed``, ``free``, ``prescribed``, ``loaded``)
``values``          the dof values of each body (prescribed mm/rad, loads N/N*mm)
``alpha``           the constraint scale of the coupling
``swelling``        the nucleus swelling dT (degC)
``neutral_levels``  the levels, sorted; ``neutral``: their neutral relative rotations (3x3)
``load_factor``     the solver's load factor
``dofs``            the global number of unknowns (checks that the state fits the model)
``followers``       the follower-force magnitudes (N); states without it leave them unchanged
==================  ===========================================================================

A file is written under a temporary name, then renamed, so a killed run leaves either the old
state or the new one. A state can be loaded only by a model of the same configuration on the
same number of ranks.

A field state (:func:`field_state`) is the displacement-pressure field w and the body dofs
themselves, not z: it can start a model of the same segment on another mesh
(:func:`start_from`), interpolated, as a finer mesh starts from the equilibrium of a coarser
one (mesh sequencing): Newton then converges from there in a few iterations, where a ramp
from the reference state takes many increments.

A mark state (:func:`save_mark_state`) is such a directory with, beside it, arrays of each rank
that the continuation of a study's case needs besides the model state.
"""

from __future__ import annotations

import contextlib
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from mpi4py import MPI

import numpy as np

from spinefem.errors import InputError

if TYPE_CHECKING:
    from spinefem.segment import Segment

__all__ = ["FieldState", "checkpoint", "damaged_state_error", "field_state", "load_mark_state",
           "load_state", "restore", "save_mark_state", "save_state", "start_from",
           "unreadable_state"]


def checkpoint(seg: Segment) -> Any:
    """A copy of the current converged state (reduced unknowns z), for :func:`restore`."""
    return seg.solver.z.copy()


def restore(seg: Segment, saved: Any) -> None:
    """Return ``seg`` to a state taken by :func:`checkpoint` (collective)."""
    saved.copy(seg.solver.z)
    seg.solver.restore()
    seg.solver.load_factor = 0.0


class FieldState(NamedTuple):
    """A converged state as fields: w (a copy, on its own mesh) and every body's six dofs."""

    w: Any
    q: dict[str, np.ndarray]


def field_state(seg: Segment) -> FieldState:
    """The current state of ``seg`` as fields, for :func:`start_from` on another mesh."""
    return FieldState(seg.coupling.w.copy(),
                      {k: v.copy() for k, v in seg.coupling.q_by_body.items()})


def start_from(seg: Segment, state: FieldState, padding: float = 1.0) -> None:
    """Set the unknowns of ``seg`` to ``state`` of another mesh, interpolated (collective).

    Each sub-space of W (the displacement, the cell pressure) is interpolated on its own into
    the cells of ``seg``; the slave displacements then follow the body dofs of ``state`` and
    the Dirichlet dofs their values (:meth:`RigidCoupling.initial_vector`). Points of ``seg``'s
    mesh up to ``padding`` (mm) outside the other mesh (a finer mesh's curved outline passes
    outside a coarser one's polygon) are evaluated in the cell found nearby, extrapolated.
    Nothing else changes: the loads, the swelling and the body dof modes are the caller's, and
    the state is not an equilibrium of ``seg`` until a solve makes it one.
    """
    from dolfinx import fem

    w_to, w_from = seg.coupling.w, state.w
    if w_to.function_space.num_sub_spaces != w_from.function_space.num_sub_spaces:
        raise InputError("start_from: the state has another element (mesh.element) than the "
                         "model; give a state of the same configuration on another mesh")
    if set(state.q) != set(seg.bodies):
        raise InputError(f"start_from: the state's bodies {sorted(state.q)} are not the model's "
                         f"{sorted(seg.bodies)}; give a state of the same segment")
    mesh = w_to.function_space.mesh
    cells = np.arange(mesh.topology.index_map(mesh.topology.dim).size_local, dtype=np.int32)
    spaces = range(w_to.function_space.num_sub_spaces) or [None]
    for i in spaces:
        V_to, to_map = (w_to.function_space, None) if i is None else \
            w_to.function_space.sub(i).collapse()
        V_from, from_map = (w_from.function_space, None) if i is None else \
            w_from.function_space.sub(i).collapse()
        u_from = fem.Function(V_from)
        u_from.x.array[:] = w_from.x.array if from_map is None else w_from.x.array[from_map]
        u_to = fem.Function(V_to)
        data = fem.create_interpolation_data(V_to, V_from, cells, padding=padding)
        u_to.interpolate_nonmatching(u_from, cells, data)
        if to_map is None:
            w_to.x.array[:] = u_to.x.array
        else:
            w_to.x.array[to_map] = u_to.x.array
    w_to.x.scatter_forward()
    z = seg.coupling.initial_vector(state.q)
    z.copy(seg.solver.z)
    z.destroy()
    seg.solver.restore()


def _rank_file(seg: Segment) -> str:
    return f"rank{seg.comm.rank}of{seg.comm.size}.npz"


def save_state(seg: Segment, directory: str | Path) -> None:
    """Write the converged state of ``seg`` to ``directory`` for :func:`load_state` (collective)."""
    directory = Path(directory)
    if seg.comm.rank == 0:
        directory.mkdir(parents=True, exist_ok=True)
    seg.comm.barrier()
    names = sorted(seg.bodies)
    data = {
        "z": seg.solver.z.getArray(readonly=True).copy(),
        "modes": np.array([[str(m) for m in seg.bodies[n].modes] for n in names]),
        "values": np.array([seg.bodies[n].values for n in names]),
        "bodies": np.array(names),
        "alpha": seg.coupling.constraint_scale,
        "swelling": np.array(float(seg.formulation.swelling.value)),
        "neutral_levels": np.array(sorted(seg.neutral)),
        "neutral": np.array([seg.neutral[lv] for lv in sorted(seg.neutral)]),
        "load_factor": np.array(seg.solver.load_factor),
        "dofs": np.array(seg.dofs),
        "followers": np.array([f.magnitude for f in seg.followers], dtype=float),
    }
    name = _rank_file(seg)
    _write_npz(directory / name, data)
    seg.comm.barrier()


def _write_npz(path: Path, arrays: Mapping[str, Any]) -> None:
    """Write ``arrays`` to ``path`` under a temporary name, then rename it.

    A write that fails (a full disk) leaves no temporary file and raises an ``OSError`` that
    names ``path``.
    """
    tmp = path.with_name(f".{path.name}.tmp.npz")
    try:
        np.savez(tmp, **arrays)
        tmp.replace(path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from exc


#: what reading a damaged .npz file can raise (truncated or overwritten zip, bad CRC, garbage
#: that numpy takes for a pickle and refuses)
_DAMAGE = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)


def unreadable_state(directory: str | Path) -> tuple[Path, str] | None:
    """The first file of the saved state in ``directory`` that cannot be read whole, and why.

    Every ``.npz`` file (of every rank, and the extra arrays) is read to its end, so a
    truncated or overwritten file is found before a run relies on it. None: all can be read.
    """
    for path in sorted(Path(directory).glob("*.npz")):
        if path.name.startswith("."):
            continue  # a temporary of a killed write, never renamed
        try:
            with np.load(path) as data:
                for key in data.files:
                    data[key]
        except _DAMAGE as exc:
            return path, f"{type(exc).__name__}: {exc}".splitlines()[0][:120]
    return None


def damaged_state_error(path: Path, reason: str, directory: Path) -> InputError:
    """The one-line error of a saved state file that cannot be read."""
    return InputError(f"{path} is damaged ({reason}); delete {directory} (its case then starts "
                      "again), or run without --resume into a new --out")


def _read(seg: Segment, path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The arrays of this rank's file, or None if there is none or it does not fit ``seg``.

    The second item says why a file that is there cannot be read (it is damaged), else None.
    """
    if not path.exists():
        return None, None
    try:
        with np.load(path) as npz:
            data = {key: npz[key] for key in npz.files}
    except _DAMAGE as exc:
        return None, f"{type(exc).__name__}: {exc}".splitlines()[0][:120]
    try:
        fits = (int(data["dofs"]) == seg.dofs
                and data["z"].size == seg.solver.z.getLocalSize()
                and sorted(seg.bodies) == list(data["bodies"]))
    except (KeyError, TypeError, ValueError):
        fits = False
    return (data if fits else None), None


def load_state(seg: Segment, directory: str | Path) -> bool:
    """Load a state written by :func:`save_state` into ``seg`` (collective).

    Returns False, the model unchanged, if there is none for this number of ranks or it does not
    fit this model (on any rank). A file of it that is there but damaged (truncated, overwritten)
    is an InputError on every rank that names the file.
    """
    path = Path(directory) / _rank_file(seg)
    data, damage = _read(seg, path)
    damaged = [(p, why) for p, why in seg.comm.allgather((str(path), damage)) if why]
    if damaged:
        raise damaged_state_error(Path(damaged[0][0]), damaged[0][1], Path(directory))
    if not seg.comm.allreduce(data is not None, op=MPI.LAND):
        return False
    assert data is not None
    seg.solver.z.getArray()[:] = data["z"]
    for name, modes, values in zip(data["bodies"], data["modes"], data["values"], strict=True):
        body = seg.bodies[str(name)]
        for k, (m, v) in enumerate(zip(modes, values, strict=True)):
            body.set_dof(k, str(m), float(v))
    seg.coupling.set_constraint_scale(data["alpha"])
    # dolfinx annotates the Constant.value setter with an array; it takes a scalar (np.copyto)
    seg.formulation.swelling.value = float(data["swelling"])  # type: ignore[assignment]
    followers = np.atleast_1d(data.get("followers", np.zeros(0)))
    if followers.size == len(seg.followers):
        for f, magnitude in zip(seg.followers, followers, strict=True):
            f.magnitude = float(magnitude)
    seg.neutral = {str(lv): np.asarray(R) for lv, R in
                   zip(data["neutral_levels"], data["neutral"], strict=True)}
    seg.coupling.refresh_constraints()
    seg.solver.restore()
    seg.solver.load_factor = float(data["load_factor"])
    return True


def save_mark_state(seg: Any, directory: str | Path,
                    extra: Mapping[str, Any] | None = None) -> None:
    """Write the state of ``seg`` (:func:`save_state`) to ``directory``.

    ``extra``: arrays of this rank that the continuation needs besides the model state (for
    example a measurement reference whose values are per rank), written beside it as
    ``extra_rank{r}of{n}.npz`` (write then rename). Collective on ``seg.comm``; on return every
    rank's files are complete, so a case record that points to ``directory`` may be written.
    """
    directory = Path(directory)
    seg.save_state(directory)
    if extra is not None:
        name = f"extra_rank{seg.comm.rank}of{seg.comm.size}.npz"
        arrays: dict[str, Any] = {k: np.asarray(v) for k, v in extra.items()}
        _write_npz(directory / name, arrays)
        seg.comm.barrier()


def load_mark_state(seg: Any, directory: str | Path,
                    extra: bool = False) -> dict[str, Any] | None:
    """Load a state written by :func:`save_mark_state` into ``seg`` (collective on ``seg.comm``).

    Returns the ``extra`` arrays of this rank (an empty dict when ``extra`` is False), or None,
    the model unchanged, when the state is missing, incomplete or does not fit this model (for
    example another number of ranks); an InputError on every rank when a file of it is damaged.
    """
    directory = Path(directory)
    arrays: dict[str, Any] = {}
    ok = directory.is_dir()
    damage: tuple[str, str] | None = None
    if ok and extra:
        path = directory / f"extra_rank{seg.comm.rank}of{seg.comm.size}.npz"
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in data.files}
        except FileNotFoundError:  # another number of ranks
            ok = False
        except _DAMAGE as exc:
            damage = (str(path), f"{type(exc).__name__}: {exc}".splitlines()[0][:120])
    damaged = [d for d in seg.comm.allgather(damage) if d is not None]
    if damaged:
        raise damaged_state_error(Path(damaged[0][0]), damaged[0][1], directory)
    if not seg.comm.allreduce(ok, op=MPI.LAND):
        return None
    if not seg.load_state(directory):
        return None
    return arrays
