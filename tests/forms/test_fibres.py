"""Fibre field on small gmsh hexahedral rings (built in conftest) and sector coefficient fields."""

from __future__ import annotations

import math

from mpi4py import MPI

import numpy as np
import pytest
from conftest import halves, hex_cube

from spinefem.errors import InputError
from spinefem.forms import Annulus, AnnulusSectors, Nucleus
from spinefem.forms.fibres import compute_fibres, save_fibres
from spinefem.forms.mixed import MixedFormulation
from spinefem.forms.sectors import Sector, sector_fields, sector_from_name


def nodal(field):
    x = field.fibre_1.function_space.tabulate_dof_coordinates()
    vec = {name: getattr(field, name).x.array.reshape(-1, 3)
           for name in ("circumferential", "fibre_1", "fibre_2")}
    s = field.s.x.array
    alpha = field.alpha.x.array
    assert len(s) == len(x) == len(alpha)  # P1 scalar and vector spaces share their nodes
    return x, s, alpha, vec


def gmax(comm, values):
    return comm.allreduce(float(np.max(values, initial=0.0)), op=MPI.MAX)


def test_circular_ring_fibres(circular_ring):
    # Ring 10 < r < 20: Laplace with s(10) = 1, s(20) = 0 has s = ln(20/r) / ln 2 (top and
    # bottom are natural boundaries). Fibres: unit, at +-alpha(s) from the transverse plane,
    # alpha = 25 deg on r = 20 and 46 deg on r = 10, in the plane of e_theta and e_z.
    data = circular_ring
    comm = data.mesh.comm
    field = compute_fibres(data.mesh, data.facet_tags, inner_tags=[1], outer_tags=[2])
    x, s, alpha, vec = nodal(field)
    r = np.hypot(x[:, 0], x[:, 1])
    assert gmax(comm, np.abs(s - np.log(20 / r) / math.log(2))) < 1e-2
    outer, inner = np.isclose(r, 20.0), np.isclose(r, 10.0)
    assert comm.allreduce(int(outer.sum()), op=MPI.SUM) > 0
    assert comm.allreduce(int(inner.sum()), op=MPI.SUM) > 0
    for name, v in vec.items():
        assert gmax(comm, np.abs(np.linalg.norm(v, axis=1) - 1)) < 1e-12, name
    for f, sign in ((vec["fibre_1"], 1), (vec["fibre_2"], -1)):
        angle = np.degrees(np.arcsin(sign * f[:, 2]))  # angle from the transverse plane
        assert gmax(comm, np.abs(angle[outer] - 25.0)) < 1.0
        assert gmax(comm, np.abs(angle[inner] - 46.0)) < 1.0
        assert gmax(comm, np.abs(angle - alpha)) < 1e-10
        e_r = np.c_[x[:, 0], x[:, 1], 0 * r] / r[:, None]
        assert gmax(comm, np.abs(np.sum(f * e_r, axis=1))) < 1e-2  # no radial component
    assert gmax(comm, np.abs(alpha[outer] - 25.0)) < 1e-10
    assert gmax(comm, np.abs(alpha[inner] - 46.0)) < 1e-10
    e_theta = np.c_[-x[:, 1], x[:, 0], 0 * r] / r[:, None]
    # circumferential = axis x (-grad s) = e_z x e_r = e_theta
    assert gmax(comm, np.abs(np.sum(vec["circumferential"] * e_theta, axis=1) - 1)) < 1e-4


def test_circumferential_is_tangent_to_an_elliptic_outer_surface(elliptic_ring):
    # Outer surface (x/24)^2 + (y/16)^2 = 1 with normal n ~ (x/24^2, y/16^2, 0): s = 0 there, so
    # grad s is normal to it and c = z x (-grad s) is tangent to it, up to discretisation.
    data = elliptic_ring
    comm = data.mesh.comm
    field = compute_fibres(data.mesh, data.facet_tags, inner_tags=[1], outer_tags=[2])
    x, s, alpha, vec = nodal(field)
    outer = np.isclose((x[:, 0] / 24) ** 2 + (x[:, 1] / 16) ** 2, 1.0)
    assert comm.allreduce(int(outer.sum()), op=MPI.SUM) > 0
    n = np.c_[x[:, 0] / 24**2, x[:, 1] / 16**2, 0 * x[:, 0]]
    n /= np.linalg.norm(n, axis=1)[:, None]
    c = vec["circumferential"]
    assert gmax(comm, np.abs(np.sum(c[outer] * n[outer], axis=1))) < 0.03  # < 1.7 deg
    assert gmax(comm, np.abs(c[:, 2])) < 1e-12  # perpendicular to the axis
    assert gmax(comm, np.abs(s[outer])) < 1e-12
    assert gmax(comm, np.abs(alpha[outer] - 25.0)) < 1e-10


def test_laplace_restricted_to_annulus_cells(nucleus_and_ring):
    # Nucleus cells (tag 1, 5 < r < 10) inside annulus cells (tag 2, 10 < r < 20); the nucleus
    # boundary is the internal face tag 2 (r = 10), the outer surface face tag 3 (r = 20). The
    # solve only sees the annulus: s = ln(20/r)/ln 2 there, s = 0 and no fibres at nucleus-only
    # nodes; a tilted axis gives fibres at +-alpha from the plane normal to that axis.
    data = nucleus_and_ring
    comm = data.mesh.comm
    axis = np.array([0.0, math.sin(0.2), math.cos(0.2)])
    field = compute_fibres(data.mesh, data.facet_tags, inner_tags=[2], outer_tags=[3],
                           axis=tuple(axis), cell_tags=data.cell_tags, annulus_tags=[2])
    x, s, alpha, vec = nodal(field)
    r = np.hypot(x[:, 0], x[:, 1])
    ann, nuc = r > 10 - 1e-9, r < 10 - 1e-6
    assert gmax(comm, np.abs(s[ann] - np.log(20 / r[ann]) / math.log(2))) < 2e-2
    assert gmax(comm, np.abs(s[nuc])) == 0.0
    assert gmax(comm, np.linalg.norm(vec["fibre_1"][nuc], axis=1)) == 0.0
    f1 = vec["fibre_1"][ann]
    angle = np.degrees(np.arcsin(f1 @ axis))
    assert gmax(comm, np.abs(angle - alpha[ann])) < 1e-10
    assert gmax(comm, np.abs(vec["circumferential"][ann] @ axis)) < 1e-12


def test_fibres_save_for_paraview(circular_ring, mpi_tmp_path):
    data = circular_ring
    field = compute_fibres(data.mesh, data.facet_tags, [1], [2])
    bp = save_fibres(field, mpi_tmp_path / "fibres.bp")
    xdmf = save_fibres(field, mpi_tmp_path / "fibres.xdmf")
    data.mesh.comm.barrier()
    assert bp.is_dir() and any(bp.iterdir())
    assert xdmf.exists() and xdmf.with_suffix(".h5").exists()
    with pytest.raises(InputError):
        save_fibres(field, mpi_tmp_path / "fibres.vtu")


def test_fibre_inputs_are_checked(circular_ring):
    data = circular_ring
    with pytest.raises(InputError, match="alpha_inner_deg"):
        compute_fibres(data.mesh, data.facet_tags, [1], [2], alpha_inner_deg=120.0)
    with pytest.raises(InputError, match="axis"):
        compute_fibres(data.mesh, data.facet_tags, [1], [2], axis=(0.0, 0.0, 0.0))


def test_sector_fields_from_tags_and_in_place_update():
    # five slabs of a box, tags 11..15, one per sector; a1, a2 per cell follow the table.
    mesh = hex_cube(5)
    from conftest import tag_cells

    tags = tag_cells(mesh, lambda m: 11 + np.floor(m[:, 0] * 5).astype(np.int32))
    order = list(Sector)
    tag_sectors = {11 + i: s for i, s in enumerate(order)}
    fields = sector_fields(mesh, tags, tag_sectors)
    table = AnnulusSectors()
    V = fields.a1.function_space
    for tag, sector in tag_sectors.items():
        dofs = V.dofmap.list[tags.find(tag), 0]
        assert np.all(fields.a1.x.array[dofs] == table[sector].a1)
        assert np.all(fields.a2.x.array[dofs] == table[sector].a2)
    stiff = table.uniform(2.0, 5.0)
    fields.set(stiff)
    assert np.all(fields.a1.x.array == 2.0) and np.all(fields.a2.x.array == 5.0)
    with pytest.raises(InputError):
        sector_fields(mesh, tags, tag_sectors, table={11: table})


def test_sector_names_from_region_names():
    assert sector_from_name("ANNULUS_ANTEROLATERAL_LEFT") is Sector.ANTERO_LATERAL
    assert sector_from_name("ANNULUS_POSTEROLATERAL_RIGHT") is Sector.POSTERO_LATERAL
    assert sector_from_name("ANNULUS_ANTERIOR") is Sector.ANTERIOR
    assert sector_from_name("annulus_lateral_left") is Sector.LATERAL
    assert sector_from_name("postero-lateral") is Sector.POSTERO_LATERAL
    with pytest.raises(InputError):
        sector_from_name("NUCLEUS")


def test_one_spelling_of_the_sectors():
    """The forms' sector identifiers are the geometry's sectors in their identifier spelling."""
    import dataclasses

    from spinefem.geometry.tags import SECTOR_KEYS, SECTORS

    keys = list(SECTOR_KEYS.values())
    assert [s.value for s in Sector] == keys
    assert [f.name for f in dataclasses.fields(AnnulusSectors)] == keys
    assert [sector_from_name(s) for s in SECTORS] == list(Sector)


def test_mixed_formulation_checks_inputs_before_building():
    mesh = hex_cube(1)
    tags = halves(mesh)
    fib = ((1.0, 0, 0), (0, 1.0, 0))
    with pytest.raises(InputError, match="fibres"):
        MixedFormulation(mesh, tags, {2: Annulus()}, sector_coefficients={2: "lateral"})
    with pytest.raises(InputError, match="sector"):
        MixedFormulation(mesh, tags, {2: Annulus()}, fibres=fib)
    with pytest.raises(InputError, match="sector"):
        MixedFormulation(mesh, tags, {2: Annulus()}, fibres=fib, sector_coefficients={3: "x"})
    with pytest.raises(InputError, match="element"):
        MixedFormulation(mesh, tags, {1: Nucleus()}, element="Q2P1")
    with pytest.raises(InputError, match="quadrature_degree"):
        MixedFormulation(mesh, tags, {1: Nucleus()}, quadrature_degree=0)
    with pytest.raises(InputError, match="material"):
        MixedFormulation(mesh, tags, {1: "rubber"})


def test_fibre_field_drives_the_annulus_energy(nucleus_and_ring):
    # In-plane expansion u = e (x, y, 0) of the ring: fibres at +-alpha in the e_theta-e_z
    # plane have full invariant I4 = (1+e)^2 cos^2 alpha + sin^2 alpha. With the matrix off
    # (c = 0), p = 0 and full invariants, the annulus energy is
    #   Pi = 2 pi h int_10^20 r 2 a1/(2 a2) [exp(a2 (I4 - 1)^2) - 1] dr,
    #   alpha(r) = 25 + 21 ln(20/r)/ln 2 deg (the Laplace solution).
    # The mesh is a 32-gon, so agreement is to the faceting error (1.3 % here, < 2 %); swapping
    # the inner and outer angles changes Pi by about 25 %.
    data = nucleus_and_ring
    field = compute_fibres(data.mesh, data.facet_tags, inner_tags=[2], outer_tags=[3],
                           cell_tags=data.cell_tags, annulus_tags=[2])
    ann = Annulus(c1=0.0, c2=0.0, c3=0.0, isochoric_fibres=False)
    mf = MixedFormulation(data.mesh, data.cell_tags, {2: ann}, fibres=field,
                          sector_coefficients={2: "lateral"})
    e = 0.05
    mf.w.sub(0).interpolate(lambda x: np.vstack([e * x[0], e * x[1], 0 * x[2]]))
    a1, a2 = ann.sectors.lateral.a1, ann.sectors.lateral.a2

    def closed(alpha_outer, alpha_inner):
        r = np.linspace(10.0, 20.0, 4001)
        alpha = np.radians(alpha_outer + (alpha_inner - alpha_outer) * np.log(20 / r) / np.log(2))
        I4 = (1 + e) ** 2 * np.cos(alpha) ** 2 + np.sin(alpha) ** 2
        w = a1 / a2 * (np.exp(a2 * (I4 - 1) ** 2) - 1)
        return 2 * np.pi * 6.0 * np.trapezoid(r * w, r)

    energy = mf.energy_value()
    assert energy == pytest.approx(closed(25.0, 46.0), rel=2e-2)
    assert abs(energy / closed(46.0, 25.0) - 1) > 0.2
