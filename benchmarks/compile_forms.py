"""Time the JIT compilation of the full segment's forms, cold (empty cache) and cached.

    python benchmarks/compile_forms.py [--element Q1P0|P2P1]

The full set is what the segment model compiles: the total potential, residual and tangent of
two discs (L4-L5 and L5-S1, each with eight annulus regions, the nucleus and two bony
endplates: 22 cell tags, 3 distinct materials), with P1 fibre fields and DG0 sector fields, plus
the nucleus pressure and volume diagnostics. Each measurement runs in a fresh process, so the
cached figure is what a new run pays when the JIT cache on disk is warm.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

import spinefem  # noqa: F401  (orders the FEniCSx stack before dolfinx)


def compile_once(cache_dir: str, element: str) -> dict[str, float]:
    """Build the segment's forms on a small tagged box and compile them; return timings (s)."""
    from mpi4py import MPI

    import dolfinx
    import numpy as np

    from spinefem.forms import Annulus, BonyEndplate, Material, Nucleus
    from spinefem.forms.mixed import MixedFormulation
    from spinefem.geometry.tags import ANNULUS, LEVELS, Region, tag

    mesh = dolfinx.mesh.create_box(MPI.COMM_WORLD, [[0, 0, 0], [40, 30, 24]], [8, 6, 6],
                                   dolfinx.mesh.CellType.hexahedron)
    n = mesh.topology.index_map(3).size_local + mesh.topology.index_map(3).num_ghosts
    cells = np.arange(n, dtype=np.int32)
    mid = dolfinx.mesh.compute_midpoints(mesh, 3, cells)
    level = (mid[:, 2] > 12).astype(np.int32)              # two discs stacked in z
    zl = mid[:, 2] - 12 * level
    region = np.where(zl < 2, Region.ENDPLATE_CAUDAL,
                      np.where(zl > 10, Region.ENDPLATE_CRANIAL, Region.NUCLEUS))
    sector = np.array(ANNULUS)[np.floor(mid[:, 0] / 5).astype(np.int32)]  # 8 regions along x
    annulus = (mid[:, 1] < 10) & (region == Region.NUCLEUS)
    region = np.where(annulus, sector, region)
    values = np.array([tag(LEVELS[lv], Region(r)) for lv, r in zip(level, region, strict=True)],
                      dtype=np.int32)
    tags = dolfinx.mesh.meshtags(mesh, 3, cells, values)

    materials: dict[int, Material] = {}
    sectors: dict[int, str] = {}
    annulus_mat, nucleus, endplate = Annulus(), Nucleus(), BonyEndplate()
    for level in LEVELS:
        for r in ANNULUS:
            materials[tag(level, r)] = annulus_mat
            sectors[tag(level, r)] = r.name
        materials[tag(level, Region.NUCLEUS)] = nucleus
        materials[tag(level, Region.ENDPLATE_CRANIAL)] = endplate
        materials[tag(level, Region.ENDPLATE_CAUDAL)] = endplate
    V3 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    f1, f2 = dolfinx.fem.Function(V3), dolfinx.fem.Function(V3)
    f1.interpolate(lambda x: np.vstack([0.906 + 0 * x[0], 0 * x[0], 0.423 + 0 * x[0]]))
    f2.interpolate(lambda x: np.vstack([0.906 + 0 * x[0], 0 * x[0], -0.423 + 0 * x[0]]))
    qdeg = 2 if element == "Q1P0" else 4
    mf = MixedFormulation(mesh, tags, materials, fibres=(f1, f2), sector_coefficients=sectors,
                          element=element, quadrature_degree=qdeg,
                          jit_options={"cache_dir": cache_dir})
    out = {}
    t0 = time.perf_counter()
    mf.compile()
    out["energy+residual+jacobian"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    mf.hydrostatic_pressure([tag(level, Region.NUCLEUS) for level in LEVELS])  # + volume form
    out["pressure+volume"] = time.perf_counter() - t1
    out["total"] = time.perf_counter() - t0
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the cold and the cached measurement, each in a fresh process, and print both."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--element", default="Q1P0", choices=("Q1P0", "P2P1"))
    parser.add_argument("--once", metavar="CACHE_DIR", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.once:
        print(json.dumps(compile_once(args.once, args.element)))
        return 0
    with tempfile.TemporaryDirectory(prefix="spinefem-jit-") as cache:
        results = {}
        for label in ("cold", "cached"):
            run = subprocess.run([sys.executable, __file__, "--once", cache,
                                  "--element", args.element],
                                 capture_output=True, text=True, check=True)
            results[label] = json.loads(run.stdout.strip().splitlines()[-1])
    targets = {"cold": 30.0, "cached": 2.0}  # the speed targets, seconds
    for label, t in results.items():
        parts = ", ".join(f"{k} {v:.2f} s" for k, v in t.items())
        verdict = "meets" if t["total"] < targets[label] else "MISSES"
        print(f"{args.element} form compilation, {label:6s}: {parts} "
              f"({verdict} the {targets[label]:g} s target)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
