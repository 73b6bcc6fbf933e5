"""The FEBio 4 export of a disc stage, read back with xml.etree and held against the model.

The counts (nodes, cells per part, fibre directions, interface nodes) come from the level's own
dolfinx mesh (built here independently of the export) and its configuration. Runs serially and
under ``mpirun -n 2`` (the model is gathered to rank 0 and written there; every rank reads it).
"""

from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from mpi4py import MPI

import dolfinx
import numpy as np
import pytest

import spinefem.geometry.tags as T
from spinefem.cli import main
from spinefem.config import load_config
from spinefem.errors import InputError
from spinefem.export.febio import export_febio
from spinefem.geometry.builder import build_segment

COARSE = str(Path(__file__).parents[1] / "data" / "coarse.toml")
LEVEL = "L4-L5"
SECTIONS = ["Module", "Control", "Material", "Mesh", "MeshDomains", "MeshData", "Boundary",
            "Rigid", "LoadData", "Output"]


def _shared_dir() -> Path:
    comm = MPI.COMM_WORLD
    return Path(comm.bcast(tempfile.mkdtemp(prefix="spinefem-febio-") if comm.rank == 0
                           else None, root=0))


@pytest.fixture(scope="module")
def config():
    return load_config(COARSE)


@pytest.fixture(scope="module")
def exported(config):
    """The default export (disc, flexion, 7.5 N*m, neo-Hookean matrix) and its directory."""
    out = _shared_dir() / "febio"
    feb = export_febio(config, out, level=LEVEL, stage="disc", direction="flexion",
                       moment_Nm=7.5, config_path=COARSE)
    MPI.COMM_WORLD.barrier()
    yield feb, ET.parse(feb).getroot()
    MPI.COMM_WORLD.barrier()
    if MPI.COMM_WORLD.rank == 0:
        shutil.rmtree(out.parent, ignore_errors=True)


@pytest.fixture(scope="module")
def mesh_counts(config):
    """Global counts of the level's dolfinx mesh: vertices, cells per tag, interface vertices."""
    comm = MPI.COMM_WORLD
    seg = build_segment(config.anatomy, refine=config.mesh.refine, comm=comm, levels=(LEVEL,),
                        divisions=config.mesh.divisions)
    mesh = seg.mesh
    n_owned = mesh.topology.index_map(3).size_local
    ct = seg.cell_tags
    owned = ct.indices < n_owned
    cells = {int(t): comm.allreduce(int(np.count_nonzero(ct.values[owned] == t)))
             for t in np.unique(np.concatenate(comm.allgather(np.unique(ct.values))))}
    imap = mesh.geometry.index_map()
    glob = imap.local_to_global(np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32))
    mesh.topology.create_connectivity(2, 3)
    interface = {}
    for member in (T.Surface.INTERFACE_CRANIAL, T.Surface.INTERFACE_CAUDAL):
        facets = seg.facet_tags.find(T.tag(LEVEL, member)).astype(np.int32)
        nodes = glob[np.asarray(dolfinx.mesh.entities_to_geometry(mesh, 2, facets)).ravel()]
        interface[member] = len(np.unique(np.concatenate(comm.allgather(np.unique(nodes)))))
    return {"vertices": mesh.topology.index_map(0).size_global, "cells": cells,
            "interface": interface}


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",")]


def _floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split(",")])


def _parts(root):
    return {e.get("name"): e for e in root.find("Mesh").findall("Elements")}


def test_spec_version_and_sections(exported):
    _, root = exported
    assert root.tag == "febio_spec" and root.get("version") == "4.0"
    assert [child.tag for child in root] == SECTIONS
    assert root.find("Module").get("type") == "solid"
    control = root.find("Control")
    assert control.findtext("analysis") == "STATIC"
    steps, size = int(control.findtext("time_steps")), float(control.findtext("step_size"))
    assert steps * size == pytest.approx(1.0)
    assert control.find("time_stepper").get("type") == "default"
    for tol in ("dtol", "etol"):
        assert 0 < float(control.find("solver").findtext(tol)) <= 1e-3


def test_nodes_and_cells_match_the_dolfinx_mesh(exported, mesh_counts):
    _, root = exported
    nodes = {e.get("name"): e.findall("node") for e in root.find("Mesh").findall("Nodes")}
    assert len(nodes["disc"]) == mesh_counts["vertices"]
    assert len(nodes["rigid_bodies"]) == 16  # one rigid hex per vertebra
    ids = [int(n.get("id")) for block in nodes.values() for n in block]
    assert ids == list(range(1, len(ids) + 1))
    parts = _parts(root)
    expected = {T.decode(t)[1].name.lower(): n for t, n in mesh_counts["cells"].items()}
    assert {p: len(e.findall("elem")) for p, e in parts.items()
            if not p.endswith("_rigid")} == expected
    assert set(expected) == {r.name.lower() for r in T.Region}  # sectors, nucleus, endplates
    domains = {d.get("name"): d.get("mat") for d in root.find("MeshDomains")}
    assert set(domains) == set(parts)
    materials = {m.get("name"): m.get("type") for m in root.find("Material")}
    assert set(domains.values()) <= set(materials)


def test_elements_are_positive_hex8(exported):
    _, root = exported
    x = np.array([_floats(n.text) for block in root.find("Mesh").findall("Nodes")
                  for n in block.findall("node")])
    for part in _parts(root).values():
        assert part.get("type") == "hex8"
        conn = np.array([_ints(e.text) for e in part.findall("elem")]) - 1
        assert conn.min() >= 0 and conn.max() < len(x)
        h = x[conn]  # FEBio order: bottom face counter-clockwise, then top
        d_xi = (h[:, [1, 2, 5, 6]] - h[:, [0, 3, 4, 7]]).sum(axis=1)
        d_eta = (h[:, [2, 3, 6, 7]] - h[:, [0, 1, 4, 5]]).sum(axis=1)
        d_zeta = (h[:, 4:] - h[:, :4]).sum(axis=1)
        assert np.all(np.einsum("ij,ij->i", d_xi, np.cross(d_eta, d_zeta)) > 0)


def test_fibre_directions_per_annulus_element(exported, mesh_counts, config):
    _, root = exported
    maps = {e.get("name"): e for e in root.find("MeshData").findall("ElementData")}
    annulus = [r.name.lower() for r in T.ANNULUS]
    assert set(maps) == {f"{f}_{p}" for f in ("fibre_1", "fibre_2") for p in annulus}
    lo, hi = config.materials.alpha_outer_deg, config.materials.alpha_inner_deg
    total = 0
    for part in annulus:
        n = mesh_counts["cells"][T.tag(LEVEL, T.Region[part.upper()])]
        f = {}
        for family in ("fibre_1", "fibre_2"):
            block = maps[f"{family}_{part}"]
            assert block.get("elem_set") == part and block.get("data_type") == "vec3"
            assert block.get("format") == "ITEM"
            assert [int(e.get("lid")) for e in block] == list(range(1, n + 1))
            f[family] = np.array([_floats(e.text) for e in block])
        total += len(f["fibre_1"])
        for v in f.values():
            np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-9)
        # the families lie at +-alpha from the transverse plane (z is the disc axis), with
        # alpha between the outer and inner angles, symmetric about the circumferential line
        alpha_1 = np.degrees(np.arcsin(f["fibre_1"][:, 2]))
        alpha_2 = np.degrees(np.arcsin(-f["fibre_2"][:, 2]))
        assert np.all((alpha_1 > lo - 0.5) & (alpha_1 < hi + 0.5))
        np.testing.assert_allclose(alpha_1, alpha_2, atol=1e-6)
        # ... in one circumferential-axial plane: equal transverse components
        np.testing.assert_allclose(f["fibre_1"][:, :2], f["fibre_2"][:, :2], atol=1e-9)
    assert total == sum(n for t, n in mesh_counts["cells"].items()
                        if T.decode(t)[1] in T.ANNULUS)


def test_materials_carry_the_configuration(exported, config):
    _, root = exported
    mats = {m.get("name"): m for m in root.find("Material")}
    annulus = config.materials.annulus
    for region in T.ANNULUS:
        mat = mats[region.name.lower()]
        assert mat.get("type") == "uncoupled solid mixture"
        ground, *fibres = mat.findall("solid")
        assert ground.get("type") == "Mooney-Rivlin"
        assert float(ground.findtext("c1")) == pytest.approx(annulus.c1)
        assert float(ground.findtext("c2")) == 0.0
        coeff = annulus.sectors[T.SECTOR_KEYS[T.sector_of(region)]]
        assert [f.get("type") for f in fibres] == ["fiber-exp-pow-uncoupled"] * 2
        for family, f in zip(("fibre_1", "fibre_2"), fibres, strict=True):
            assert float(f.findtext("ksi")) == pytest.approx(coeff.a1)
            assert float(f.findtext("alpha")) == pytest.approx(coeff.a2)
            assert float(f.findtext("beta")) == 2.0
            assert f.find("fiber").get("type") == "map"
            assert f.find("fiber").findtext("map") == f"{family}_{region.name.lower()}"
    nucleus = mats["nucleus"]
    assert float(nucleus.findtext("c1")) == pytest.approx(config.materials.nucleus.C10)
    assert float(nucleus.findtext("k")) == pytest.approx(config.materials.nucleus.bulk_modulus)
    endplate = mats["endplate"]
    assert float(endplate.findtext("k")) == pytest.approx(config.materials.endplate.bulk_modulus)
    assert float(endplate.findtext("c1")) == pytest.approx(
        config.materials.endplate.shear_modulus / 2)
    # FEBio's "Abaqus" volumetric energy k/2 (J - 1)^2 is spinefem's
    for name in ("nucleus", "endplate", "annulus_lateral_left"):
        assert mats[name].findtext("pressure_model") == "Abaqus"


def test_rigid_coupling_and_moment(exported, mesh_counts):
    _, root = exported
    mats = {m.get("name"): m for m in root.find("Material")}
    assert mats["L4"].get("type") == mats["L5"].get("type") == "rigid body"
    sets = {s.get("name"): _ints(s.text) for s in root.find("Mesh").findall("NodeSet")}
    ties = {bc.findtext("rb"): bc.get("node_set") for bc in root.find("Boundary")}
    assert len(sets[ties["L4"]]) == mesh_counts["interface"][T.Surface.INTERFACE_CRANIAL]
    assert len(sets[ties["L5"]]) == mesh_counts["interface"][T.Surface.INTERFACE_CAUDAL]
    assert not set(sets[ties["L4"]]) & set(sets[ties["L5"]])
    x = np.array([_floats(n.text) for n in root.find("Mesh").find("Nodes")])
    # the cranial interface lies above the caudal one, and each centre of mass between them
    assert x[np.array(sets[ties["L4"]]) - 1, 2].min() > x[np.array(sets[ties["L5"]]) - 1, 2].max()
    assert _floats(mats["L4"].findtext("center_of_mass"))[2] > x[:, 2].max()
    rigid = root.find("Rigid")
    fixed = rigid.find("rigid_bc")
    assert fixed.get("type") == "rigid_fixed" and fixed.findtext("rb") == "L5"
    assert all(fixed.findtext(d) == "1" for d in ("Rx_dof", "Ry_dof", "Rz_dof", "Ru_dof",
                                                   "Rv_dof", "Rw_dof"))
    load = rigid.find("rigid_load")
    assert load.get("type") == "rigid_moment" and load.findtext("rb") == "L4"
    assert load.findtext("dof") == "Rv"  # flexion: +y
    assert float(load.findtext("value")) == pytest.approx(7500.0)  # N*mm
    curve = root.find("LoadData").find("load_controller")
    assert curve.get("id") == load.find("value").get("lc")
    assert [p.text for p in curve.find("points")] == ["0,0", "1,1"]
    log = root.find("Output").find("logfile")
    assert {"qx", "qy", "qz", "qw"} <= set(log.find("rigid_body_data").get("data").split(";"))
    assert log.find("node_data").get("data") == "ux;uy;uz"


def test_companions_and_guarded_output(exported, config):
    feb, _ = exported
    compare = load_config(feb.parent / "spinefem_compare.toml")
    assert compare.materials.annulus.c2 == 0.0 and compare.materials.annulus.c3 == 0.0
    assert compare.materials.annulus.c1 == config.materials.annulus.c1
    assert compare.mesh.divisions == config.mesh.divisions
    with pytest.raises(InputError, match="already holds results"):
        export_febio(config, feb.parent, level=LEVEL)


def test_yeoh_matrix_and_extension(config):
    out = _shared_dir()
    try:
        feb = export_febio(config, out / "yeoh", level=LEVEL, direction="extension",
                           moment_Nm=5.0, matrix="yeoh", config_path=COARSE)
        MPI.COMM_WORLD.barrier()
        root = ET.parse(feb).getroot()
        ground = root.find("Material").find("material[@name='annulus_posterior']/solid")
        assert ground.get("type") == "Yeoh"
        # FEBio's Yeoh stress is 2 B sum c_i (I1 - 3)^(i - 1) (no factor i): c_i is written as
        # i c_i, so that it is spinefem's dW/dI1 = c1 + 2 c2 x + 3 c3 x^2
        for i, name in enumerate(("c1", "c2", "c3"), start=1):
            assert float(ground.findtext(name)) == pytest.approx(
                i * getattr(config.materials.annulus, name))
        load = root.find("Rigid").find("rigid_load")
        assert load.findtext("dof") == "Rv" and float(load.findtext("value")) == -5000.0
        assert load_config(feb.parent / "spinefem_compare.toml").materials.annulus.c3 == \
            config.materials.annulus.c3
    finally:
        MPI.COMM_WORLD.barrier()
        if MPI.COMM_WORLD.rank == 0:
            shutil.rmtree(out, ignore_errors=True)


@pytest.mark.parametrize("args, message", [
    (["--stage", "ALL"], "only the disc stages"),
    (["--moment", "-1"], "positive moment"),
    (["--stage", "nope"], "stage"),
])
def test_bad_input_is_one_line_exit_2(args, message, capsys):
    out = _shared_dir()
    try:
        with pytest.raises(SystemExit) as exc:
            main(["export", "febio", "--out", str(out / "x"), "--config", COARSE, *args])
        assert exc.value.code == 2
        if MPI.COMM_WORLD.rank == 0:
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and message in err[0]
        assert not (out / "x").exists()
    finally:
        MPI.COMM_WORLD.barrier()
        if MPI.COMM_WORLD.rank == 0:
            shutil.rmtree(out, ignore_errors=True)


def test_l5_s1_annulus_only(config):
    """The other level and the disc stage without nucleus: S1 fixed, L5 loaded, no nucleus."""
    out = _shared_dir()
    try:
        feb = export_febio(config, out / "l5s1", level="L5-S1", stage="annulus_only",
                           direction="axial_rotation_right", moment_Nm=2.0)
        MPI.COMM_WORLD.barrier()
        root = ET.parse(feb).getroot()
        parts = _parts(root)
        assert "nucleus" not in parts and "annulus_posterior" in parts
        assert root.find("Rigid").find("rigid_bc").findtext("rb") == "S1"
        load = root.find("Rigid").find("rigid_load")
        assert load.findtext("rb") == "L5" and load.findtext("dof") == "Rw"
        assert float(load.findtext("value")) == -2000.0
        assert {bc.findtext("rb") for bc in root.find("Boundary")} == {"L5", "S1"}
    finally:
        MPI.COMM_WORLD.barrier()
        if MPI.COMM_WORLD.rank == 0:
            shutil.rmtree(out, ignore_errors=True)
