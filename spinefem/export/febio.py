"""An FEBio 4 input file (``.feb``, ``febio_spec version="4.0"``) of one disc level at a disc stage.

The file holds the model spinefem solves for ``rom --segment LEVEL --stage disc`` (or
``annulus_only``), in the test frame (mm, N, MPa; x anterior, y left, z cranial), so that a user
with FEBio can solve the same load case and compare:

* the mesh: the level's hexahedra (hex8, nodes in FEBio's order), one part per cell tag of
  :mod:`spinefem.geometry.tags` (the nine annulus regions, the nucleus, the two bony endplates);
* materials per part (the mapping below), the annulus fibre directions of both families per
  element, and the sector coefficients a1, a2;
* the rigid coupling: the cranial and caudal interface nodes tied to two FEBio rigid bodies whose
  centres of mass are spinefem's body reference points (each rigid body is one small rigid hex
  around its reference point, since FEBio builds rigid bodies from elements); the caudal body is
  fixed, the cranial one loaded by a pure moment about the direction's axis, ramped linearly;
* output requests (rigid body position, rotation quaternion and reaction, nodal displacement)
  and a control section (static, one step, auto time stepper, full Newton, tolerances).

Material mapping (spinefem energy -> FEBio 4 material; docs/theory.md section 2):

=================  ===================================================  =====================
spinefem           FEBio 4                                              agreement
=================  ===================================================  =====================
annulus matrix     ``Mooney-Rivlin`` c1, c2 = 0 (``--matrix            exact for c2 = c3 = 0;
(Yeoh c1, c2, c3)  neo-hookean``, the default) or ``Yeoh`` c1, 2 c2,     ``yeoh``: the stress
                   3 c3 (``--matrix yeoh``), in an ``uncoupled solid    exact, the tangent not
                   mixture``
annulus fibres     two ``fiber-exp-pow-uncoupled``: ksi = a1,           exact energy; fibre
a1/(2 a2)[exp(a2   alpha = a2, beta = 2, fibre ``map`` per element       direction constant
(I-1)^2) - 1]                                                           per element
incompressibility  J = 1 by a pressure multiplier (Q1/P0)               penalty k/2 (J-1)^2 of
                                                                        the mixture (3-field
                                                                        hex8)
nucleus            ``Mooney-Rivlin`` c1 = C10, c2 = 0, k = 2/D1,        exact
                   ``pressure_model`` Abaqus: U = k/2 (J - 1)^2
bony endplates     ``Mooney-Rivlin`` c1 = mu/2, c2 = 0, k = kappa,      exact
                   ``pressure_model`` Abaqus
swelling pre-step  not exported: the load starts from the unswollen     compare with
                   reference                                            ``--swelling-dT 0``
=================  ===================================================  =====================

FEBio's fibre energy ksi/(alpha beta) [exp(alpha (I_n - 1)^beta) - 1] with beta = 2 is
spinefem's a1/(2 a2) [exp(a2 (I - 1)^2) - 1] for ksi = a1, alpha = a2; the uncoupled material uses
the isochoric invariant J^(-2/3) N.C.N, as spinefem does by default
(``materials.annulus.isochoric_fibres = true``; the full invariant is not exported), and both
switch the fibre off below I = 1. spinefem interpolates its nodal fibre field to each quadrature
point; the export gives each element the direction at its centre (normalised), which converges
to the same field under refinement.

The neo-Hookean matrix is the default because FEBio's ``Yeoh`` is not self-consistent
(FEBioMech/FEYeoh.cpp): its energy is sum c_i (I1b - 3)^i, as spinefem's, but its stress uses
dW/dI1b = sum c_i (I1b - 3)^(i - 1), without the factor i, and its tangent drops the factors
again, so it is the derivative of neither (Newton loses its quadratic rate). ``--matrix yeoh``
exports the model's own law by writing c_i as i c_i: FEBio's stress, which alone sets the
equilibrium, is then spinefem's (its printed strain energy is not, nor its tangent).

``spinefem_compare.toml``, written beside the .feb, is the configuration under which spinefem
solves the same model (c2 = c3 = 0 for the neo-Hookean matrix).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from mpi4py import MPI

import numpy as np

from spinefem.errors import InputError

__all__ = ["DISC_STAGES", "MATRIX_LAWS", "FebioModel", "export_febio", "feb_tree", "gather_model"]

#: Stages exported: the disc alone (no ligaments, no facets).
DISC_STAGES = ("annulus_only", "disc")
#: Annulus matrix laws of the export.
MATRIX_LAWS = ("neo-hookean", "yeoh")
#: Bulk modulus of an incompressible material in FEBio (its penalty), as a multiple of the
#: largest modulus of that material (c1 or a1; MPa / MPa).
BULK_RATIO = 1000.0
#: FEBio's volumetric energy of uncoupled materials: "Abaqus", U = k/2 (J - 1)^2, spinefem's
#: (FEBio's "default" is k/2 (ln J)^2).
VOLUMETRIC = "Abaqus"
#: Edge of the rigid hex that carries each rigid body (mm); it has no stiffness of its own.
RIGID_CUBE_MM = 1.0
#: dolfinx's hexahedron vertex order (lexicographic) to FEBio's hex8 order (counter-clockwise).
_HEX8 = np.array([0, 1, 3, 2, 4, 5, 7, 6])
#: FEBio's rigid rotation dofs about x, y, z.
_ROTATION_DOFS = ("Ru", "Rv", "Rw")
_RIGID_DOFS = ("Rx_dof", "Ry_dof", "Rz_dof", "Ru_dof", "Rv_dof", "Rw_dof")


@dataclasses.dataclass
class FebioModel:
    """One disc level gathered on rank 0, in the test frame (mm).

    nodes (n, 3); cells (m, 8) node indices in FEBio's hex8 order; cell_tags (m,) mesh tags;
    fibre_1, fibre_2 (m, 3) unit fibre directions at the cell centres (zero outside the annulus);
    interfaces: body -> sorted node indices tied to it; bodies: body -> reference point;
    fixed, loaded: body names.
    """

    level: str
    stage: str
    nodes: np.ndarray
    cells: np.ndarray
    cell_tags: np.ndarray
    fibre_1: np.ndarray
    fibre_2: np.ndarray
    interfaces: dict[str, np.ndarray]
    bodies: dict[str, np.ndarray]
    fixed: str
    loaded: str

    def parts(self) -> dict[str, np.ndarray]:
        """Part name (the region's lower-case name) -> cell indices, in tag order."""
        from spinefem.geometry.tags import decode

        out = {}
        for t in np.unique(self.cell_tags):
            _, region = decode(int(t))
            out[region.name.lower()] = np.flatnonzero(self.cell_tags == t)
        return out


def check_options(level: str, stage: str, direction: str, moment_Nm: float,
                  matrix: str) -> None:
    """Validate the export options (one-line InputError), before any collective work."""
    from spinefem.names import LEVELS, parse_directions, parse_stage

    if level not in LEVELS:
        raise InputError(f"--level {level!r} is not one of {', '.join(LEVELS)}")
    parse_stage(stage)
    if stage not in DISC_STAGES:
        raise InputError(f"--stage {stage}: only the disc stages ({', '.join(DISC_STAGES)}) are "
                         "exported to FEBio (no ligaments, no facets)")
    parse_directions([direction])
    if not np.isfinite(moment_Nm) or moment_Nm <= 0:
        raise InputError(f"--moment {moment_Nm:g} must be a positive moment in N*m")
    if matrix not in MATRIX_LAWS:
        raise InputError(f"--matrix {matrix!r} is not one of {', '.join(MATRIX_LAWS)}")


def check_fibres(config: Any) -> None:
    """InputError unless the annulus uses the isochoric fibre invariant (the one exported)."""
    if not config.materials.annulus.isochoric_fibres:
        raise InputError("materials.annulus.isochoric_fibres = false: the FEBio export maps only "
                         "the isochoric fibre invariant (FEBio's fiber-exp-pow-uncoupled); set "
                         "it to true")


# ------------------------------------------------------------------------------------------------
# the model on rank 0


def _cell_fibres(seg: Any, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit fibre directions of both families at the centres of ``cells`` (zero where none)."""
    import basix
    import dolfinx

    from spinefem.forms.mixed import jit_options

    mesh = seg.formulation.mesh
    midpoint = basix.geometry(mesh.basix_cell()).mean(axis=0, keepdims=True)
    out = []
    for fib in (seg.fibres.fibre_1, seg.fibres.fibre_2):
        expr = dolfinx.fem.Expression(fib, midpoint, jit_options=jit_options(kernel_flags=False))
        values = expr.eval(mesh, cells.astype(np.int32)).reshape(len(cells), 3)
        norm = np.linalg.norm(values, axis=1, keepdims=True)
        out.append(np.divide(values, norm, out=np.zeros_like(values), where=norm > 1e-12))
    return out[0], out[1]


def _local_part(seg: Any, level: str) -> dict[str, Any]:
    """The owned nodes and cells of ``level`` on this rank, global numbering (test frame)."""
    import dolfinx

    from spinefem.geometry.tags import ANNULUS, Surface, member_code, tag

    mesh = seg.formulation.mesh
    imap = mesh.geometry.index_map()
    n_local = imap.size_local + imap.num_ghosts
    glob = imap.local_to_global(np.arange(n_local, dtype=np.int32))
    n_owned_cells = mesh.topology.index_map(3).size_local
    tags = np.zeros(n_owned_cells, dtype=np.int64)
    ct = seg.mesh_data.cell_tags
    keep = ct.indices < n_owned_cells
    tags[ct.indices[keep]] = ct.values[keep]
    cells = np.flatnonzero(tags > 0).astype(np.int32)
    annulus = np.isin(member_code(tags[cells]), [int(r) for r in ANNULUS])
    f1, f2 = np.zeros((len(cells), 3)), np.zeros((len(cells), 3))
    f1[annulus], f2[annulus] = _cell_fibres(seg, cells[annulus])
    interfaces = {}
    mesh.topology.create_connectivity(2, 3)
    for member in (Surface.INTERFACE_CRANIAL, Surface.INTERFACE_CAUDAL):
        facets = seg.mesh_data.facet_tags.find(tag(level, member))
        nodes = dolfinx.mesh.entities_to_geometry(mesh, 2, facets.astype(np.int32))
        interfaces[member.name] = np.unique(glob[np.asarray(nodes).ravel()])
    return {
        "node_ids": glob[: imap.size_local],
        "x": np.asarray(mesh.geometry.x[: imap.size_local, :3]),
        "cells": glob[mesh.geometry.dofmaps[0][cells]],
        "tags": tags[cells],
        "fibre_1": f1, "fibre_2": f2,
        "interfaces": interfaces,
        "n_nodes": imap.size_global,
    }


def _febio_order(nodes: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Cells in FEBio's hex8 order with a positive Jacobian at the centre.

    Top and bottom faces are swapped where the dolfinx cell is left-handed.
    """
    hexes = cells[:, _HEX8]
    x = nodes[hexes]  # (m, 8, 3)
    d_xi = (x[:, [1, 2, 5, 6]] - x[:, [0, 3, 4, 7]]).sum(axis=1)
    d_eta = (x[:, [2, 3, 6, 7]] - x[:, [0, 1, 4, 5]]).sum(axis=1)
    d_zeta = (x[:, 4:] - x[:, :4]).sum(axis=1)
    det = np.einsum("ij,ij->i", d_xi, np.cross(d_eta, d_zeta))
    flip = det < 0
    hexes[flip] = hexes[flip][:, [4, 5, 6, 7, 0, 1, 2, 3]]
    return hexes


def gather_model(seg: Any, comm: MPI.Comm | None = None) -> FebioModel | None:
    """The disc of a one-level :class:`~spinefem.segment.Segment`, gathered on rank 0.

    Collective over ``comm`` (default the segment's); returns None on the other ranks. Nodes are
    numbered by their coordinates and cells by their nodes, so the model does not depend on the
    number of ranks.
    """
    from spinefem.geometry.tags import Surface
    from spinefem.segment import LEVEL_BODIES

    comm = seg.comm if comm is None else comm
    if len(seg.levels) != 1:
        raise InputError(f"segment {seg.segment}: the FEBio export takes one level")
    level = seg.levels[0]
    parts = comm.gather(_local_part(seg, level), root=0)
    if comm.rank != 0 or parts is None:
        return None
    n = parts[0]["n_nodes"]
    nodes = np.zeros((n, 3))
    for p in parts:
        nodes[p["node_ids"]] = p["x"]
    cells = np.concatenate([p["cells"] for p in parts]).astype(np.int64)
    # number the nodes by their coordinates (z, then y, then x) and the cells by their sorted
    # nodes, so that the file does not depend on the number of ranks
    used = np.unique(cells)
    used = used[np.lexsort(np.round(nodes[used], 9).T)]
    renumber = np.full(n, -1, dtype=np.int64)
    renumber[used] = np.arange(len(used))
    order = np.lexsort(np.sort(renumber[cells], axis=1).T[::-1])
    cells = cells[order]
    cranial, caudal = LEVEL_BODIES[level]
    ties = {cranial: Surface.INTERFACE_CRANIAL.name, caudal: Surface.INTERFACE_CAUDAL.name}
    return FebioModel(
        level=level, stage=seg.stage, nodes=nodes[used],
        cells=_febio_order(nodes[used], renumber[cells]),
        cell_tags=np.concatenate([p["tags"] for p in parts])[order],
        fibre_1=np.concatenate([p["fibre_1"] for p in parts])[order],
        fibre_2=np.concatenate([p["fibre_2"] for p in parts])[order],
        interfaces={b: np.unique(renumber[np.concatenate([p["interfaces"][m] for p in parts])])
                    for b, m in ties.items()},
        bodies={b: np.asarray(seg.bodies[b].reference_point, dtype=float) for b in ties},
        fixed=seg.fixed_body, loaded=seg.loaded_body)


# ------------------------------------------------------------------------------------------------
# the XML


def _num(value: float) -> str:
    return f"{float(value):.12g}"


def _vec(values: Any) -> str:
    return ",".join(_num(v) for v in values)


def _sub(parent: ET.Element, tag: str, text: Any = None, **attrib: str) -> ET.Element:
    element = ET.SubElement(parent, tag, attrib)
    if text is not None:
        element.text = text if isinstance(text, str) else _num(text)
    return element


def _control(root: ET.Element, steps: int) -> None:
    control = _sub(root, "Control")
    _sub(control, "analysis", "STATIC")
    _sub(control, "time_steps", str(steps))
    _sub(control, "step_size", 1.0 / steps)
    _sub(control, "plot_level", "PLOT_MAJOR_ITRS")
    solver = _sub(control, "solver", type="solid")
    _sub(solver, "symmetric_stiffness", "symmetric")
    _sub(solver, "max_refs", "25")
    _sub(solver, "dtol", 1e-4)
    _sub(solver, "etol", 1e-5)
    _sub(solver, "rtol", 0.0)
    _sub(solver, "lstol", 0.9)
    qn = _sub(solver, "qn_method", type="BFGS")
    _sub(qn, "max_ups", "0")  # full Newton, as spinefem
    stepper = _sub(control, "time_stepper", type="default")
    _sub(stepper, "max_retries", "10")
    _sub(stepper, "opt_iter", "10")
    _sub(stepper, "dtmin", 1e-4 / steps)
    _sub(stepper, "dtmax", 1.0 / steps)
    _sub(stepper, "aggressiveness", "0")
    _sub(stepper, "cutback", 0.5)


def _annulus_material(mat: ET.Element, part: str, config: Any, matrix: str,
                      bulk_MPa: float | None) -> None:
    from spinefem.forms.sectors import sector_from_name

    annulus = config.materials.annulus
    coeff = annulus.sectors[sector_from_name(part).value]
    k = bulk_MPa if bulk_MPa is not None else BULK_RATIO * max(annulus.c1, coeff.a1)
    _sub(mat, "density", 1.0)
    _sub(mat, "k", k)
    _sub(mat, "pressure_model", VOLUMETRIC)
    if matrix == "yeoh":
        ground = _sub(mat, "solid", type="Yeoh")
        ground.append(ET.Comment(
            f" spinefem: c1, c2, c3 = {_vec((annulus.c1, annulus.c2, annulus.c3))} MPa; FEBio's "
            "Yeoh stress takes dW/dI1 = sum c_i (I1 - 3)^(i - 1), so c_i is written as i c_i "
            "to give spinefem's stress "))
        for i, name in enumerate(("c1", "c2", "c3"), start=1):
            _sub(ground, name, i * getattr(annulus, name))
    else:
        ground = _sub(mat, "solid", type="Mooney-Rivlin")
        _sub(ground, "c1", annulus.c1)
        _sub(ground, "c2", 0.0)
    for family in ("fibre_1", "fibre_2"):
        fibre = _sub(mat, "solid", type="fiber-exp-pow-uncoupled")
        _sub(fibre, "ksi", coeff.a1)
        _sub(fibre, "alpha", coeff.a2)
        _sub(fibre, "beta", 2.0)
        direction = _sub(fibre, "fiber", type="map")
        _sub(direction, "map", f"{family}_{part}")


def _materials(root: ET.Element, model: FebioModel, config: Any, matrix: str,
               bulk_MPa: float | None) -> dict[str, int]:
    """The Material section; returns material name -> id."""
    from spinefem.geometry.tags import decode

    section = _sub(root, "Material")
    ids: dict[str, int] = {}

    def material(name: str, kind: str) -> ET.Element:
        ids[name] = len(ids) + 1
        return _sub(section, "material", id=str(ids[name]), name=name, type=kind)

    mats = config.materials
    for part, cells in model.parts().items():
        region = decode(int(model.cell_tags[cells[0]]))[1]
        if region.name.startswith("ANNULUS_"):
            _annulus_material(material(part, "uncoupled solid mixture"), part, config, matrix,
                              bulk_MPa)
        elif region.name == "NUCLEUS":
            nucleus = material(part, "Mooney-Rivlin")
            kappa = mats.nucleus.bulk_modulus
            for name, value in (("density", 1.0), ("c1", mats.nucleus.C10), ("c2", 0.0),
                                ("k", kappa if np.isfinite(kappa)
                                 else BULK_RATIO * mats.nucleus.C10),
                                ("pressure_model", VOLUMETRIC)):
                _sub(nucleus, name, value)
        elif "endplate" not in ids:
            endplate = material("endplate", "Mooney-Rivlin")
            ep = mats.endplate
            for name, value in (("density", 1.0), ("c1", ep.shear_modulus / 2), ("c2", 0.0),
                                ("k", ep.bulk_modulus), ("pressure_model", VOLUMETRIC)):
                _sub(endplate, name, value)
    for body, point in model.bodies.items():
        rigid = material(body, "rigid body")
        _sub(rigid, "density", 1.0)
        _sub(rigid, "center_of_mass", _vec(point))
    return ids


def _rigid_cube(centre: np.ndarray, first: int) -> tuple[np.ndarray, list[int]]:
    """Nodes and FEBio hex8 connectivity (1-based from ``first``) of a cube around ``centre``."""
    h = RIGID_CUBE_MM / 2
    corners = np.array([[-h, -h, -h], [h, -h, -h], [h, h, -h], [-h, h, -h],
                        [-h, -h, h], [h, -h, h], [h, h, h], [-h, h, h]])
    return centre + corners, list(range(first, first + 8))


def _mesh(root: ET.Element, model: FebioModel, mat_ids: dict[str, int]) -> dict[str, str]:
    """Mesh, MeshDomains and MeshData sections; returns body -> interface node set name."""
    mesh = _sub(root, "Mesh")
    nodes_el = _sub(mesh, "Nodes", name="disc")
    for i, x in enumerate(model.nodes, start=1):
        _sub(nodes_el, "node", _vec(x), id=str(i))
    n = len(model.nodes)
    cubes = {}
    rigid_nodes = _sub(mesh, "Nodes", name="rigid_bodies")
    for body, centre in model.bodies.items():
        points, conn = _rigid_cube(centre, n + 1)
        for i, x in zip(conn, points, strict=True):
            _sub(rigid_nodes, "node", _vec(x), id=str(i))
        cubes[body] = conn
        n += 8
    parts = model.parts()
    eid = 0
    for part, cells in parts.items():
        block = _sub(mesh, "Elements", type="hex8", name=part)
        for c in cells:
            eid += 1
            _sub(block, "elem", ",".join(str(int(v) + 1) for v in model.cells[c]), id=str(eid))
    for body, conn in cubes.items():
        eid += 1
        block = _sub(mesh, "Elements", type="hex8", name=f"{body}_rigid")
        _sub(block, "elem", ",".join(map(str, conn)), id=str(eid))
    sets = {}
    for body, nodes in model.interfaces.items():
        sets[body] = f"interface_{body}"
        _sub(mesh, "NodeSet", ",".join(str(int(v) + 1) for v in nodes), name=sets[body])

    domains = _sub(root, "MeshDomains")
    for part in parts:
        _sub(domains, "SolidDomain", name=part, mat=part if part in mat_ids else "endplate")
    for body in cubes:
        _sub(domains, "SolidDomain", name=f"{body}_rigid", mat=body)

    data = _sub(root, "MeshData")
    for part, cells in parts.items():
        if not part.startswith("annulus_"):
            continue
        for family, values in (("fibre_1", model.fibre_1), ("fibre_2", model.fibre_2)):
            block = _sub(data, "ElementData", name=f"{family}_{part}", elem_set=part,
                         data_type="vec3", format="ITEM")  # one value per element
            for lid, c in enumerate(cells, start=1):
                _sub(block, "e", _vec(values[c]), lid=str(lid))
    return sets


def _loads(root: ET.Element, model: FebioModel, sets: dict[str, str], direction: str,
           moment_Nm: float) -> None:
    from spinefem.names import primary_index

    boundary = _sub(root, "Boundary")
    for body, node_set in sets.items():
        tie = _sub(boundary, "bc", name=f"tie_{body}", node_set=node_set, type="rigid")
        _sub(tie, "rb", body)
    rigid = _sub(root, "Rigid")
    fix = _sub(rigid, "rigid_bc", name=f"fix_{model.fixed}", type="rigid_fixed")
    _sub(fix, "rb", model.fixed)
    for dof in _RIGID_DOFS:
        _sub(fix, dof, "1")
    axis, sign = primary_index(direction)
    load = _sub(rigid, "rigid_load", name=f"moment_{direction}", type="rigid_moment")
    _sub(load, "rb", model.loaded)
    _sub(load, "dof", _ROTATION_DOFS[axis])
    _sub(load, "value", sign * moment_Nm * 1000.0, lc="1")  # N*mm
    _sub(load, "relative", "0")
    data = _sub(root, "LoadData")
    ramp = _sub(data, "load_controller", id="1", name="ramp", type="loadcurve")
    _sub(ramp, "interpolate", "LINEAR")
    points = _sub(ramp, "points")
    _sub(points, "pt", "0,0")
    _sub(points, "pt", "1,1")


def _output(root: ET.Element, mat_ids: dict[str, int], model: FebioModel) -> None:
    output = _sub(root, "Output")
    plot = _sub(output, "plotfile", type="febio")
    for var in ("displacement", "stress", "relative volume"):
        _sub(plot, "var", type=var)
    log = _sub(output, "logfile")
    _sub(log, "rigid_body_data", ",".join(str(mat_ids[b]) for b in model.bodies),
         data="x;y;z;qx;qy;qz;qw;Fx;Fy;Fz;Mx;My;Mz", file="rigid_bodies.txt", delim=",")
    _sub(log, "node_data", data="ux;uy;uz", file="displacement.txt", delim=",")


def feb_tree(model: FebioModel, config: Any, direction: str, moment_Nm: float,
             matrix: str = "neo-hookean", bulk_MPa: float | None = None,
             steps: int = 20) -> ET.Element:
    """The FEBio 4 input (root element) of ``model``: a pure moment (N*m) about an axis."""
    check_fibres(config)
    root = ET.Element("febio_spec", version="4.0")
    _sub(root, "Module", type="solid")
    _control(root, steps)
    mat_ids = _materials(root, model, config, matrix, bulk_MPa)
    sets = _mesh(root, model, mat_ids)
    _loads(root, model, sets, direction, moment_Nm)
    _output(root, mat_ids, model)
    ET.indent(root, space=" ")
    return root


# ------------------------------------------------------------------------------------------------
# the comparison configuration and the command's entry


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if np.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml(table: dict[str, Any], prefix: str = "") -> list[str]:
    leaves = [f"{k} = {_toml_value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    lines = ([f"[{prefix}]"] if prefix and leaves else []) + leaves + ([""] if leaves else [])
    for k, v in table.items():
        if isinstance(v, dict):
            lines += _toml(v, f"{prefix}.{k}" if prefix else k)
    return lines


def compare_toml(config_path: str | None, matrix: str) -> str:
    """The configuration under which spinefem solves the exported model.

    The user's file (if any) with, for the neo-Hookean matrix, materials.annulus.c2 = c3 = 0.
    """
    import tomllib

    table: dict[str, Any] = {}
    if config_path is not None:
        with open(config_path, "rb") as fh:
            table = tomllib.load(fh)
    if matrix == "neo-hookean":
        annulus = table.setdefault("materials", {}).setdefault("annulus", {})
        annulus["c2"] = 0.0
        annulus["c3"] = 0.0
    what = ("the annulus matrix reduced to neo-Hookean (c2 = c3 = 0)" if matrix == "neo-hookean"
            else "the model as configured")
    head = ["# spinefem configuration of the model exported to FEBio (spinefem export febio):",
            f"# {'the --config file with ' if config_path else ''}{what}."]
    return "\n".join([*head, "", *_toml(table)])


def export_febio(config: Any, out: str | Path, level: str = "L4-L5", stage: str = "disc",
                 direction: str = "flexion", moment_Nm: float = 7.5,
                 matrix: str = "neo-hookean", bulk_MPa: float | None = None,
                 refine: int | None = None, force: bool = False,
                 config_path: str | None = None, comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """Write ``out/disc_<level>_<stage>_<direction>.feb`` and its companions (collective).

    Builds the level's :class:`~spinefem.segment.Segment` at ``stage`` on ``comm``, gathers the
    disc on rank 0 and writes there: the .feb, ``spinefem_compare.toml`` (the configuration of
    the same model for spinefem) and ``export.json`` (counts, the material mapping, the
    comparison command, provenance). Returns the path of the .feb.
    """
    from spinefem.io.outputs import (
        atomic_write_bytes,
        atomic_write_json,
        atomic_write_text,
        prepare_output_dir,
        provenance,
    )
    from spinefem.segment import Segment

    check_options(level, stage, direction, moment_Nm, matrix)
    if bulk_MPa is not None and not (np.isfinite(bulk_MPa) and bulk_MPa > 0):
        raise InputError(f"--bulk-MPa {bulk_MPa:g} must be a positive bulk modulus in MPa")
    check_fibres(config)
    path = prepare_output_dir(out, force=force, comm=comm)
    seg = Segment(config, segment=level, stage=stage, comm=comm, refine=refine)
    model = gather_model(seg, comm)
    feb = path / f"disc_{level}_{stage}_{direction}.feb"
    error = None
    if comm.rank == 0 and model is not None:
        try:
            tree = feb_tree(model, config, direction, moment_Nm, matrix, bulk_MPa)
            stamp = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
            text = ET.tostring(tree, encoding="unicode")
            head = ('<?xml version="1.0" encoding="ISO-8859-1"?>\n'
                    f"<!-- spinefem export febio: {level}, stage {stage}, {direction} to "
                    f"{moment_Nm:g} N*m, {matrix} annulus matrix; {stamp}. Test frame: x "
                    "anterior, y left, z cranial; mm, N, MPa. -->\n")
            atomic_write_bytes(feb, (head + text + "\n").encode("iso-8859-1"))
            atomic_write_text(path / "spinefem_compare.toml", compare_toml(config_path, matrix))
            atomic_write_json(path / "export.json", _report(model, feb, level, stage, direction,
                                                            moment_Nm, matrix)
                              | {"provenance": provenance(
                                  config, mesh={"cells": len(model.cells),
                                                "nodes": len(model.nodes)}, comm=comm)})
        except OSError as exc:
            error = f"--out {path}: cannot write the FEBio files ({exc.strerror})"
    error = comm.bcast(error, root=0)
    if error:
        raise InputError(error)
    return feb


def _report(model: FebioModel, feb: Path, level: str, stage: str, direction: str,
            moment_Nm: float, matrix: str) -> dict[str, Any]:
    from spinefem.names import primary_index

    parts = model.parts()
    axis, sign = primary_index(direction)
    return {
        "file": feb.name,
        "level": level, "stage": stage, "direction": direction, "moment_Nm": moment_Nm,
        "annulus_matrix": matrix,
        "nodes": len(model.nodes), "cells": len(model.cells),
        "cells_by_part": {p: len(c) for p, c in parts.items()},
        "fibre_directions": int(np.count_nonzero(np.linalg.norm(model.fibre_1, axis=1))),
        "rigid_bodies": {b: {"reference_point_mm": p.tolist(),
                             "interface_nodes": len(model.interfaces[b]),
                             "role": "fixed" if b == model.fixed else "loaded"}
                         for b, p in model.bodies.items()},
        "run": f"febio4 -i {feb.name}",
        "compare_with": (f"spinefem rom --segment {level} --stage {stage} --directions "
                         f"{direction} --moment-Nm {moment_Nm:g} --swelling-dT 0 "
                         "--config spinefem_compare.toml --out DIR"),
        "compare": "the rotation of the loaded rigid body at the end (FEBio: rigid_bodies.txt, "
                   "quaternion q = (qx, qy, qz), qw; rotation vector 2 atan2(|q|, qw) q / |q|, "
                   f"{'+' if sign > 0 else '-'}{'xyz'[axis]} component in degrees) against "
                   f"rotation_deg at {moment_Nm:g} N*m in spinefem's rom.csv",
    }
