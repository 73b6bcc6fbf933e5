"""Outer-annulus surface strain on the coarse disc: homogeneous deformations give the closed form.

A homogeneous deformation x = A X has E = (A^T A - I) / 2 everywhere, so on the unit axial
tangent e_z (the side faces of the parametric disc are parallel to the disc axis) and on any
circumferential tangent t (perpendicular to e_z):

- axial stretch by l: A = I + (l - 1) e_z e_z^T: E_axial = (l^2 - 1) / 2, E_circ = 0;
- transverse dilatation by m: A = I + (m - 1) (I - e_z e_z^T): E_axial = 0, E_circ = (m^2 - 1) / 2;
- a rigid rotation R applied after either changes nothing.

Serially and under ``mpirun -n 2``.
"""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from spinefem.config import load_config
from spinefem.mechanics import kinematics as kin

COARSE = Path(__file__).parents[1] / "data" / "coarse.toml"


@pytest.fixture(scope="module")
def surface():
    from spinefem.measures.surface import SurfaceStrain
    from spinefem.segment import Segment

    seg = Segment(load_config(COARSE), segment="L4-L5", stage="disc", comm=MPI.COMM_WORLD)
    return seg, SurfaceStrain(seg)


def _deform(seg, A: np.ndarray) -> None:
    """Displacements of the homogeneous deformation x = A X (test frame) on every node."""
    import dolfinx

    V, dofs = seg.formulation.W.sub(0).collapse()
    f = dolfinx.fem.Function(V)
    f.interpolate(lambda x: (A - np.eye(3)) @ x)
    seg.formulation.w.x.array[:] = 0.0
    seg.formulation.w.x.array[np.asarray(dofs)] = f.x.array
    seg.formulation.w.x.scatter_forward()


def _ez(seg) -> np.ndarray:
    return np.asarray(seg.level_rotation["L4-L5"])[:, 2]


def test_points_are_the_facet_midpoints_away_from_the_endplates(surface):
    # the reference point of each expression is the midpoint of the facet it stands for
    import dolfinx
    import ufl

    seg, strain = surface
    mesh = seg.formulation.mesh
    pts = strain._points["L4-L5"]
    for expr, cells, index in pts.groups:
        X = dolfinx.fem.Expression(ufl.SpatialCoordinate(mesh), expr.X())
        if cells.size:
            got = X.eval(mesh, cells).reshape(-1, 3)
            assert np.allclose(got, pts.midpoints[index], atol=1e-9)
    assert np.all((pts.s >= 0.1 - 1e-9) & (pts.s <= 0.9 + 1e-9))
    total = strain.count()["L4-L5"]
    assert total == MPI.COMM_WORLD.allreduce(len(pts.s)) > 0
    # 16 around x 2 along the height on the coarse mesh, all of them inside the window
    assert total == 32
    ta, tc = pts.tangents[:, 0], pts.tangents[:, 1]
    assert np.allclose(np.abs(ta @ _ez(seg)), 1.0) and np.allclose(tc @ _ez(seg), 0.0)


@pytest.mark.parametrize("rotated", [False, True])
def test_axial_stretch(surface, rotated):
    seg, strain = surface
    e = _ez(seg)
    A = np.eye(3) + 0.07 * np.outer(e, e)
    if rotated:
        A = kin.rotation_matrix(np.radians(20.0) * np.array([0.6, -0.3, 0.74])) @ A
    _deform(seg, A)
    got = strain.strain_pct()["L4-L5"]
    expected = 50.0 * (1.07**2 - 1.0)
    assert got["axial_max"] == pytest.approx(expected, abs=1e-9)
    assert got["axial_min"] == pytest.approx(expected, abs=1e-9)
    assert abs(got["circumferential_max"]) < 1e-9 and abs(got["circumferential_min"]) < 1e-9


@pytest.mark.parametrize("rotated", [False, True])
def test_transverse_dilatation(surface, rotated):
    seg, strain = surface
    e = _ez(seg)
    A = np.eye(3) + 0.03 * (np.eye(3) - np.outer(e, e))
    if rotated:
        A = kin.rotation_matrix(np.radians(35.0) * np.array([0.0, 0.8, 0.6])) @ A
    _deform(seg, A)
    got = strain.strain_pct()["L4-L5"]
    expected = 50.0 * (1.03**2 - 1.0)
    assert got["circumferential_max"] == pytest.approx(expected, abs=1e-9)
    assert got["circumferential_min"] == pytest.approx(expected, abs=1e-9)
    assert abs(got["axial_max"]) < 1e-9 and abs(got["axial_min"]) < 1e-9


def test_strain_since_a_reference_state(surface):
    # reference: axial stretch 1.1; now 1.21 = 1.1 * 1.1: E since the reference = (1.1^2 - 1)/2
    seg, strain = surface
    e = _ez(seg)
    _deform(seg, np.eye(3) + 0.1 * np.outer(e, e))
    ref = strain.snapshot()
    _deform(seg, np.eye(3) + 0.21 * np.outer(e, e))
    got = strain.strain_pct(ref)["L4-L5"]
    assert got["axial_max"] == pytest.approx(10.5, abs=1e-9)
    assert got["axial_min"] == pytest.approx(10.5, abs=1e-9)


def test_the_margin_is_a_fraction_of_the_soft_disc_height(surface):
    # coarse mesh: 2 layers of soft disc, facet midpoints at 1/4 and 3/4 of the annulus wall;
    # as fractions of the height between the interface planes (bony endplates included) they
    # lie near 0.29 and 0.71, so a margin of 0.26 keeps them there but drops them here
    from spinefem.measures.surface import SurfaceStrain

    seg, _ = surface
    assert SurfaceStrain(seg, margin=0.24).count()["L4-L5"] == 32
    assert SurfaceStrain(seg, margin=0.26).count()["L4-L5"] == 0


def test_a_margin_out_of_range_is_an_input_error(surface):
    from spinefem.errors import InputError
    from spinefem.measures.surface import SurfaceStrain

    with pytest.raises(InputError, match="margin"):
        SurfaceStrain(surface[0], margin=0.6)
