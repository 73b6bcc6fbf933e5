"""Ligament laws: tension-only force-length laws of a whole ligament, and their data sets.

Units: mm, N, MPa; energies in N*mm. Every ligament law maps the current length ``l`` of a fibre
(mm) and its geometric reference length ``L`` (the insertion distance in the reference
configuration, mm) to the fibre force F(l) >= 0 (N) and its derivative dF/dl (N/mm). Each law has
a slack length l0 = L (1 + reference_strain) (or, for the table, L + first table elongation);
F = 0 and dF/dl = 0 for l <= l0 (tension only).

Laws (frozen dataclasses; parameters are fields with unit/source/bounds metadata):

- :class:`ToeRegionLaw`, Remus et al. 2021 (Blankevoort type), e = (l - l0)/l0, et = transition:
  F = n k e^2 / (2 et) for 0 < e < et;  F = n k (e - et/2) for e >= et  (C1).
- :class:`BilinearLaw`, e = (l - l0)/l0: F = E_small A e for 0 < e < et;
  F = A (E_small et + E_large (e - et)) for e >= et (continuous force, tangent jumps at et).
- :class:`TabulatedLaw`: piecewise-linear F(delta), delta = l - L, zero below the first table
  point (the slack elongation), extrapolated with the last segment's slope.
- :class:`PintarLaw`, d = l - l0 (mm): F = k d (linear), or with a toe of length dt:
  F = k d^2/(2 dt) for 0 < d < dt, F = k (d - dt/2) beyond (C1).

Default data set: ``pintar1992_curves``, the set of the step-wise calibration. Each ligament is the
mean whole-ligament force-elongation curve of Pintar et al. 1992 (Fig. 1, L4-S1 group, both
levels), a :class:`TabulatedLaw` from (0, 0) through a quadratic toe (zero stiffness at zero
elongation: the crimped collagen straightening) to the mean at 20 % of the failure elongation, then
the means at 40, 60 and 80 % and the failure point. It starts at the geometric length, or after an
in situ slack (``slack_<NAME>``: the ISL's and SSL's positive, the LF's, ALL's and PLL's negative
for a pre-tension); the calibration scales each curve only within its corridor, mean +- 2 SD where
measured (:func:`corridor_scale_bounds`). The intertransverse ligament, which Pintar did not test,
takes the linear stiffness of Chazal et al. 1985 (50 N/mm, both levels), from its geometric length
or a pre-tension (``slack_ITL`` < 0). The other sets: ``remus2021`` (the toe-region parameters of
an open lumbosacral model, fitted as a whole, per level, with a CL), ``pintar1992`` (the linear
stiffnesses per level, no CL) and ``bilinear`` (level-independent moduli). :class:`LigamentOptions`
(a config section) picks the data set, a calibration force factor per ligament and the slacks.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import importlib.resources
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from spinefem.errors import InputError
from spinefem.names import LEVELS
from spinefem.parameters import check, param, validate

log = logging.getLogger(__name__)

LIGAMENT_NAMES: tuple[str, ...] = ("ALL", "PLL", "LF", "CL", "ISL", "SSL", "ITL")
DATASETS: tuple[str, ...] = ("remus2021", "pintar1992_curves", "bilinear", "pintar1992")
DEFAULT_DATASET = "pintar1992_curves"

_REMUS = "Remus et al. 2021 PLoS ONE (ArtiSynth lumbosacral model)"
_BILINEAR = "BMC Musculoskelet Disord 2013;14:220 Table 1 (Goel/Shirazi-Adl)"
_PINTAR = "Pintar et al. 1992 J Biomech 25:1351 (via AnyBody AMMR)"
_PINTAR_CURVES = "Pintar et al. 1992 J Biomech 25:1351, Fig. 1 (mean curves, L4-S1 group)"
#: Width of the ligament corridors in standard deviations (mean +- CORRIDOR_SDS SD).
CORRIDOR_SDS = 2.0


# ----------------------------------------------------------------------------------------------
# 1-D shapes, vectorised over numpy arrays


def toe_linear(s: ArrayLike, k: ArrayLike, st: ArrayLike
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quadratic toe then linear, zero for s <= 0: returns (F, dF/ds, int_0^s F ds).

    F = k s^2 / (2 st) for 0 < s < st;  F = k (s - st/2) for s >= st;  st = 0 gives F = k s.
    F and dF/ds are continuous (C1) at s = 0 and s = st. k and st may be arrays (broadcast).
    """
    s = np.asarray(s, dtype=float)
    k, st = np.asarray(k, dtype=float), np.asarray(st, dtype=float)
    sp = np.maximum(s, 0.0)
    toe = sp < st  # never true where st = 0
    st1 = np.where(st > 0.0, st, 1.0)
    f = np.where(toe, k * sp**2 / (2.0 * st1), k * (sp - 0.5 * st))
    df = np.where(s > 0.0, np.where(toe, k * sp / st1, k), 0.0)
    u_lin = k * st**2 / 6.0 + k * (0.5 * (sp**2 - st**2) - 0.5 * st * (sp - st))
    u = np.where(toe, k * sp**3 / (6.0 * st1), u_lin)
    return f, df, u


def piecewise_linear(
    s: np.ndarray, breaks: np.ndarray, values: np.ndarray, last_slope: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piecewise-linear F(s) through (breaks, values), zero below breaks[0]: (F, dF/ds, int F).

    Beyond the last break F continues with ``last_slope``. values[0] must be 0 (continuity at the
    first break). The energy is int_{breaks[0]}^s F ds. At an inner break the right-hand slope is
    used; at and below breaks[0] force and slope are zero.
    """
    s = np.asarray(s, dtype=float)
    b = np.asarray(breaks, dtype=float)
    v = np.asarray(values, dtype=float)
    slopes = np.append(np.diff(v) / np.diff(b), last_slope)
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(b))))
    idx = np.searchsorted(b, s, side="right") - 1
    active = s > b[0]  # zero force and zero stiffness at and below the slack point
    i = np.clip(idx, 0, len(b) - 1)
    ds = s - b[i]
    f = np.where(active, v[i] + slopes[i] * ds, 0.0)
    df = np.where(active, slopes[i], 0.0)
    u = np.where(active, cum[i] + v[i] * ds + 0.5 * slopes[i] * ds**2, 0.0)
    return f, df, u


# ----------------------------------------------------------------------------------------------
# laws


@runtime_checkable
class LigamentLaw(Protocol):
    """A tension-only force-length law of a ligament (whole ligament, all fibres together)."""

    def slack_length(self, reference_length: np.ndarray) -> np.ndarray:
        """Length (mm) below which the force is zero."""
        ...

    def force(
        self, length: np.ndarray, reference_length: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force F (N) and dF/dl (N/mm) at the current length (mm)."""
        ...

    def energy(self, length: np.ndarray, reference_length: np.ndarray) -> np.ndarray:
        """Stored energy int_{l0}^{l} F dl (N*mm)."""
        ...


class _StrainLaw:
    """Shared parts of laws written in the strain e = (l - l0)/l0, l0 = L (1 + reference_strain)."""

    reference_strain: float

    def slack_length(self, reference_length: np.ndarray) -> np.ndarray:
        """l0 = L (1 + reference_strain) (mm)."""
        return np.asarray(reference_length, dtype=float) * (1.0 + self.reference_strain)

    def _shape(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def force(
        self, length: np.ndarray, reference_length: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force (N) and dF/dl (N/mm)."""
        l0 = self.slack_length(reference_length)
        f, dfde, _ = self._shape((np.asarray(length, dtype=float) - l0) / l0)
        return f, dfde / l0

    def energy(self, length: np.ndarray, reference_length: np.ndarray) -> np.ndarray:
        """int_{l0}^{l} F dl = l0 int_0^e F de (N*mm)."""
        l0 = self.slack_length(reference_length)
        _, _, u = self._shape((np.asarray(length, dtype=float) - l0) / l0)
        return l0 * u


@dataclass(frozen=True)
class ToeRegionLaw(_StrainLaw):
    """Remus et al. 2021 / Blankevoort toe-region law, per spring times ``springs`` springs.

    e = (l - l0)/l0, l0 = L (1 + reference_strain), et = transition_strain:
    F = springs k e^2/(2 et) for 0 < e < et (= 0.25 k e^2/(et/2) per spring);
    F = springs k (e - et/2) for e >= et; F = 0 for e <= 0.
    Defaults: ALL at L4-L5 of Remus 2021.
    """

    k: float = param(485.0, "N", _REMUS + "; N per unit strain, per spring", (0.0, math.inf))
    transition_strain: float = param(0.08, "-", _REMUS, (0.0, 10.0))
    reference_strain: float = param(-0.03, "-", _REMUS, (-0.9, 10.0))
    springs: int = param(9, "-", _REMUS + "; parallel springs", (1, 100000))

    def __post_init__(self) -> None:
        validate(self)

    def _shape(self, e):
        f, df, u = toe_linear(e, self.k, self.transition_strain)
        return self.springs * f, self.springs * df, self.springs * u

    @classmethod
    def remus2021(cls, ligament: str, level: str) -> ToeRegionLaw:
        """Calibrated parameters of Remus et al. 2021 for ``ligament`` at ``level``."""
        return _lookup(load_toe_region_laws(), (ligament, level), "remus2021")


@dataclass(frozen=True)
class BilinearLaw(_StrainLaw):
    """Bilinear modulus law: F = E A e with E switching from E_small to E_large at et.

    e = (l - l0)/l0, l0 = L (1 + reference_strain); the force is continuous at the transition:
    F = E_small A e for 0 < e < et;  F = A (E_small et + E_large (e - et)) for e >= et.
    Defaults: ALL of the bilinear data set.
    """

    E_small: float = param(7.8, "MPa", _BILINEAR, (0.0, math.inf))
    transition_strain: float = param(0.12, "-", _BILINEAR, (0.0, 10.0))
    E_large: float = param(20.0, "MPa", _BILINEAR, (0.0, math.inf))
    area: float = param(63.7, "mm^2", _BILINEAR, (0.0, math.inf))
    reference_strain: float = param(0.0, "-", "none (geometric length is slack)", (-0.9, 10.0))

    def __post_init__(self) -> None:
        validate(self)

    def _shape(self, e):
        a, et = self.area, self.transition_strain
        if et > 0.0:
            return piecewise_linear(e, np.array([0.0, et]), np.array([0.0, self.E_small * a * et]),
                                    self.E_large * a)
        return piecewise_linear(e, np.array([0.0]), np.array([0.0]), self.E_large * a)

    @classmethod
    def from_dataset(cls, ligament: str) -> BilinearLaw:
        """Bilinear moduli and area of ``ligament`` (the same at every level)."""
        return _lookup(load_bilinear_laws(), ligament, "bilinear")


@dataclass(frozen=True)
class PintarLaw:
    """Linear stiffness above slack (Pintar et al. 1992), optionally with a quadratic toe.

    d = l - l0 (mm), l0 = L (1 + reference_strain) + slack, dt = toe_elongation:
    F = k d for d > 0 (dt = 0);  with a toe: F = k d^2/(2 dt) for 0 < d < dt, k (d - dt/2) beyond.
    Defaults: ALL at L4-L5 of Pintar 1992.
    """

    stiffness: float = param(40.5, "N/mm", _PINTAR, (0.0, math.inf))
    toe_elongation: float = param(0.0, "mm", "none (0 = linear law)", (0.0, math.inf))
    reference_strain: float = param(0.0, "-", "none (geometric length is slack)", (-0.9, 10.0))
    slack: float = param(0.0, "mm", "none (0: the slack length is L (1 + reference_strain))",
                         (-math.inf, math.inf),
                         doc="in situ slack added to the slack length; negative: a pre-tension")

    def __post_init__(self) -> None:
        validate(self)

    def slack_length(self, reference_length: np.ndarray) -> np.ndarray:
        """l0 = L (1 + reference_strain) + slack (mm)."""
        l0 = np.asarray(reference_length, dtype=float) * (1.0 + self.reference_strain)
        return l0 + self.slack if self.slack else l0

    def force(self, length: np.ndarray, reference_length: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Force (N) and dF/dl (N/mm)."""
        d = np.asarray(length, dtype=float) - self.slack_length(reference_length)
        f, df, _ = toe_linear(d, self.stiffness, self.toe_elongation)
        return f, df

    def energy(self, length: np.ndarray, reference_length: np.ndarray) -> np.ndarray:
        """int_{l0}^{l} F dl (N*mm)."""
        d = np.asarray(length, dtype=float) - self.slack_length(reference_length)
        return toe_linear(d, self.stiffness, self.toe_elongation)[2]

    @classmethod
    def pintar1992(cls, ligament: str, level: str, toe_elongation: float = 0.0) -> PintarLaw:
        """Pintar 1992 stiffness of ``ligament`` at ``level`` (no CL in that data set)."""
        law = _lookup(load_pintar_laws(), (ligament, level), "pintar1992")
        return dataclasses.replace(law, toe_elongation=toe_elongation)


@dataclass(frozen=True)
class TabulatedLaw:
    """Piecewise-linear force-elongation table, delta = l - L (mm), zero below the slack point.

    The first point (elongation[0], 0) is the slack point; force must start at 0 and not
    decrease, elongations must increase strictly. Beyond the last point the last slope continues.
    """

    elongation: tuple[float, ...] = param((0.0, 1.0, 2.0), "mm", "user table", (-math.inf,
                                                                              math.inf))
    force_values: tuple[float, ...] = param((0.0, 10.0, 40.0), "N", "user table", (0.0,
                                                                                  math.inf))

    def __post_init__(self) -> None:
        object.__setattr__(self, "elongation", tuple(float(x) for x in self.elongation))
        object.__setattr__(self, "force_values", tuple(float(x) for x in self.force_values))
        validate(self)
        d, f = np.array(self.elongation), np.array(self.force_values)
        if len(d) < 2 or len(d) != len(f):
            raise InputError(
                f"TabulatedLaw: elongation and force_values need the same length >= 2, got "
                f"{len(d)} and {len(f)}"
            )
        if np.any(np.diff(d) <= 0.0):
            raise InputError(f"TabulatedLaw.elongation = {self.elongation} must increase strictly")
        if f[0] != 0.0:
            raise InputError(f"TabulatedLaw.force_values[0] = {f[0]} must be 0 (slack point)")
        if np.any(np.diff(f) < 0.0):
            raise InputError(f"TabulatedLaw.force_values = {self.force_values} must not decrease")

    def slack_length(self, reference_length: np.ndarray) -> np.ndarray:
        """l0 = L + elongation[0] (mm)."""
        return np.asarray(reference_length, dtype=float) + self.elongation[0]

    def _eval(self, length, reference_length):
        d = np.asarray(length, dtype=float) - np.asarray(reference_length, dtype=float)
        b, v = np.array(self.elongation), np.array(self.force_values)
        return piecewise_linear(d, b, v, (v[-1] - v[-2]) / (b[-1] - b[-2]))

    def force(self, length: np.ndarray, reference_length: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Force (N) and dF/dl (N/mm)."""
        f, df, _ = self._eval(length, reference_length)
        return f, df

    def energy(self, length: np.ndarray, reference_length: np.ndarray) -> np.ndarray:
        """int_{l0}^{l} F dl (N*mm)."""
        return self._eval(length, reference_length)[2]


# ----------------------------------------------------------------------------------------------
# data sets


def _read_csv(name: str) -> list[dict[str, str]]:
    text = importlib.resources.files("spinefem").joinpath("data", name).read_text()
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    return list(csv.DictReader(rows))


@functools.cache
def load_toe_region_laws() -> dict[tuple[str, str], ToeRegionLaw]:
    """All Remus 2021 toe-region laws by (ligament, level)."""
    out = {}
    for r in _read_csv("ligaments_toe_region_remus2021.csv"):
        out[(r["ligament"], r["level"])] = ToeRegionLaw(
            k=float(r["k_N"]), transition_strain=float(r["transition_strain"]),
            reference_strain=float(r["reference_strain"]), springs=int(r["springs"]))
    log.debug("read %d toe-region ligament laws", len(out))
    return out


@functools.cache
def load_bilinear_laws() -> dict[str, BilinearLaw]:
    """All bilinear modulus laws by ligament (level-independent)."""
    out = {}
    for r in _read_csv("ligaments_bilinear_moduli.csv"):
        out[r["ligament"]] = BilinearLaw(
            E_small=float(r["E_small_MPa"]), transition_strain=float(r["transition_strain"]),
            E_large=float(r["E_large_MPa"]), area=float(r["area_mm2"]))
    return out


@functools.cache
def load_pintar_laws() -> dict[tuple[str, str], PintarLaw]:
    """All Pintar 1992 linear laws by (ligament, level) (no CL)."""
    out = {}
    for r in _read_csv("ligaments_pintar1992.csv"):
        out[(r["ligament"], r["level"])] = PintarLaw(
            stiffness=float(r["stiffness_N_per_mm"]))
    return out


@functools.cache
def pintar1992_measurements() -> dict[tuple[str, str], tuple[float, float]]:
    """Pintar 1992 by (ligament, level): (stiffness N/mm, elongation at failure mm).

    The failure elongation is the failure strain times the data set's reference length.
    """
    return {(r["ligament"], r["level"]): (float(r["stiffness_N_per_mm"]),
                                          float(r["failure_strain"])
                                          * float(r["reference_length_mm"]))
            for r in _read_csv("ligaments_pintar1992.csv")}


def _lookup(table: Mapping, key, dataset: str):
    try:
        return table[key]
    except KeyError:
        raise InputError(
            f"ligament data set {dataset!r} has no entry {key!r}; available: {sorted(table)}"
        ) from None


#: Points of the toe region below the first measured point of a Pintar curve.
TOE_POINTS = 8


def toe_points(d1: float, f1: float, n: int = TOE_POINTS) -> tuple[list[float], list[float]]:
    """The toe region F = f1 (d/d1)^2 on 0 < d < d1, as ``n`` chords (elongations, forces).

    Whole ligaments stiffen from zero as their crimped collagen straightens; the curve of
    Pintar et al. 1992 is given from 20 % of the failure elongation on, where the toe has ended.
    The quadratic toe starts with zero stiffness and reaches the first measured point.
    """
    d = [d1 * i / n for i in range(n + 1)]
    return d, [f1 * (x / d1) ** 2 for x in d]


@functools.cache
def load_pintar_curves() -> dict[str, TabulatedLaw]:
    """The mean Pintar 1992 curves of ALL, PLL, LF, CL, ISL and SSL as tabulated laws.

    (0, 0), a quadratic toe to the mean at 20 % of the failure elongation
    (:func:`toe_points`), the means at 40-80 % and the failure point.
    """
    from spinefem.io.reference import pintar_corridors

    out = {}
    for name, c in pintar_corridors().items():
        d, f = toe_points(c.elongation_mm[0], c.force_N[0])
        out[name] = TabulatedLaw(elongation=(*d, *c.elongation_mm[1:], c.failure_elongation_mm),
                                 force_values=(*f, *c.force_N[1:], c.failure_force_N))
    return out


def corridor_scale_bounds(ligament: str, sds: float = CORRIDOR_SDS) -> tuple[float, float]:
    """Force factors that keep the mean Pintar curve of ``ligament`` within its corridor.

    A factor s keeps s F_mean(d_j) within F_mean(d_j) +- sds SD_j at every measured point j:
    s in [max_j (1 - sds SD_j / F_j), min_j (1 + sds SD_j / F_j)]. The intertransverse ligament
    has no corridor: a factor of 2 either way around Chazal's stiffness.
    """
    from spinefem.io.reference import pintar_corridors

    corridors = pintar_corridors()
    if ligament not in corridors:
        return 0.5, 2.0
    c = corridors[ligament]
    rel = [sd / f for f, sd in zip(c.force_N, c.force_sd_N, strict=True)]
    return max(0.0, 1.0 - sds * min(rel)), 1.0 + sds * min(rel)


def default_law(ligament: str, level: str, dataset: str = DEFAULT_DATASET) -> LigamentLaw:
    """The law of ``ligament`` at ``level`` from ``dataset`` (default :data:`DEFAULT_DATASET`)."""
    if dataset == "pintar1992_curves":
        if level not in LEVELS:
            raise InputError(f"ligament level {level!r} unknown; expected one of {LEVELS}")
        curves = load_pintar_curves()
        if ligament in curves:
            return curves[ligament]
        return PintarLaw.pintar1992(ligament, level)
    if dataset == "remus2021":
        return ToeRegionLaw.remus2021(ligament, level)
    if dataset == "bilinear":
        if level not in LEVELS:
            raise InputError(f"ligament level {level!r} unknown; expected one of {LEVELS}")
        return BilinearLaw.from_dataset(ligament)
    if dataset == "pintar1992":
        return PintarLaw.pintar1992(ligament, level)
    raise InputError(f"ligament dataset = {dataset!r} unknown; expected one of {DATASETS}")


def scale_law(law: LigamentLaw, factor: float) -> LigamentLaw:
    """The law with its force multiplied by ``factor`` >= 0 at every length (calibration).

    Scales k (toe region), area (bilinear), stiffness (Pintar) or the table forces.
    """
    check("ligament force scale", factor, float, {"bounds": (0.0, math.inf)})
    if isinstance(law, ToeRegionLaw):
        return dataclasses.replace(law, k=law.k * factor)
    if isinstance(law, BilinearLaw):
        return dataclasses.replace(law, area=law.area * factor)
    if isinstance(law, PintarLaw):
        return dataclasses.replace(law, stiffness=law.stiffness * factor)
    if isinstance(law, TabulatedLaw):
        return dataclasses.replace(law, force_values=tuple(f * factor for f in law.force_values))
    raise InputError(f"cannot scale a ligament law of type {type(law).__name__}")


_SCALE = "calibration factor on the data set's force (1 = as published)"
_SLACK = ("calibration parameter: Pintar's curves start at the taut length of the isolated "
          "bone-ligament-bone preparation, while in the segment the posterior ligaments may be "
          "lax in the neutral posture; bounded by the first measured elongation, 20 % of "
          "failure (spinefem.calibration.parameters)")
_SLACK_DOC = ("elongation (mm) from the geometric length to where the tabulated curve starts; "
              "the curve itself is unchanged (pintar1992_curves only)")


def _pretension(why: str) -> Any:
    """The field of an in situ slack that may be negative: a pre-tension.

    ``why``: why the ligament is in tension in the neutral posture.
    """
    return param(0.0, "mm", f"calibration parameter: {why}; bounded by minus the first "
                 "measured elongation, 20 % of failure (spinefem.calibration.parameters)",
                 (-math.inf, math.inf), doc=_SLACK_DOC + "; negative: a pre-tension")


@dataclass(frozen=True)
class LigamentOptions:
    """Which data set gives the ligament laws, and a calibration force factor per ligament."""

    dataset: str = param(DEFAULT_DATASET, "-", "spinefem: pintar1992_curves, the measured curves "
                         "the step-wise calibration keeps in their corridors (the shipped "
                         "calibration's set)",
                         choices=DATASETS)
    scale_ALL: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    scale_PLL: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    scale_LF: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    scale_CL: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    scale_ISL: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    scale_SSL: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    scale_ITL: float = param(1.0, "-", _SCALE, (0.0, math.inf))
    reference_strain_scale_CL: float = param(
        1.0, "-", "calibration factor on the data set's reference strain of the capsular "
        "ligaments (1 = as published; Remus 2021 gives 0.55 for the capsule fibres of their "
        "model, longer than this model's fibres across the joint, which with it never tighten "
        "within the facet motion)", (-2.0, 10.0),
        doc="slack of the CL fibres: l0 = L (1 + factor x reference_strain), L the geometric "
        "length")
    slack_LF: float = _pretension(
        "the ligamentum flavum is under tension in the neutral posture (Nachemson & Evans "
        "1968, J Biomech 1:211)")
    slack_ALL: float = _pretension(
        "Heuer et al. 2007's specimens moved their neutral towards extension when the ALL was "
        "cut, so it was under tension in the neutral posture (a flexion moment)")
    slack_PLL: float = _pretension(
        "Heuer et al. 2007's specimens moved their neutral towards flexion when the PLL was "
        "cut, so it was under tension in the neutral posture (an extension moment)")
    slack_ITL: float = param(
        0.0, "mm", "calibration parameter: Heuer et al. 2007's specimens moved their neutral "
        "towards flexion when the vertebral arches, with the transverse processes, were cut, so "
        "the arches held a posterior tension in the neutral posture (an extension moment), "
        "taken by the intertransverse ligament; bounded by minus 20 % of its failure elongation "
        "(Chazal et al. 1985; spinefem.calibration.parameters)", (-math.inf, math.inf),
        doc="elongation (mm) from the geometric length to where the linear law starts; "
        "negative: a pre-tension (pintar1992_curves only)")
    slack_ISL: float = param(0.0, "mm", _SLACK, (0.0, math.inf), doc=_SLACK_DOC)
    slack_SSL: float = param(0.0, "mm", _SLACK, (0.0, math.inf), doc=_SLACK_DOC)

    def __post_init__(self) -> None:
        validate(self)

    def law(self, ligament: str, level: str, pretension: float = 1.0) -> LigamentLaw:
        """The (scaled) law of ``ligament`` at ``level`` from the chosen data set.

        ``pretension`` in [0, 1] scales a negative slack (a pre-tension) only: the swelling
        pre-step ramps the pre-tensions with the swelling from an unloaded start
        (:func:`spinefem.loading.swelling.swell`); 1 is the configured law.
        """
        if not 0.0 <= pretension <= 1.0:
            raise ValueError(f"pretension = {pretension!r} must be in [0, 1]")
        if ligament not in LIGAMENT_NAMES:
            raise InputError(f"ligament {ligament!r} unknown; expected one of {LIGAMENT_NAMES}")
        law = default_law(ligament, level, self.dataset)
        if ligament == "CL" and self.reference_strain_scale_CL != 1.0:
            if not isinstance(law, ToeRegionLaw | BilinearLaw | PintarLaw):
                raise InputError(f"ligaments.reference_strain_scale_CL: the {self.dataset} law "
                                 "of CL has no reference strain; keep the factor at 1")
            law = dataclasses.replace(
                law, reference_strain=self.reference_strain_scale_CL * law.reference_strain)
        slack = getattr(self, f"slack_{ligament}", 0.0)
        if slack < 0.0:
            slack *= pretension
        if slack:
            if self.dataset != "pintar1992_curves":
                raise InputError(f"ligaments.slack_{ligament} = {slack!r}: only the laws of "
                                 "dataset = 'pintar1992_curves' take a slack; set it to 0 or "
                                 "choose that data set")
            if isinstance(law, TabulatedLaw):
                law = dataclasses.replace(law, elongation=tuple(e + slack
                                                                for e in law.elongation))
            else:  # the intertransverse ligament's linear law (Chazal et al. 1985)
                assert isinstance(law, PintarLaw)
                law = dataclasses.replace(law, slack=slack)
        return scale_law(law, getattr(self, f"scale_{ligament}"))
