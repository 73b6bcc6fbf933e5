"""The disc meshes, measured: tags, divisions, nucleus fraction, volumes, heights, quality, MPI.

Runs serially and under ``mpirun -n 2``; every number is allreduced by the report.
"""

from __future__ import annotations

import math

from mpi4py import MPI

import dolfinx
import numpy as np
import pytest

import spinefem.geometry.tags as T
from spinefem.errors import InputError
from spinefem.geometry.anatomy import L4L5Disc, SegmentAnatomy
from spinefem.geometry.builder import build_segment
from spinefem.geometry.grid import MeshDivisions, build_disc_grid, check_not_inverted
from spinefem.geometry.outline import area, centroid
from spinefem.geometry.placement import body_frames
from spinefem.geometry.quality import hex_volumes, scaled_jacobians


@pytest.fixture(scope="module")
def segment():
    return build_segment(SegmentAnatomy(), refine=1, comm=MPI.COMM_WORLD)


@pytest.fixture(scope="module")
def report(segment):
    return segment.report()


def _linear_integral(poly: np.ndarray, a: float, b: float) -> float:
    """Exact integral of a + b x over a polygon: A (a + b x_c)."""
    return area(poly) * (a + b * centroid(poly)[0])


def _height_coefficients(disc):
    pts = disc.outline()
    h_a, h_p = disc.heights()
    x0, x1 = pts[:, 0].min(), pts[:, 0].max()
    slope = (h_a - h_p) / (x1 - x0)
    return h_p - slope * x0, slope  # h(x) = c0 + slope x


# -- the quality measure itself ------------------------------------------------------------


def test_scaled_jacobian_and_volume_of_known_cells():
    cube = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                     [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    sheared = cube.copy()
    sheared[4:, 0] += 1.0  # top face shifted by its height: 45 deg shear
    box = cube * [2.0, 3.0, 0.5]
    inverted = cube[[4, 5, 6, 7, 0, 1, 2, 3]]
    sj = scaled_jacobians(np.stack([cube, sheared, box, inverted]))
    assert sj[0] == pytest.approx(1.0)
    assert sj[1] == pytest.approx(1.0 / math.sqrt(2.0))
    assert sj[2] == pytest.approx(1.0)
    assert sj[3] == pytest.approx(-1.0)
    assert hex_volumes(np.stack([cube, sheared, box])) == pytest.approx([1.0, 1.0, 3.0])
    with pytest.raises(InputError, match="inverted"):
        check_not_inverted(inverted, np.arange(8)[None, :])


# -- default mesh ----------------------------------------------------------------------------


def test_hexahedra_only_and_every_cell_tagged_once(segment):
    mesh = segment.mesh
    assert mesh.topology.cell_type == dolfinx.mesh.CellType.hexahedron
    n_local = mesh.topology.index_map(3).size_local + mesh.topology.index_map(3).num_ghosts
    idx = segment.cell_tags.indices
    assert len(idx) == n_local and len(np.unique(idx)) == n_local
    for value in np.unique(segment.cell_tags.values):
        _, member = T.decode(int(value))
        assert isinstance(member, T.Region)
    comm = mesh.comm
    present = set().union(*comm.allgather(set(np.unique(segment.cell_tags.values).tolist())))
    expected = {T.tag(lv, r) for lv in T.LEVELS for r in T.Region}
    assert present == expected
    facet_present = set().union(*comm.allgather(set(np.unique(
        segment.facet_tags.values).tolist())))
    assert facet_present == {T.tag(lv, s) for lv in T.LEVELS for s in T.Surface}


def test_default_divisions_fraction_and_quality(report):
    for level in T.LEVELS:
        r = report["levels"][level]
        assert r["cell_type"] == "hexahedron"
        assert r["annulus_radial_divisions"] == 8
        assert r["height_divisions"] == 8
        assert r["endplate_layers"] == 1
        assert 5000 <= r["cells"] <= 10000
        assert abs(r["nucleus_area_fraction"] - 0.50) < 0.02
        assert r["min_scaled_jacobian"] > 0.3
        assert set(r["sector_cells"]) == {T.name(m) for m in T.ANNULUS}
        assert sum(r["region_cells"].values()) == r["cells"]


def test_sector_volumes_sum_to_annulus_volume(segment, report):
    """Annulus volume from the cross-section polygons: int h dA over disc minus nucleus."""
    for level in T.LEVELS:
        disc = segment.anatomy.disc(level)
        r = report["levels"][level]
        grid = segment.grids[level]
        div = grid.divisions
        nc, nq, nr, m = div.circumferential, div.nucleus_ring, div.radial, div.circumferential // 4
        base = (m + 1) ** 2
        outer = grid.section_nodes[base + (nq + nr - 1) * nc + np.arange(nc)]
        inner = grid.section_nodes[base + (nq - 1) * nc + np.arange(nc)]
        c0, slope = _height_coefficients(disc)
        expected = _linear_integral(outer, c0, slope) - _linear_integral(inner, c0, slope)
        sectors = sum(r["region_volumes_mm3"][T.name(m)] for m in T.ANNULUS)
        assert sectors == pytest.approx(expected, rel=1e-9)
        by_sector = {s: sum(r["region_volumes_mm3"][T.name(m)] for m in regs)
                     for s, regs in T.SECTORS.items()}
        assert all(v > 0 for v in by_sector.values())
        assert by_sector == pytest.approx(r["paper_sector_volumes_mm3"], rel=1e-12)
        assert sum(r["paper_sector_cells"].values()) == sum(r["sector_cells"].values())
        assert sum(by_sector.values()) == pytest.approx(expected, rel=1e-9)


def test_volumes_and_heights_match_outline(segment, report):
    for level in T.LEVELS:
        disc = segment.anatomy.disc(level)
        r = report["levels"][level]
        dense = disc.outline()  # the outline curve (720 points)
        c0, slope = _height_coefficients(disc)
        t = disc.endplate_thickness
        assert r["volume_mm3"] == pytest.approx(_linear_integral(dense, c0 + 2 * t, slope),
                                                rel=0.01)
        assert r["cross_section_area_mm2"] == pytest.approx(area(dense), rel=0.01)
        assert r["region_volumes_mm3"]["endplate_cranial"] == pytest.approx(area(dense) * t,
                                                                            rel=0.01)
        h_a, h_p = disc.heights()
        assert r["anterior_height_mm"] == pytest.approx(h_a, rel=0.01)
        assert r["posterior_height_mm"] == pytest.approx(h_p, rel=0.01)


def test_discs_placed_around_l5(segment, report):
    """The interfaces of both discs lie on the faces of L5 (inset by the endplates), and the
    L5-S1 disc tilts more than L4-L5 (sacral slope)."""
    a = segment.anatomy
    mesh = segment.mesh
    l5 = body_frames(a)["L5"]
    ft = segment.facet_tags
    expect = {("L4-L5", T.Surface.INTERFACE_CAUDAL): a.l5_body_height / 2
              - a.l4_l5.endplate_thickness,
              ("L5-S1", T.Surface.INTERFACE_CRANIAL): -(a.l5_body_height / 2
                                                        - a.l5_s1.endplate_thickness)}
    for (level, surf), z in expect.items():
        facets = ft.indices[ft.values == T.tag(level, surf)]
        geom = dolfinx.mesh.entities_to_geometry(mesh, 2, facets)
        local = l5.to_local(mesh.geometry.x[geom.ravel()])
        if len(local):
            assert np.allclose(local[:, 2], z, atol=1e-9)
    tilt = {lv: report["levels"][lv]["tilt_deg"] for lv in T.LEVELS}
    assert tilt["L5-S1"] > tilt["L4-L5"] > 0.0
    # the two discs are separate bodies: nothing of L4-L5 below L5's centre plane
    values = segment.cell_tags.values
    cells = segment.cell_tags.indices[T.level_number(values) == 0]
    geom = dolfinx.mesh.entities_to_geometry(mesh, 3, cells)
    assert np.all(l5.to_local(mesh.geometry.x[geom.ravel()])[:, 2] > 0.0)


def test_png_cross_sections(segment, tmp_path):
    from matplotlib.image import imread

    from spinefem.geometry.plot import plot_cross_section

    for level, grid in segment.grids.items():
        png = plot_cross_section(grid, tmp_path / f"{level}.png")
        img = imread(png)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 6  # coloured regions


# -- other inputs ----------------------------------------------------------------------------


def test_requested_nucleus_fraction_is_met():
    a = SegmentAnatomy(l4_l5=L4L5Disc(nucleus_fraction=0.3, nucleus_shift=-1.5))
    r = build_segment(a, levels=("L4-L5",)).report()["levels"]["L4-L5"]
    assert abs(r["nucleus_area_fraction"] - 0.3) < 0.02
    assert r["min_scaled_jacobian"] > 0.3


def test_user_outline_gives_valid_tagged_mesh(mpi_tmp_path):
    comm = MPI.COMM_WORLD
    path = mpi_tmp_path / "outline.csv"
    if comm.rank == 0:
        t = np.linspace(0.0, 2.0 * np.pi, 40, endpoint=False)
        # an egg shape, wider posteriorly, not symmetric about its centroid
        x = 16.0 * np.cos(t)
        y = (20.0 - 3.0 * np.cos(t)) * np.sin(t)
        rows = "\n".join(f"{a:.5f},{b:.5f}" for a, b in zip(x, y, strict=True))
        path.write_text("x_mm,y_mm\n" + rows + "\n")
    comm.barrier()
    disc = L4L5Disc(outline_csv=str(path), nucleus_fraction=0.45)
    seg = build_segment(SegmentAnatomy(l4_l5=disc), levels=("L4-L5",))
    r = seg.report()["levels"]["L4-L5"]
    present = set().union(*comm.allgather(set(np.unique(seg.cell_tags.values).tolist())))
    assert present == {T.tag("L4-L5", reg) for reg in T.Region}
    assert r["annulus_radial_divisions"] == 8 and r["height_divisions"] == 8
    assert abs(r["nucleus_area_fraction"] - 0.45) < 0.02
    assert r["min_scaled_jacobian"] > 0.3
    poly = disc.outline()
    c0, slope = _height_coefficients(disc)
    assert r["volume_mm3"] == pytest.approx(
        _linear_integral(poly, c0 + 2 * disc.endplate_thickness, slope), rel=0.01)


def test_self_intersecting_user_outline_fails_before_meshing(mpi_tmp_path):
    comm = MPI.COMM_WORLD
    path = mpi_tmp_path / "bad.csv"
    if comm.rank == 0:
        t = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        rows = "\n".join(f"{20 * np.sin(a):.4f},{15 * np.sin(a) * np.cos(a):.4f}" for a in t)
        path.write_text(rows + "\n")
    comm.barrier()
    with pytest.raises(InputError) as info:
        build_segment(SegmentAnatomy(l4_l5=L4L5Disc(outline_csv=str(path))))
    assert "\n" not in str(info.value) and "self-intersects" in str(info.value)


def test_annulus_only_leaves_a_cavity(report):
    seg = build_segment(SegmentAnatomy(), levels=("L5-S1",), include_nucleus=False)
    r = seg.report()["levels"]["L5-S1"]
    full = report["levels"]["L5-S1"]
    assert r["region_cells"]["nucleus"] == 0
    assert r["cells"] == full["cells"] - full["region_cells"]["nucleus"]
    assert r["volume_mm3"] == pytest.approx(full["volume_mm3"]
                                            - full["region_volumes_mm3"]["nucleus"], rel=1e-12)
    assert abs(r["nucleus_area_fraction"] - 0.5) < 0.02  # the cavity keeps the outline


def test_refine_two_doubles_divisions(report):
    seg = build_segment(SegmentAnatomy(), refine=2, levels=("L4-L5",))
    r = seg.report()["levels"]["L4-L5"]
    base = report["levels"]["L4-L5"]
    assert r["annulus_radial_divisions"] == 16
    assert r["height_divisions"] == 16
    assert r["circumferential_divisions"] == 2 * base["circumferential_divisions"]
    assert r["endplate_layers"] == 2
    assert r["cells"] == 8 * base["cells"]
    # the finer polygon is closer to the outline: volume grows towards the outline integral
    disc = seg.anatomy.l4_l5
    c0, slope = _height_coefficients(disc)
    exact = _linear_integral(disc.outline(), c0 + 2 * disc.endplate_thickness, slope)
    assert abs(r["volume_mm3"] - exact) < abs(base["volume_mm3"] - exact)
    assert r["volume_mm3"] == pytest.approx(exact, rel=0.01)
    assert abs(r["nucleus_area_fraction"] - 0.5) < 0.02
    assert r["min_scaled_jacobian"] > 0.3


def test_same_mesh_on_any_number_of_ranks(segment, report):
    """The distributed mesh equals a serial build: cell counts, region volumes, centroid sums."""
    serial = build_segment(SegmentAnatomy(), comm=MPI.COMM_SELF)
    rs = serial.report()
    for level in T.LEVELS:
        a, b = report["levels"][level], rs["levels"][level]
        assert a["cells"] == b["cells"]
        assert a["region_cells"] == b["region_cells"]
        for key, v in a["region_volumes_mm3"].items():
            assert v == pytest.approx(b["region_volumes_mm3"][key], rel=1e-12)
        assert a["min_scaled_jacobian"] == pytest.approx(b["min_scaled_jacobian"], rel=1e-12)

    def centroid_sums(seg):
        mesh = seg.mesh
        n = mesh.topology.index_map(3).size_local
        x = mesh.geometry.x[mesh.geometry.dofmaps[0][:n]].mean(axis=1)
        vals = np.zeros(n, dtype=np.int64)
        own = seg.cell_tags.indices < n
        vals[seg.cell_tags.indices[own]] = seg.cell_tags.values[own]
        w = vals[:, None].astype(float)
        return mesh.comm.allreduce(np.sum(x * w, axis=0))

    assert np.allclose(centroid_sums(segment), centroid_sums(serial), rtol=1e-12)


def test_divisions_validate():
    with pytest.raises(InputError, match="multiple of 4"):
        MeshDivisions(circumferential=50)
    with pytest.raises(InputError, match="refine"):
        MeshDivisions().scaled(0)
    g = build_disc_grid(L4L5Disc(), MeshDivisions(circumferential=64))
    assert len(g.hexes) == (64 * 8 + 16 * 16 + 64 * 4) * 10


def test_sectors_lie_between_their_boundary_angles(segment):
    """Every annulus cell's centroid angle (about the disc centroid, level frame) is inside the
    angular range of its sector; left sectors at y > 0."""
    mesh = segment.mesh
    n = mesh.topology.index_map(3).size_local
    ct = segment.cell_tags
    own = ct.indices < n
    for level in T.LEVELS:
        disc = segment.anatomy.disc(level)
        a1, a2, a3, a4 = disc.sector_angles_deg()
        ranges = {T.Region.ANNULUS_ANTERIOR: (0.0, a1),
                  T.Region.ANNULUS_ANTEROLATERAL_LEFT: (a1, a2),
                  T.Region.ANNULUS_ANTEROLATERAL_RIGHT: (a1, a2),
                  T.Region.ANNULUS_LATERAL_LEFT: (a2, a3), T.Region.ANNULUS_LATERAL_RIGHT: (a2, a3),
                  T.Region.ANNULUS_POSTEROLATERAL_LEFT: (a3, a4),
                  T.Region.ANNULUS_POSTEROLATERAL_RIGHT: (a3, a4),
                  T.Region.ANNULUS_POSTERIOR: (a4, 180.0)}
        frame = segment.landmarks.level_frames[level]
        for region, (lo, hi) in ranges.items():
            cells = ct.indices[own & (ct.values == T.tag(level, region))]
            x = mesh.geometry.x[mesh.geometry.dofmaps[0][cells]].mean(axis=1)
            local = frame.to_local(x)
            ang = np.degrees(np.arctan2(local[:, 1], local[:, 0]))
            assert np.all((np.abs(ang) >= lo - 1e-9) & (np.abs(ang) <= hi + 1e-9)), region
            if region.name.endswith("_LEFT"):
                assert np.all(local[:, 1] > 0)
            elif region.name.endswith("_RIGHT"):
                assert np.all(local[:, 1] < 0)


def test_plausible_outlines_mesh_well():
    """Over the plausible range of kidney shapes the cross-section never folds, the nucleus
    fraction is exact for the mesh polygons and the quality stays above 0.3 (numpy only)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    @settings(max_examples=25, deadline=None, derandomize=True)
    @given(st.floats(0.25, 0.75), st.floats(0.0, 4.0), st.floats(2.0, 5.0),
           st.floats(35.0, 60.0), st.floats(25.0, 45.0))
    def check(fraction, concavity, squareness, width, depth):
        disc = L4L5Disc(nucleus_fraction=fraction, concavity=concavity, squareness=squareness,
                        width=width, depth=depth)
        grid = build_disc_grid(disc, MeshDivisions())
        assert grid.nucleus_area_fraction == pytest.approx(fraction, rel=1e-9)
        assert grid.min_scaled_jacobian > 0.3

    check()
