"""One configuration schema: TOML files over embedded defaults, every value with unit and source.

The schema *is* the tree of frozen dataclasses rooted at :class:`ModelConfig`. Every leaf is a
dataclass field whose metadata carries

- ``unit``: the unit of the value (``"-"`` if dimensionless), in spinefem's mm-N-MPa-s system;
- ``source``: where the default comes from (a citation, or the design note that set it);
- ``bounds``: an inclusive ``(low, high)`` range for numbers (``math.inf`` for open ends);
- ``choices``: the allowed strings, for string fields.

Defaults therefore live in exactly one place (the dataclass that uses them), shared by the
library and the command line. A TOML file overrides any subset::

    [mesh]
    refine = 2

    [materials.annulus]
    c1 = 0.02

Unknown keys, wrong types and out-of-range values raise :class:`spinefem.errors.InputError` with
one line naming the dotted key, e.g. ``config: materials.annulus.c1 = -1.0: must be >= 0 MPa
(allowed range [0, inf] MPa)`` (the rules: :mod:`spinefem.parameters`).
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinefem.errors import InputError
from spinefem.forms.materials import Annulus, BonyEndplate, Nucleus
from spinefem.geometry.anatomy import SegmentAnatomy
from spinefem.geometry.grid import MeshDivisions
from spinefem.mechanics.facets import FacetLaw
from spinefem.mechanics.ligaments import LigamentOptions
from spinefem.mechanics.solver import SolverParameters
from spinefem.parameters import check, format_key, param, validate

__all__ = [
    "FacetSprings",
    "Facets",
    "Materials",
    "MeshOptions",
    "ModelConfig",
    "Swelling",
    "config_to_dict",
    "describe",
    "load_config",
    "param",
    "parse_config",
]


@dataclass(frozen=True)
class MeshOptions:
    """Discretisation of the discs."""

    refine: int = param(1, "-", "spinefem: 8 radial x 8 height annulus divisions at refine 1, "
                        "the seed paper's converged mesh", bounds=(1, 8),
                        doc="multiplies every mesh division")
    element: str = param("Q1P0", "-", "spinefem: Q1/P0 mixed hexahedra, the analogue of C3D8H",
                         choices=("Q1P0", "P2P1"), doc="displacement/pressure element pair")
    quadrature_degree: int = param(2, "-", "spinefem: exact enough for Q1 hexahedra; bounded "
                                   "because exp/conditional terms defeat UFL's estimate",
                                   bounds=(1, 8))
    divisions: MeshDivisions = field(default_factory=MeshDivisions)

    def __post_init__(self) -> None:
        validate(self)


_FACET_SOURCE = ("calibration parameter (the seed paper tuned five facet springs per level, "
                 "each for one motion, to ROM curves); starting value")
_GAP_SOURCE = ("calibration parameter (the seed paper represented the gap of each facet spring "
               "by its force-displacement curve); starting value 0: the anatomy's facet_gap")
_GAP_DOC = ("change of this spring's initial gap from the anatomy's facet_gap (mm; negative: "
            "the spring touches earlier)")


#: The five facet springs of a joint, each tuned for one motion (see geometry.landmarks).
FACET_SPRING_LABELS = ("compression", "extension", "shear", "axial", "lateral")


@dataclass(frozen=True)
class FacetSprings:
    """The five facet contact springs of one level (each side alike).

    Force F = k d^2/(2 dt) for 0 < d < dt and k (d - dt/2) beyond, d the penetration after the
    initial gap has closed (:class:`spinefem.mechanics.facets.FacetLaw`); k per spring label (N/mm).
    """

    compression: float = param(200.0, "N/mm", _FACET_SOURCE, bounds=(0.0, 1e6))
    extension: float = param(200.0, "N/mm", _FACET_SOURCE, bounds=(0.0, 1e6))
    shear: float = param(200.0, "N/mm", _FACET_SOURCE, bounds=(0.0, 1e6))
    axial: float = param(200.0, "N/mm", _FACET_SOURCE, bounds=(0.0, 1e6))
    lateral: float = param(200.0, "N/mm", _FACET_SOURCE, bounds=(0.0, 1e6))
    transition: float = param(0.2, "mm", _FACET_SOURCE, bounds=(1e-6, 10.0),
                              doc="penetration over which the spring force rises smoothly")
    gap_offset_compression: float = param(0.0, "mm", _GAP_SOURCE, bounds=(-5.0, 5.0),
                                          doc=_GAP_DOC)
    gap_offset_extension: float = param(0.0, "mm", _GAP_SOURCE, bounds=(-5.0, 5.0),
                                        doc=_GAP_DOC)
    gap_offset_shear: float = param(0.0, "mm", _GAP_SOURCE, bounds=(-5.0, 5.0), doc=_GAP_DOC)
    gap_offset_axial: float = param(0.0, "mm", _GAP_SOURCE, bounds=(-5.0, 5.0), doc=_GAP_DOC)
    gap_offset_lateral: float = param(0.0, "mm", _GAP_SOURCE, bounds=(-5.0, 5.0), doc=_GAP_DOC)

    def __post_init__(self) -> None:
        validate(self)

    def law(self, label: str, gap: float, where: str = "facets") -> FacetLaw:
        """The law of the spring tuned for ``label``; ``gap`` (mm) the anatomy's facet gap.

        The spring's own gap is ``gap + gap_offset_<label>``; it must not be negative
        (``where`` names the configuration table in the error).
        """
        offset = getattr(self, f"gap_offset_{label}")
        if gap + offset < 0.0:
            raise InputError(f"{where}.gap_offset_{label} = {offset:g} mm makes the gap of the "
                             f"{label} spring negative (facet gap {gap:g} mm): use an offset "
                             f">= {-gap:g}")
        return FacetLaw(stiffness=getattr(self, label), transition=self.transition,
                        gap=gap + offset)


@dataclass(frozen=True)
class Facets:
    """Facet springs per level (L5-S1 calibrated separately in the seed paper)."""

    l4_l5: FacetSprings = field(default_factory=FacetSprings)
    l5_s1: FacetSprings = field(default_factory=FacetSprings)

    def __post_init__(self) -> None:
        validate(self)

    def level(self, level: str) -> FacetSprings:
        """The springs of ``level`` ("L4-L5" or "L5-S1")."""
        return getattr(self, level.lower().replace("-", "_"))


@dataclass(frozen=True)
class Materials:
    """Disc materials (one set for both levels, as in the seed paper) and fibre angles."""

    annulus: Annulus = field(default_factory=Annulus)
    nucleus: Nucleus = field(default_factory=Nucleus)
    endplate: BonyEndplate = field(default_factory=BonyEndplate)
    alpha_outer_deg: float = param(25.0, "deg", "seed paper 2.2 (after Schmidt et al. 2007): "
                                   "fibre angle on the outer annulus boundary", bounds=(0.0, 90.0))
    alpha_inner_deg: float = param(46.0, "deg", "seed paper 2.2: fibre angle on the inner "
                                   "annulus boundary", bounds=(0.0, 90.0))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Swelling:
    """The swelling pre-step (the seed paper's temperature step) before every study."""

    dT: float = param(0.01, "degC", "spinefem: starting value, to be calibrated to the unloaded "
                      "pressure of about 0.1 MPa (Wilke et al. 1999)", bounds=(0.0, 1.0),
                      doc="temperature change of the nucleus; growth stretch 1 + alpha dT")
    increment: float = param(1.0, "-", "spinefem default: the intact L4-S1 (default mesh) swelled "
                             "in one increment of 6 Newton iterations, against 7 increments and "
                             "36 iterations from 0.1, to the same state (1e-12)",
                             bounds=(1e-3, 1.0),
                             doc="first load-factor increment of the swelling ramp (a failed "
                             "one is cut back like any increment)")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class ModelConfig:
    """The effective configuration of a spinefem run."""

    mesh: MeshOptions = field(default_factory=MeshOptions)
    anatomy: SegmentAnatomy = field(default_factory=SegmentAnatomy)
    materials: Materials = field(default_factory=Materials)
    ligaments: LigamentOptions = field(default_factory=LigamentOptions)
    facets: Facets = field(default_factory=Facets)
    swelling: Swelling = field(default_factory=Swelling)
    solver: SolverParameters = field(default_factory=SolverParameters)

    def __post_init__(self) -> None:
        validate(self)
        if self.solver.factor == "condensed" and self.mesh.element != "Q1P0":
            raise InputError(f"solver.factor = \"condensed\" condenses cell pressures, which "
                             f"mesh.element = \"{self.mesh.element}\" does not have; use "
                             "mesh.element = \"Q1P0\" or solver.factor = \"lu\"")
        # each facet spring's gap (the anatomy's facet_gap plus its offset) must be >= 0
        for level in ("l4_l5", "l5_s1"):
            springs = getattr(self.facets, level)
            for label in FACET_SPRING_LABELS:
                springs.law(label, self.anatomy.facet_gap, where=f"facets.{level}")


# ------------------------------------------------------------------------------------------------
# Building a configuration from nested dicts, with one-line errors naming the dotted key.


def build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Build dataclass ``cls`` from a nested dict over its defaults, validating every key."""
    if not isinstance(data, dict):
        raise InputError(f"config: {prefix or 'top level'} must be a table, not {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"[{prefix}]" if prefix else "the top level"
        raise InputError(f"config: unknown key '{prefix + '.' if prefix else ''}"
                         f"{format_key(unknown[0])}' in "
                         f"{where}; known keys: {', '.join(sorted(fields))}")
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        tp = hints[name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            kwargs[name] = build(tp, value, key)
            continue
        try:
            kwargs[name] = check(key, value, tp, fields[name].metadata)
        except InputError as exc:
            raise InputError(f"config: {exc}") from None
    try:
        return cls(**kwargs)
    except InputError as exc:  # a cross-field check of the dataclass itself
        where = f"[{prefix}] " if prefix else ""
        raise InputError(f"config: {where}{exc}") from None


def parse_config(data: dict[str, Any], root: type = ModelConfig) -> Any:
    """Build the effective configuration from a nested dict (as TOML gives)."""
    return build(root, data)


#: Calibrated values that replace the dataclass defaults (written by ``spinefem calibrate``).
CALIBRATED = "calibrated.toml"


def calibrated_overlay(path: str | Path | None = None
                       ) -> tuple[dict[str, Any], dict[str, str]]:
    """The shipped calibrated values (nested dict) and their provenance by dotted key.

    ``spinefem/data/calibrated.toml`` holds ``[values...]`` tables in the layout of the
    configuration and a ``[provenance]`` table mapping each dotted key to how it was obtained.
    Missing file: no overlay.
    """
    from importlib import resources

    path = Path(path) if path is not None else Path(str(resources.files("spinefem") / "data"
                                                        / CALIBRATED))
    if not path.is_file():
        return {}, {}
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    return data.get("values", {}), dict(data.get("provenance", {}))


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``over`` into a copy of ``base`` (tables merged, leaves replaced)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def load_config(path: str | Path | None = None, root: type = ModelConfig,
                calibrated: bool = True) -> Any:
    """Read a TOML file over the calibrated values and the embedded defaults.

    Relative file paths in the TOML (``outline_csv``) are relative to the TOML file's folder.

    ``path`` None: defaults (and calibrated values) only. ``calibrated=False`` ignores the
    shipped calibration (the literature defaults of the dataclasses).
    """
    overlay = calibrated_overlay()[0] if calibrated and root is ModelConfig else {}
    if path is None:
        return parse_config(overlay, root)
    path = Path(path)
    data = read_toml(path, "config")
    return parse_config(merge(overlay, _resolve_paths(data, path.parent)), root)


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The table of the TOML file ``path``.

    A missing, unreadable or malformed file is one InputError that starts with ``what`` (e.g.
    ``config``, ``task``).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not TOML
    except FileNotFoundError:
        raise InputError(f"{what}: file '{path}' does not exist; give an existing TOML "
                         "file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise InputError(f"{what}: cannot read '{path}' ({exc.__class__.__name__}); give a "
                         "readable UTF-8 TOML file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what}: '{path}' is not valid TOML: {exc}") from None


#: keys whose values are file paths: relative ones are taken relative to the TOML file
PATH_KEYS = ("outline_csv",)


def _resolve_paths(data: Any, base: Path) -> Any:
    """Make relative file paths of :data:`PATH_KEYS` relative to ``base`` (the TOML's folder)."""
    if not isinstance(data, dict):
        return data
    out = {}
    for key, value in data.items():
        if key in PATH_KEYS and isinstance(value, str) and value and \
                not Path(value).is_absolute():
            value = str((base / value).resolve())
        out[key] = _resolve_paths(value, base)
    return out


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The configuration as plain nested dicts (for result files)."""
    return dataclasses.asdict(cfg)


def describe(cfg: Any, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """Flatten a configuration into ``(dotted key, value, unit, source)`` rows."""
    rows = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        key = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(value):
            rows.extend(describe(value, key))
        else:
            rows.append((key, value, f.metadata.get("unit", "?"), f.metadata.get("source", "?")))
    return rows


def to_toml(cfg: Any) -> str:
    """Render a configuration as TOML, every value commented with its unit and source.

    Values taken from the shipped calibration show its provenance as their source.
    """
    lines: list[str] = []
    calibrated = calibrated_overlay()[1] if isinstance(cfg, ModelConfig) else {}

    def emit(obj: Any, prefix: str) -> None:
        leaves = [f for f in dataclasses.fields(obj)
                  if not dataclasses.is_dataclass(getattr(obj, f.name))]
        if leaves:
            if prefix:
                lines.append(f"\n[{prefix}]")
            for f in leaves:
                value = getattr(obj, f.name)
                if value is None:
                    lines.append(f"# {f.name} = (unset)  # {f.metadata.get('doc', '')}")
                    continue
                unit = f.metadata.get("unit", "?")
                key = f"{prefix}.{f.name}" if prefix else f.name
                src = calibrated.get(key, f.metadata.get("source", "?"))
                lines.append(f"{f.name} = {_toml_value(value)}  # [{unit}] {src}")
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                emit(value, f"{prefix}.{f.name}" if prefix else f.name)

    emit(cfg, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    return str(value)
