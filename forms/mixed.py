"""Mixed displacement-pressure (u-p) formulation of the disc: total potential, residual, tangent.

Unknowns: displacement u (mm) and pressure p (MPa) in one mixed space ``W`` (``W.sub(0)`` = u,
``W.sub(1)`` = p). Q1 displacement with P0 pressure on hexahedra (``"Q1P0"``, the analogue of
ABAQUS C3D8H) or P2 displacement with continuous P1 pressure (``"P2P1"``, for checks).

Total potential (perturbed Lagrangian), summed over the cell tags in ``materials``:

    Pi(u, p) = sum_tags int_{Omega_tag} psi(F, p) dX,
    psi(F, p) = g^3 W(F/g) + p (J - g^3) - g^3 p^2 / (2 kappa)
              = g^3 [W(F_e) + p (J_e - 1) - p^2 / (2 kappa)],   F_e = F/g, J_e = J/g^3,

with W the material's ``strain_energy`` (isochoric + fibre part), kappa its bulk modulus (the
p^2 term is dropped for kappa = inf: the incompressible annulus gets J = 1 as a constraint), and
g = 1 + alpha dT the nucleus swelling stretch (g = 1 elsewhere; ``swelling`` is the Constant dT).
The g^3 factor makes psi an energy per unit reference volume of a material that has grown by g.

Sign convention: stationarity in p gives p = kappa (J_e - 1), and the Cauchy stress is
sigma = sigma_W + p I, so p is the mean Cauchy stress, TENSION POSITIVE, for every isochoric W.
The hydrostatic pressure reported by :meth:`MixedFormulation.hydrostatic_pressure` is
-tr(sigma)/3 (COMPRESSION POSITIVE, as intradiscal pressure is quoted), i.e. -p for the nucleus.

Residual and tangent are ``ufl.derivative`` of Pi; the tangent is symmetric. Forms with exp and
conditional are integrated with an explicit quadrature degree.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from mpi4py import MPI

import basix.ufl
import dolfinx
import dolfinx.fem
import numpy as np
import ufl

from spinefem.errors import InputError
from spinefem.forms.materials import Annulus, BonyEndplate, Material, Nucleus
from spinefem.forms.sectors import SectorFields, sector_fields

log = logging.getLogger(__name__)

#: seconds a process waits for another one compiling the same form (dolfinx default 10)
JIT_TIMEOUT_S = 600

ELEMENTS = ("Q1P0", "P2P1")

#: C flags of the form kernels, unless the caller's jit_options or dolfinx's own options files
#: set ``cffi_extra_compile_args`` (dolfinx's default is -O2 -g0). On the L4-S1 tangent (14400
#: hexahedra, one core of this Xeon) an assembly took 0.44-0.49 s with dolfinx's flags, 0.41-0.45 s
#: with these and 0.33-0.36 s with -march=native added (a trivial form on the same space, 0.14 s,
#: is the floor of the insertion); results equal to round-off.
KERNEL_COMPILE_ARGS = ("-O3", "-g0", "-fno-math-errno", "-fno-trapping-math", "-ffp-contract=fast")


def kernel_compile_args() -> list[str]:
    """The form kernels' C flags: :data:`KERNEL_COMPILE_ARGS`, tuned to this CPU on x86-64.

    ``-march=native`` comes with a define naming this CPU's model and instruction sets, which
    enters dolfinx's cache key: a cache shared by machines of different CPUs (a home directory
    on a cluster) then holds one module per CPU instead of handing one the other's
    instructions.
    """
    import hashlib
    import platform

    args = list(KERNEL_COMPILE_ARGS)
    if platform.machine().lower() in ("x86_64", "amd64"):
        try:
            with open("/proc/cpuinfo") as f:
                info = [ln for ln in f if ln.startswith(("model name", "flags"))][:2]
        except OSError:
            info = [platform.processor()]
        token = hashlib.sha256("".join(info).encode()).hexdigest()[:12]
        args += ["-march=native", f"-DSPINEFEM_CPU_{token}"]
    return args


def jit_options(overrides: dict | None = None, *, kernel_flags: bool = True) -> dict:
    """The dolfinx JIT options of every form and expression spinefem compiles.

    ``timeout`` is :data:`JIT_TIMEOUT_S`: a process that finds another one compiling the same
    kernel into the shared cache waits that long for it (dolfinx's 10 s made a process under
    load fail with "JIT compilation timed out"). With ``kernel_flags``, the C flags are
    :func:`kernel_compile_args` unless dolfinx's options files (its
    ``dolfinx_jit_options.json``) choose compiler flags; without, dolfinx's own flags (for
    kernels whose values stay those of dolfinx's default build). ``overrides`` (e.g.
    ``{"cache_dir": ...}``) take priority over both.
    """
    opts: dict = {"timeout": JIT_TIMEOUT_S}
    if kernel_flags:
        try:
            from dolfinx.jit import DOLFINX_DEFAULT_JIT_OPTIONS, get_options

            chosen = get_options()["cffi_extra_compile_args"] != \
                DOLFINX_DEFAULT_JIT_OPTIONS["cffi_extra_compile_args"][0]
        except (ImportError, KeyError):  # another dolfinx: its own flags
            chosen = True
        if not chosen:
            opts["cffi_extra_compile_args"] = kernel_compile_args()
    return {**opts, **(overrides or {})}


def _default_jit_options(overrides: dict | None) -> dict:
    """:func:`jit_options` with the kernel flags under ``overrides`` (the formulation's)."""
    return jit_options(overrides)


class CompiledForms(NamedTuple):
    """The JIT-compiled total potential (scalar), residual (vector) and tangent (matrix)."""

    energy: dolfinx.fem.Form
    residual: dolfinx.fem.Form
    jacobian: dolfinx.fem.Form


def mixed_density(
    material: Material,
    F: ufl.core.expr.Expr,
    p: ufl.core.expr.Expr,
    dT: ufl.core.expr.Expr | float = 0.0,
    fibre_1: ufl.core.expr.Expr | None = None,
    fibre_2: ufl.core.expr.Expr | None = None,
    a1: ufl.core.expr.Expr | float | None = None,
    a2: ufl.core.expr.Expr | float | None = None,
) -> ufl.core.expr.Expr:
    """Return psi(F, p) (MPa), the mixed energy density of ``material`` (module docstring).

    Works pointwise on a literal F too. Fibres (unit vectors) and a1, a2 are for the annulus.
    """
    J = ufl.det(F)
    kappa = material.bulk_modulus
    if isinstance(material, Annulus):
        if fibre_1 is None or fibre_2 is None:
            raise InputError("Annulus energy needs fibre_1 and fibre_2")
        W = material.strain_energy(F, fibre_1, fibre_2, a1, a2)
    elif isinstance(material, Nucleus):
        g3 = material.growth_stretch(dT) ** 3
        psi = g3 * material.strain_energy(F / material.growth_stretch(dT)) + p * (J - g3)
        return psi if _is_inf(kappa) else psi - g3 * p**2 / (2 * kappa)
    else:
        W = material.strain_energy(F)
    psi = W + p * (J - 1)
    return psi if _is_inf(kappa) else psi - p**2 / (2 * kappa)


def _is_inf(kappa: Any) -> bool:
    return isinstance(kappa, float | int) and math.isinf(kappa)


def _structure(material: Material) -> tuple:
    """What a material's form depends on besides its numbers (changing it needs a new form)."""
    out: list[Any] = [type(material)]
    for f in dataclasses.fields(material):
        value = getattr(material, f.name)
        if isinstance(value, bool):
            out.append((f.name, value))
    if isinstance(material, Nucleus):
        out.append(("incompressible", material.D1 == 0))
    return tuple(out)


def _symbolic(material: Material, mesh: dolfinx.mesh.Mesh) -> Material:
    """Return a copy of ``material`` whose real fields are dolfinx Constants (same methods).

    Forms built from it are compiled once; :meth:`MixedFormulation.set_material` changes the
    values in place. Booleans, nested tables and D1 = 0 (incompressible) stay literal.
    """
    proxy = object.__new__(type(material))
    for f in dataclasses.fields(material):
        value = getattr(material, f.name)
        literal = (isinstance(value, bool) or not isinstance(value, float | int)
                   or (isinstance(material, Nucleus) and f.name == "D1" and value == 0))
        if not literal:
            value = dolfinx.fem.Constant(mesh, dolfinx.default_scalar_type(value))
        object.__setattr__(proxy, f.name, value)
    return proxy


def _as_vector(f: Any) -> ufl.core.expr.Expr:
    if isinstance(f, ufl.core.expr.Expr):
        return f
    return ufl.as_vector([float(c) for c in f])


def _unit(f: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    return f / ufl.sqrt(ufl.dot(f, f))


class MixedFormulation:
    """Total potential of the tagged disc materials in a mixed u-p space, ready to compile.

    Args:
        mesh: 3D mesh (mm).
        cell_tags: cell tags; cells whose tag is not a key of ``materials`` contribute nothing.
        materials: cell tag -> material (``Annulus``, ``Nucleus``, ``BonyEndplate``). Tags that
            share an equal material are integrated by one kernel.
        fibres: for annulus tags, an object with ``fibre_1`` and ``fibre_2`` (e.g. the
            :class:`~spinefem.forms.fibres.FibreField`), or a pair; vector Functions, UFL vectors
            or 3-sequences. Normalised pointwise in the form.
        sector_coefficients: for annulus tags, a :class:`~spinefem.forms.sectors.SectorFields`,
            or a mapping annulus cell tag -> sector name (fields are then built from each tag's
            ``Annulus.sectors``; reachable as ``self.sectors``).
        element: ``"Q1P0"`` or ``"P2P1"``.
        quadrature_degree: quadrature degree of every integral (2 for Q1 hexahedra).
        jit_options: dolfinx JIT options (e.g. ``{"cache_dir": ...}``) used by :meth:`compile`
            (``timeout`` defaults to :data:`JIT_TIMEOUT_S`, ``cffi_extra_compile_args`` to
            :func:`kernel_compile_args` unless dolfinx's options files set them) and the
            diagnostics.

    Attributes: ``W``, ``w`` (current state), ``u``, ``p`` (UFL parts of w), ``F`` (UFL
    deformation gradient, a ufl.variable), ``swelling`` (Constant dT, degC), ``energy``,
    ``residual``, ``jacobian`` (UFL forms), ``dx`` (the tagged measure with the quadrature
    degree), ``sectors`` (SectorFields or None).

    Material numbers enter the forms as Constants: :meth:`set_material` changes them (and an
    annulus's sector table) without recompiling, as calibration needs; the swelling dT is the
    Constant ``swelling``.

    With Q1P0, the P0 pressure of cells outside ``materials`` is pinned to 0 by a -p^2/2 term so
    the tangent stays regular; displacement dofs touching only such cells need a Dirichlet
    condition from the caller.

    """

    def __init__(
        self,
        mesh: dolfinx.mesh.Mesh,
        cell_tags: dolfinx.mesh.MeshTags,
        materials: Mapping[int, Material],
        fibres: Any = None,
        sector_coefficients: SectorFields | Mapping[int, str] | None = None,
        element: str = "Q1P0",
        quadrature_degree: int = 2,
        jit_options: dict | None = None,
    ) -> None:
        materials = self._validate(mesh, materials, fibres, sector_coefficients, element,
                                   quadrature_degree)
        self.mesh = mesh
        self.cell_tags = cell_tags
        self.materials = materials
        self.element = element
        # wait up to 10 min for another process compiling the same form (dolfinx's default,
        # 10 s, fails when several runs or test sessions compile at once); faster kernels
        self.jit_options = _default_jit_options(jit_options)
        self.quadrature_degree = quadrature_degree
        cell = mesh.topology.cell_name()
        udeg, pdeg, pdisc = (1, 0, True) if element == "Q1P0" else (2, 1, False)
        Ue = basix.ufl.element("Lagrange", cell, udeg, shape=(3,))
        Pe = basix.ufl.element("Lagrange", cell, pdeg, discontinuous=pdisc)
        self.W = dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element([Ue, Pe]))
        self.w = dolfinx.fem.Function(self.W, name="w")
        self.u, self.p = ufl.split(self.w)
        self.swelling = dolfinx.fem.Constant(mesh, dolfinx.default_scalar_type(0.0))
        self.dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_tags,
                              metadata={"quadrature_degree": quadrature_degree})
        self.F = ufl.variable(ufl.Identity(3) + ufl.grad(self.u))

        annuli = {t: m for t, m in materials.items() if isinstance(m, Annulus)}
        annulus_tags = list(annuli)
        self.sectors: SectorFields | None = None
        self._fibres: tuple[ufl.core.expr.Expr, ufl.core.expr.Expr] | None = None
        if annulus_tags:
            if isinstance(sector_coefficients, SectorFields):
                self.sectors = sector_coefficients
            else:
                if sector_coefficients is None:
                    raise InputError(
                        f"annulus tags {annulus_tags} need sector_coefficients (tag -> sector)")
                tables = {t: annuli[t].sectors for t in annulus_tags}
                self.sectors = sector_fields(mesh, cell_tags,
                                             {t: sector_coefficients[t] for t in annulus_tags},
                                             tables)
            f1, f2 = ((fibres.fibre_1, fibres.fibre_2) if hasattr(fibres, "fibre_1")
                      else tuple(fibres))
            self._fibres = (_unit(_as_vector(f1)), _unit(_as_vector(f2)))

        # one integral per distinct material (equal frozen dataclasses share a kernel)
        self.groups: dict[Material, tuple[int, ...]] = {}
        for tag, mat in materials.items():
            self.groups[mat] = (*self.groups.get(mat, ()), tag)
        self._symbolic = {m: _symbolic(m, mesh) for m in self.groups}

        terms = [self._density(m) * self.dx(tags) for m, tags in self.groups.items()]
        Pi: ufl.Form = terms[0]
        for term in terms[1:]:
            Pi = Pi + term
        if element == "Q1P0":
            inactive = self._inactive_indicator()
            if inactive is not None:
                Pi += -0.5 * inactive * self.p**2 * self.dx
        self.energy: ufl.Form = Pi
        v = ufl.TestFunction(self.W)
        dw = ufl.TrialFunction(self.W)
        self.residual: ufl.Form = ufl.derivative(Pi, self.w, v)
        self.jacobian: ufl.Form = ufl.derivative(self.residual, self.w, dw)
        self._scalar_forms: dict[Any, dolfinx.fem.Form] = {}

    @staticmethod
    def _validate(
        mesh: dolfinx.mesh.Mesh,
        materials: Mapping[int, Material],
        fibres: Any,
        sector_coefficients: SectorFields | Mapping[int, str] | None,
        element: str,
        quadrature_degree: int,
    ) -> dict[int, Material]:
        if element not in ELEMENTS:
            raise InputError(f"element = {element!r} is not one of {', '.join(ELEMENTS)}")
        if isinstance(quadrature_degree, bool) or not isinstance(quadrature_degree, int) \
                or quadrature_degree < 1:
            raise InputError(f"quadrature_degree = {quadrature_degree!r} must be an int >= 1")
        if mesh.geometry.dim != 3 or mesh.topology.dim != 3:
            raise InputError("MixedFormulation needs a 3D mesh")
        if not materials:
            raise InputError("materials is empty: map at least one cell tag to a material")
        out: dict[int, Material] = {}
        for tag, mat in materials.items():
            if not isinstance(mat, Annulus | Nucleus | BonyEndplate):
                raise InputError(f"materials[{tag!r}] = {mat!r} is not a disc material")
            out[int(tag)] = mat
        annulus_tags = sorted(t for t, m in out.items() if isinstance(m, Annulus))
        if annulus_tags:
            if fibres is None:
                raise InputError(f"annulus tags {annulus_tags} need fibres (fibre_1, fibre_2)")
            if sector_coefficients is None:
                raise InputError(
                    f"annulus tags {annulus_tags} need sector_coefficients (tag -> sector)")
            known = (sector_coefficients.tag_sectors
                     if isinstance(sector_coefficients, SectorFields) else sector_coefficients)
            missing = [t for t in annulus_tags if t not in known]
            if missing:
                raise InputError(f"sector_coefficients has no sector for annulus tag(s) {missing}")
        return out

    def _density(self, material: Material, p: ufl.core.expr.Expr | None = None):
        p = self.p if p is None else p
        material = self._symbolic[material]
        if isinstance(material, Annulus):
            if self._fibres is None or self.sectors is None:
                raise RuntimeError("an annulus material without fibres or sector fields")
            return mixed_density(material, self.F, p, fibre_1=self._fibres[0],
                                 fibre_2=self._fibres[1], a1=self.sectors.a1, a2=self.sectors.a2)
        return mixed_density(material, self.F, p, dT=self.swelling)

    def _inactive_indicator(self) -> dolfinx.fem.Function | None:
        tdim = self.mesh.topology.dim
        imap = self.mesh.topology.index_map(tdim)
        active = np.zeros(imap.size_local + imap.num_ghosts, dtype=bool)
        for tag in self.materials:
            active[self.cell_tags.find(tag)] = True
        n_inactive = self.mesh.comm.allreduce(int(np.count_nonzero(~active[:imap.size_local])),
                                              op=MPI.SUM)
        if n_inactive == 0:
            return None
        log.info("pinning the P0 pressure of %d cells without a material to 0", n_inactive)
        Q = dolfinx.fem.functionspace(self.mesh, ("DG", 0))
        ind = dolfinx.fem.Function(Q, name="inactive")
        ind.x.array[Q.dofmap.list[:, 0]] = (~active).astype(ind.x.array.dtype)
        ind.x.scatter_forward()
        return ind

    def set_material(self, old: Material, new: Material) -> None:
        """Replace the parameters of every tag holding ``old`` by those of ``new``, in place.

        The forms stay compiled (the numbers are Constants). ``new`` must have the same type and
        structure (same booleans such as ``isochoric_fibres``; for the nucleus, D1 = 0 or not).
        An annulus's ``sectors`` table is written into the sector fields of its tags.
        """
        if old not in self.groups:
            raise InputError(f"set_material: {old!r} is not a material of this formulation")
        if _structure(new) != _structure(old):
            raise InputError(f"set_material: {type(new).__name__} {new!r} changes the form "
                             f"structure of {old!r}; build a new MixedFormulation")
        proxy = self._symbolic.pop(old)
        for f in dataclasses.fields(new):
            target = getattr(proxy, f.name)
            if isinstance(target, dolfinx.fem.Constant):
                target.value = getattr(new, f.name)
        tags = self.groups.pop(old)
        self.groups[new] = tags
        self._symbolic[new] = proxy
        for t in tags:
            self.materials[t] = new
        if isinstance(new, Annulus) and self.sectors is not None:
            annuli = {t: m for t, m in self.materials.items() if isinstance(m, Annulus)}
            tables = {t: (new.sectors if t in tags else annuli[t].sectors)
                      for t in self.sectors.tag_sectors if t in annuli}
            if set(tables) == set(self.sectors.tag_sectors):
                self.sectors.set(tables)
            else:
                log.warning("sector fields cover tags without an Annulus; a1/a2 not rewritten")

    # ---- compiled forms and diagnostics ---------------------------------------------------

    def compile(self, form_compiler_options: dict | None = None,
                jit_options: dict | None = None) -> CompiledForms:
        """JIT-compile energy, residual and tangent (``dolfinx.fem.form``); collective."""
        kw: dict[str, Any] = {
            "form_compiler_options": form_compiler_options,
            "jit_options": self.jit_options if jit_options is None else jit_options}
        return CompiledForms(dolfinx.fem.form(self.energy, **kw),
                             dolfinx.fem.form(self.residual, **kw),
                             dolfinx.fem.form(self.jacobian, **kw))

    def _assemble(self, key: Any, make) -> float:
        form = self._scalar_forms.get(key)
        if form is None:
            form = self._scalar_forms[key] = dolfinx.fem.form(make(),
                                                              jit_options=self.jit_options)
        return self.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    def _tags(self, tags: Sequence[int] | None) -> tuple[int, ...]:
        tags = tuple(sorted(self.materials if tags is None else (int(t) for t in tags)))
        unknown = [t for t in tags if t not in self.materials]
        if unknown or not tags:
            raise InputError(f"cell tags {unknown or list(tags)} have no material")
        return tags

    def energy_value(self) -> float:
        """Return Pi(u, p) at the current state ``w`` (N mm), summed over ranks."""
        return self._assemble("energy", lambda: self.energy)

    def volume(self, tags: Sequence[int] | None = None, current: bool = True) -> float:
        """Return the current (int J dX) or reference volume (mm^3) of ``tags`` (default all)."""
        tags = self._tags(tags)
        J = ufl.det(self.F)
        return self._assemble(("volume", tags, current),
                              lambda: (J if current else 1.0) * self.dx(tags))

    def cauchy_stress(self, tag: int) -> ufl.core.expr.Expr:
        """Return the Cauchy stress sigma = (1/J) d psi/dF F^T (MPa) of the material at ``tag``."""
        (tag,) = self._tags([tag])
        P = ufl.diff(self._density(self.materials[tag]), self.F)
        return P * self.F.T / ufl.det(self.F)

    def hydrostatic_pressure(self, tags: Sequence[int]) -> float:
        """Return the volume average of -tr(sigma)/3 (MPa, compression positive) over ``tags``.

        Averaged over the current volume: int -tr(P F^T)/3 dX / int J dX (the J of the Cauchy
        stress cancels). Collective; the result is the same on every rank.
        """
        tags = self._tags(tags)

        def numerator():
            total = 0
            for mat, group in self.groups.items():
                sel = tuple(t for t in group if t in tags)
                if sel:
                    P = ufl.diff(self._density(mat), self.F)
                    total += -ufl.tr(P * self.F.T) / 3 * self.dx(sel)
            return total

        num = self._assemble(("pressure", tags), numerator)
        return num / self.volume(tags, current=True)


__all__ = ["ELEMENTS", "CompiledForms", "MixedFormulation", "mixed_density"]
