"""The form kernels' compiler flags: chosen unless the caller or dolfinx's options files choose,
and the kernels they build give the residual and tangent of dolfinx's default flags."""

from __future__ import annotations

import math
import platform

from petsc4py import PETSc

import dolfinx.fem.petsc
import dolfinx.jit
import numpy as np
import pytest
from conftest import halves, hex_cube, random_state

from spinefem.forms import Annulus, Nucleus
from spinefem.forms.mixed import (
    JIT_TIMEOUT_S,
    KERNEL_COMPILE_ARGS,
    MixedFormulation,
    kernel_compile_args,
)

ALPHA = math.radians(30.0)
FIBRES = ((math.cos(ALPHA), 0.0, math.sin(ALPHA)), (math.cos(ALPHA), 0.0, -math.sin(ALPHA)))
DOLFINX_FLAGS = list(dolfinx.jit.DOLFINX_DEFAULT_JIT_OPTIONS["cffi_extra_compile_args"][0])


def formulation(**kw) -> MixedFormulation:
    mesh = hex_cube(2)
    return MixedFormulation(mesh, halves(mesh), {1: Nucleus(), 2: Annulus()}, fibres=FIBRES,
                            sector_coefficients={2: "anterior"}, **kw)


def test_kernel_flags_are_the_default_and_name_the_cpu_with_march_native():
    if dolfinx.jit.get_options()["cffi_extra_compile_args"] != DOLFINX_FLAGS:
        pytest.skip("this user's dolfinx_jit_options.json chooses the compiler flags")
    args = kernel_compile_args()
    assert args[:len(KERNEL_COMPILE_ARGS)] == list(KERNEL_COMPILE_ARGS)
    assert args == kernel_compile_args()  # the same cache key in every process
    if platform.machine().lower() in ("x86_64", "amd64"):
        assert "-march=native" in args
        assert any(a.startswith("-DSPINEFEM_CPU_") for a in args)
    mf = formulation()
    assert mf.jit_options == {"timeout": JIT_TIMEOUT_S, "cffi_extra_compile_args": args}


def test_caller_and_dolfinx_options_files_choose_their_own_flags(monkeypatch):
    mine = ["-O1"]
    mf = formulation(jit_options={"cffi_extra_compile_args": mine, "timeout": 5})
    assert mf.jit_options == {"timeout": 5, "cffi_extra_compile_args": mine}
    # flags set in dolfinx_jit_options.json (what get_options merges) are left to dolfinx
    real = dolfinx.jit.get_options
    monkeypatch.setattr(dolfinx.jit, "get_options",
                        lambda priority=None: {**real(priority), "cffi_extra_compile_args": mine})
    mf = formulation()
    assert "cffi_extra_compile_args" not in mf.jit_options


def test_kernels_give_the_residual_and_tangent_of_dolfinx_flags():
    out = []
    for jit in (None, {"cffi_extra_compile_args": DOLFINX_FLAGS}):
        mf = formulation(jit_options=jit)
        forms = mf.compile()
        mf.w.x.array[:] = random_state(mf.W, 3, amplitudes=(0.05, 0.02))
        mf.w.x.scatter_forward()
        b = dolfinx.fem.petsc.assemble_vector(forms.residual)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        A = dolfinx.fem.petsc.assemble_matrix(forms.jacobian)
        A.assemble()
        out.append((b, A))
    (b1, A1), (b2, A2) = out
    assert b1.norm() > 0 and A1.norm() > 0
    b1.axpy(-1.0, b2)
    A1.axpy(-1.0, A2)
    assert b1.norm() <= 1e-12 * b2.norm()
    assert A1.norm() <= 1e-12 * A2.norm()
    assert np.isfinite(A2.norm())
