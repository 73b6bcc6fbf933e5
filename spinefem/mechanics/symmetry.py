"""Left-right mirror symmetry of the segment: reflecting results and checking a built model.

Axes: x anterior, y left, z cranial. The mid-sagittal reflection is y -> -y, M = diag(1, -1, 1),
det M = -1. A polar vector (translation, force, point) maps as v -> M v = (vx, -vy, vz); an axial
vector (rotation vector, moment) as w -> det(M) M w = (-wx, wy, -wz). Under it left and right
swap: lateral_bending_left <-> lateral_bending_right, axial_rotation_left <->
axial_rotation_right; flexion and extension map onto themselves.

If the built model maps onto itself under M (mesh, cell tags, materials and fibre coefficients,
fibre directions, rigid-body reference points, ligament and facet attachments with their laws),
the solution of a load case is the reflection of the solution of the mirrored load case, so a
range-of-motion sweep can solve one side of each left/right pair and reflect it
(:func:`mirror_state`). :func:`model_is_mirror_symmetric` checks that on the built
:class:`~spinefem.segment.Segment` before any result is reflected.
"""

from __future__ import annotations

import logging
import re
from typing import Any

import numpy as np

from spinefem.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["MIRROR", "mirror_axial", "mirror_direction", "mirror_name", "mirror_polar",
           "mirror_state", "model_is_mirror_symmetric"]

#: The reflection y -> -y.
MIRROR = np.diag([1.0, -1.0, 1.0])

_SIDE = re.compile(r"(?<![a-z])(left|right)(?![a-z])", re.IGNORECASE)
_SWAP = {"left": "right", "right": "left", "LEFT": "RIGHT", "RIGHT": "LEFT",
         "Left": "Right", "Right": "Left"}


def mirror_name(name: str) -> str:
    """``name`` with every word ``left``/``right`` swapped (``_`` and spaces separate words)."""
    return _SIDE.sub(lambda m: _SWAP.get(m.group(0), m.group(0)), name)


def mirror_polar(v: Any) -> list[float]:
    """Reflection of a polar vector (translation, force): (vx, -vy, vz)."""
    return (MIRROR @ np.asarray(v, dtype=float)).tolist()


def mirror_axial(w: Any) -> list[float]:
    """Reflection of an axial vector (rotation vector, moment): det(M) M w = (-wx, wy, -wz)."""
    return (-(MIRROR @ np.asarray(w, dtype=float))).tolist()


def mirror_direction(direction: str) -> str:
    """The direction that ``direction`` becomes under the reflection (left <-> right)."""
    from spinefem.names import parse_directions

    (name,) = parse_directions([direction])
    mirrored = mirror_name(name)
    parse_directions([mirrored])  # every direction's mirror is a direction
    return mirrored


def mirror_state(state: dict[str, Any]) -> dict[str, Any]:
    """The reflection of a :meth:`spinefem.segment.State.to_dict` (a new dict).

    - axial: ``level_rotation_deg[level]`` (valid when every level frame commutes with M, which
      :func:`model_is_mirror_symmetric` checks), ``applied_moment_Nm``,
      ``bodies[*].rotation_deg``;
    - polar: ``applied_force_N``, ``bodies[*].translation_mm``;
    - renamed, values unchanged: ``step`` and the ``facets`` keys (left <-> right);
    - unchanged: ``idp_MPa`` (a scalar per level), ``ligaments`` (one entry per ligament, its
      fibre means and total force, which a permutation of its fibres leaves as they are; a
      ligament named with a side would be renamed), ``load``, ``load_factor``, ``iterations`` and
      any other key.
    """
    out = dict(state)
    if "step" in out:
        out["step"] = mirror_name(str(out["step"]))
    if "level_rotation_deg" in out:
        out["level_rotation_deg"] = {lv: mirror_axial(r)
                                     for lv, r in out["level_rotation_deg"].items()}
    if "applied_moment_Nm" in out:
        out["applied_moment_Nm"] = mirror_axial(out["applied_moment_Nm"])
    if "applied_force_N" in out:
        out["applied_force_N"] = mirror_polar(out["applied_force_N"])
    if "bodies" in out:
        bodies = {}
        for name, dofs in out["bodies"].items():
            b = dict(dofs)
            if "translation_mm" in b:
                b["translation_mm"] = mirror_polar(b["translation_mm"])
            if "rotation_deg" in b:
                b["rotation_deg"] = mirror_axial(b["rotation_deg"])
            bodies[name] = b
        out["bodies"] = bodies
    for group in ("facets", "ligaments"):
        if group in out:
            out[group] = {mirror_name(k): dict(v) if isinstance(v, dict) else v
                          for k, v in out[group].items()}
    return out


# ------------------------------------------------------------------------------------------------
# checking a built model


def _mirror_tag_table(tags: np.ndarray) -> dict[int, int]:
    """Mesh tag -> tag of the mirror region or surface (LEFT <-> RIGHT, others themselves)."""
    from spinefem.geometry import LEVELS, Region, Surface, decode, tag

    table = {}
    for t in np.unique(tags).tolist():
        try:
            level, member = decode(t)
        except ValueError:
            table[t] = t
            continue
        kind = Region if isinstance(member, Region) else Surface
        table[t] = tag(level, kind[mirror_name(member.name)]) if level in LEVELS else t
    return table


def _map_tags(tags: np.ndarray, table: dict[int, int]) -> np.ndarray:
    keys = np.array(sorted(table), dtype=np.int64)
    values = np.array([table[k] for k in keys.tolist()], dtype=np.int64)
    return values[np.searchsorted(keys, tags)]


def _matches(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of ``points`` to each mirrored point and the distance (mm)."""
    from scipy.spatial import cKDTree

    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    dist, index = cKDTree(points).query(points @ MIRROR, k=1)
    return index, dist


def _first_bad(points: np.ndarray, bad: np.ndarray) -> str:
    i = int(np.flatnonzero(bad)[0])
    return f"{int(bad.sum())} of {bad.size}, first at ({', '.join(f'{c:.6g}' for c in points[i])})"


def _gather(comm: Any, array: np.ndarray) -> np.ndarray | None:
    """Concatenation on rank 0 of the rows of ``array`` on every rank (None elsewhere)."""
    parts = comm.gather(np.ascontiguousarray(array), root=0)
    return np.concatenate(parts, axis=0) if comm.rank == 0 else None


def _owned_cells(seg: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoints (n, 3), cell tags (n,) and indices of the owned cells."""
    from dolfinx.mesh import compute_midpoints

    mesh = seg.formulation.mesh
    tdim = mesh.topology.dim
    n = mesh.topology.index_map(tdim).size_local
    cells = np.arange(n, dtype=np.int32)
    ct = seg.mesh_data.cell_tags
    tags = np.full(n, -1, dtype=np.int64)
    keep = ct.indices < n
    tags[ct.indices[keep]] = ct.values[keep]
    return compute_midpoints(mesh, tdim, cells), tags, cells


def _owned_facets(seg: Any) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints (n, 3) and tags (n,) of the owned tagged facets."""
    from dolfinx.mesh import compute_midpoints

    mesh = seg.formulation.mesh
    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, 0)
    n = mesh.topology.index_map(fdim).size_local
    ft = seg.mesh_data.facet_tags
    keep = ft.indices < n
    facets = ft.indices[keep].astype(np.int32)
    return compute_midpoints(mesh, fdim, facets), ft.values[keep].astype(np.int64)


def _owned_nodal(f: Any) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates (n, 3) and values (n, bs) of the owned dofs of a P1 function."""
    V = f.function_space
    n = V.dofmap.index_map.size_local
    bs = V.dofmap.index_map_bs
    return V.tabulate_dof_coordinates()[:n], f.x.array.reshape(-1, bs)[:n]


def _mesh_checks(seg: Any, tol: float) -> tuple[bool, str, float]:
    """(a) nodes, (b) cells and their tags, tagged facets, fibre field and coefficients.

    Collective; the verdict is computed on rank 0 and broadcast.
    """
    comm = seg.comm
    mesh = seg.formulation.mesh
    x = mesh.geometry.x[:mesh.geometry.index_map().size_local]
    nodes = _gather(comm, x)
    mid, tags, cells = _owned_cells(seg)
    cell_mid, cell_tags = _gather(comm, mid), _gather(comm, tags)
    fmid, ftags = _owned_facets(seg)
    facet_mid, facet_tags = _gather(comm, fmid), _gather(comm, ftags)
    sectors = getattr(seg.formulation, "sectors", None)
    coeff = None
    if sectors is not None:
        d = sectors.a1.function_space.dofmap.list[cells, 0]
        coeff = _gather(comm, np.column_stack([sectors.a1.x.array[d], sectors.a2.x.array[d]]))
    fib = seg.fibres
    xyz, f1 = _owned_nodal(fib.fibre_1)
    _, f2 = _owned_nodal(fib.fibre_2)
    _, alpha = _owned_nodal(fib.alpha)
    fx, ff1, ff2, falpha = (_gather(comm, a) for a in (xyz, f1, f2, alpha))
    verdict = None
    if comm.rank == 0:
        verdict = _mesh_verdict(seg, tol, nodes, cell_mid, cell_tags, facet_mid, facet_tags,
                                coeff, fx, ff1, ff2, falpha)
    return comm.bcast(verdict, root=0)


def _mesh_verdict(seg, tol, nodes, cell_mid, cell_tags, facet_mid, facet_tags, coeff,
                  fx, f1, f2, alpha) -> tuple[bool, str, float]:
    lo, hi = nodes.min(axis=0), nodes.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    atol = tol * size
    # (a) nodes
    _, dist = _matches(nodes, atol)
    bad = dist > atol
    if bad.any():
        return False, f"mesh nodes without a mirror node: {_first_bad(nodes, bad)}", size
    # (b) cells: the mirror of a cell midpoint is a cell midpoint carrying the mirror tag
    index, dist = _matches(cell_mid, atol)
    bad = dist > atol
    if bad.any():
        return False, f"cells without a mirror cell: {_first_bad(cell_mid, bad)}", size
    table = _mirror_tag_table(cell_tags)
    bad = cell_tags[index] != _map_tags(cell_tags, table)
    if bad.any():
        return False, f"cells whose mirror cell has not the mirror tag: " \
                      f"{_first_bad(cell_mid, bad)}", size
    materials = seg.formulation.materials
    for t, m in table.items():
        if materials.get(t) != materials.get(m):
            return False, f"cell tags {t} and {m} (mirror) have different materials", size
    # fibre coefficients a1, a2 equal on mirror cells; both families use the one pair (a1, a2)
    # of their cell (spinefem.forms.materials.Annulus.fibre_energy), so swapping the families
    # under the reflection changes no material parameter
    if coeff is not None:
        bad = np.any(np.abs(coeff[index] - coeff) > tol * (1.0 + np.abs(coeff)), axis=1)
        if bad.any():
            return False, f"annulus fibre coefficients (a1, a2) differ on mirror cells: " \
                          f"{_first_bad(cell_mid, bad)}", size
    # tagged facets (ties to the vertebrae, fibre boundary surfaces)
    index, dist = _matches(facet_mid, atol)
    bad = dist > atol
    if bad.any():
        return False, f"tagged facets without a mirror facet: {_first_bad(facet_mid, bad)}", size
    bad = facet_tags[index] != _map_tags(facet_tags, _mirror_tag_table(facet_tags))
    if bad.any():
        return False, f"tagged facets whose mirror facet has not the mirror tag: " \
                      f"{_first_bad(facet_mid, bad)}", size
    # (d) fibres: the angle is even, and the reflection of a family is +-one of the two families
    # at the mirror node (it swaps them: M f1 = -f2' for fibres at +-alpha)
    index, dist = _matches(fx, atol)
    bad = dist > atol
    if bad.any():
        return False, f"fibre-field nodes without a mirror node: {_first_bad(fx, bad)}", size
    ftol = max(tol, 1e-9) * 1e3  # the fibres come out of a linear solve
    bad = np.abs(alpha[index, 0] - alpha[:, 0]) > ftol * (1.0 + np.abs(alpha[:, 0]))
    if bad.any():
        return False, f"fibre angle differs at mirror nodes: {_first_bad(fx, bad)}", size
    for name, f in (("fibre_1", f1), ("fibre_2", f2)):
        g = f @ MIRROR
        err = np.min(np.stack([np.linalg.norm(g - s * h[index], axis=1)
                               for h in (f1, f2) for s in (1.0, -1.0)]), axis=0)
        bad = err > ftol
        if bad.any():
            return False, f"{name}: the mirror of the fibre is neither family at the mirror " \
                          f"node: {_first_bad(fx, bad)}", size
    return True, "", size


def _same_law(a: Any, b: Any) -> bool:
    if a is b:
        return True
    try:
        return type(a) is type(b) and bool(a == b)
    except (TypeError, ValueError):  # array-valued fields
        return repr(a) == repr(b)


def _close(a: Any, b: Any, atol: float) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= atol))


def _same_rows(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    """Whether the rows of ``b`` are a permutation of the rows of ``a`` (to ``atol``)."""
    from scipy.spatial import cKDTree

    if a.shape != b.shape:
        return False
    if a.shape[0] == 0:
        return True
    dist, index = cKDTree(a).query(b, k=1)
    return bool(np.all(dist <= atol)) and np.unique(index).size == index.size


def _discrete_checks(seg: Any, atol: float) -> tuple[bool, str]:
    """(c) bodies, level frames, ligaments and facet springs (the same on every rank)."""
    for checks in (_frame_failure, _ligament_failure, _facet_failure):
        reason = checks(seg, atol)
        if reason:
            return False, reason
    return True, ""


def _frame_failure(seg: Any, atol: float) -> str:
    """Why the bodies' reference points or the level frames are not symmetric ('' if they are)."""
    for name, body in seg.bodies.items():
        p = np.asarray(body.reference_point, dtype=float)
        if abs(p[1]) > atol:
            return f"body {name}: reference point y = {p[1]:.6g} mm is off the mid-sagittal plane"
    for lv, R in seg.level_rotation.items():
        if not _close(MIRROR @ R @ MIRROR, R, 1e-9):
            return f"level {lv}: its frame does not commute with the reflection"
    return ""


def _ligament_failure(seg: Any, atol: float) -> str:
    """Why a ligament does not map onto its mirror ligament ('' if every one does)."""
    ligaments = {(e.level, e.name): e for e in seg.ligaments}
    for (lv, name), e in ligaments.items():
        m = ligaments.get((lv, mirror_name(name)))
        if m is None:
            return f"ligament {lv} {name}: no mirror ligament {mirror_name(name)}"
        if (m.body_a, m.body_b) != (e.body_a, e.body_b) or not _same_law(m.law, e.law):
            return f"ligament {lv} {name}: bodies or law differ from its mirror {m.name}"
        if not (_close(e.reference_a @ MIRROR, m.reference_a, atol)
                and _close(e.reference_b @ MIRROR, m.reference_b, atol)):
            return f"ligament {lv} {name}: reference points do not mirror"
        pairs = np.hstack([e.insertion_a @ MIRROR, e.insertion_b @ MIRROR])
        if not _same_rows(np.hstack([m.insertion_a, m.insertion_b]), pairs, atol):
            return f"ligament {lv} {name}: the mirrored insertions are not those of {m.name}"
    return ""


def _facet_failure(seg: Any, atol: float) -> str:
    """Why a facet spring does not map onto its mirror spring ('' if every one does)."""
    springs = {(s.level, s.name): s for j in seg.facet_joints for s in j.springs}
    for (lv, name), s in springs.items():
        m = springs.get((lv, mirror_name(name)))
        if m is None:
            return f"facet spring {lv} {name}: no mirror spring {mirror_name(name)}"
        if (m.caudal, m.cranial) != (s.caudal, s.cranial):
            return f"facet spring {lv} {name}: bodies differ from its mirror {m.name}"
        if not _same_law(m.law, s.law):
            return (f"facet spring {lv} {name}: law {s.law} differs from that of {m.name} "
                    f"({m.law})")
        for attr in ("point_caudal", "point_cranial", "normal", "reference_caudal",
                     "reference_cranial"):
            tol = 1e-9 if attr == "normal" else atol
            if not _close(getattr(s, attr) @ MIRROR, getattr(m, attr), tol):
                return f"facet spring {lv} {name}: {attr} does not mirror onto that of {m.name}"
    return ""


def model_is_mirror_symmetric(seg: Any, tol: float = 1e-9) -> tuple[bool, str]:
    """Whether the built ``seg`` maps onto itself under y -> -y (test frame); collective.

    ``tol`` is relative to the model size (the diagonal of the mesh's bounding box). Checked:
    (a) the mesh nodes map onto nodes; (b) every cell midpoint maps onto a cell midpoint with
    the mirror tag (annulus LEFT <-> RIGHT sectors, the rest themselves), mirror tags have equal
    materials and equal fibre coefficients a1, a2, and tagged facets map onto facets with the
    mirror tag; (c) the rigid-body reference points lie on y = 0, the level frames commute with
    M, and every ligament and facet spring maps onto the attachments (and normals) of its mirror
    element (name with left/right swapped) with an equal law; (d) the fibre angle is even and
    each fibre family reflects onto +-one of the families at the mirror node (the two families
    share a1, a2, so their swap is harmless). Fibre directions come from a linear solve and are
    compared to 1e3 tol. Returns ``(True, "")`` or ``(False, reason)`` for the first failure.
    """
    if not 0 < tol < 1:
        raise InputError(f"tol = {tol:g} is out of range (0, 1)")
    ok, reason, size = _mesh_checks(seg, tol)
    if ok:
        ok, reason = _discrete_checks(seg, tol * size)
    if seg.comm.rank == 0:
        log.info("mirror symmetry of %s %s: %s", seg.segment, seg.stage,
                 "yes" if ok else f"no ({reason})")
    return ok, reason
