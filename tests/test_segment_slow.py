"""End to end on the real L4-L5 disc (geometry builder, seed materials): slow, not in the suite.

Run with ``pytest -m slow tests/test_segment_slow.py`` (about a minute serially).
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def test_l4l5_disc_flexion_rotation_then_moment_control(comm):
    from spinefem.forms.fibres import compute_fibres
    from spinefem.forms.materials import Annulus, BonyEndplate, Nucleus
    from spinefem.forms.mixed import MixedFormulation
    from spinefem.geometry.anatomy import SegmentAnatomy
    from spinefem.geometry.builder import build_segment
    from spinefem.geometry.tags import SECTORS, Region, Surface, tag
    from spinefem.mechanics.bodies import RigidBody
    from spinefem.mechanics.coupling import RigidCoupling
    from spinefem.mechanics.solver import NewtonSolver, SolverParameters

    lv = "L4-L5"
    sm = build_segment(SegmentAnatomy(), refine=1, comm=comm, levels=(lv,))
    ann = {tag(lv, r): sector for sector, regions in SECTORS.items() for r in regions}
    materials = {t: Annulus.seed_paper() for t in ann}
    materials[tag(lv, Region.NUCLEUS)] = Nucleus.seed_paper()
    materials[tag(lv, Region.ENDPLATE_CRANIAL)] = BonyEndplate.seed_paper()
    materials[tag(lv, Region.ENDPLATE_CAUDAL)] = BonyEndplate.seed_paper()
    fibres = compute_fibres(sm.mesh, sm.facet_tags, [tag(lv, Surface.NUCLEUS_BOUNDARY)],
                            [tag(lv, Surface.OUTER_ANNULUS)], cell_tags=sm.cell_tags,
                            annulus_tags=list(ann))
    mf = MixedFormulation(sm.mesh, sm.cell_tags, materials, fibres=fibres,
                          sector_coefficients=ann)
    L4 = RigidBody("L4", sm.landmarks.bodies["L4"], sm.facet_tags,
                   (tag(lv, Surface.INTERFACE_CRANIAL),))
    L5 = RigidBody("L5", sm.landmarks.bodies["L5"], sm.facet_tags,
                   (tag(lv, Surface.INTERFACE_CAUDAL),))
    L5.fix()
    L4.free()
    c = RigidCoupling(mf.w, mf.residual, mf.jacobian, [L4, L5])
    solver = NewtonSolver(c, SolverParameters(initial_increment=0.25, max_increment=0.25))
    recs = solver.solve_path(lambda lam: L4.prescribe("ry", np.radians(4.0) * lam),
                             control="rotation")
    assert max(r.iterations for r in recs[1:]) <= 6
    M4 = recs[-1].reaction_moments["L4"][1]
    assert 300.0 < M4 < 1500.0  # N*mm at 4 deg of flexion, disc alone
    # then moment control on to twice that moment, from the rotation-controlled state
    M0 = c.reactions()["L4"][1][1]  # the reaction that holds the state: the same equilibrium
    recs = solver.solve_path(lambda lam: L4.load("ry", M0 + lam * (2 * M4 - M0)), start=0.0,
                             control="moment")
    last = recs[-1]
    assert max(r.iterations for r in recs) <= 6
    assert np.degrees(last.rotations["L4"][1]) > 4.0
    # equilibrium: a pure moment on L4 (no force), so L5 carries -M and no force
    assert np.linalg.norm(last.generalized_residuals["L4"]) < 1e-6
    assert np.allclose(last.reaction_moments["L5"], [0.0, -2 * M4, 0.0], atol=1e-6 * abs(M4))
    assert np.linalg.norm(last.reaction_forces["L5"]) < 1e-6
