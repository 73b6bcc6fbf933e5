"""The free parameters of each calibration stage and how a parameter vector sets the configuration.

Each stage of :data:`spinefem.names.STAGES` varies only the structure it adds:

- ``annulus_only``: ``annulus.a1_scale``, ``annulus.a2_scale`` (multiply a1, a2 of the five
  sectors of ``materials.annulus.sectors``), optionally a factor per sector
  (``annulus.k_<sector>``, multiplying a1 and a2 of that sector) and scales of the matrix
  coefficients (``annulus.c1_scale``, ``annulus.c3_scale``);
- ``disc``: the swelling ``swelling.dT``;
- ``ALL``, ``PLL``, ``CL``, ``LF``, ``ISL``, ``intact`` (SSL): ``ligaments.scale_<NAME>``, a force
  factor on the ligament's measured curve bounded so that the curve stays within its Pintar
  1992 corridor (:func:`spinefem.mechanics.ligaments.laws.corridor_scale_bounds`); the ALL,
  PLL, LF, ISL and SSL stages also fit the ligament's in situ slack ``ligaments.slack_<NAME>``
  (mm; ISL and SSL 0 to the first measured elongation of the curve, 20 % of failure; the
  pre-tension of the ALL, PLL and LF, a negative slack, down to minus that elongation:
  :data:`SLACK_LIGAMENTS`);
- ``L5-S1`` (after ``intact``, the intact L5-S1 level): the five L5-S1 facet springs
  ``facets.l5_s1.<label>`` (and with ``facet_gaps`` their gaps), as the seed paper did;
- ``facets``: the intertransverse ligament's ``ligaments.scale_ITL`` and pre-tension
  ``ligaments.slack_ITL`` (it goes with the vertebral arches) and the five spring stiffnesses
  ``facets.l4_l5.<label>`` (N/mm), optionally the gap of each spring
  (``facets.l4_l5.gap_offset_<label>``, mm from the anatomy's facet gap: with one gap for all five,
  the spring at the posterolateral edge always closes first in axial rotation and the others never
  touch).

The optimiser works on the unit cube: :meth:`Parameter.to_unit` and :meth:`Parameter.from_unit`
map each parameter to its bounds, logarithmically for scale factors and stiffnesses.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from spinefem.config import FACET_SPRING_LABELS
from spinefem.errors import InputError
from spinefem.forms.sectors import Sector

__all__ = ["CORRIDOR_DATASET", "FACET_LABELS", "FIRST_MEASURED_FRACTION", "LIGAMENT_OF_STAGE",
           "SLACK_LIGAMENTS", "Parameter", "config_set", "config_values", "config_with",
           "first_measured_elongation", "get_key", "set_key", "stage_parameters"]

FACET_LABELS = FACET_SPRING_LABELS
#: The ligament data set whose curves the ligament stages keep within Pintar's corridors.
CORRIDOR_DATASET = "pintar1992_curves"
#: The ligament each stage adds (``facets`` adds the intertransverse ligament with the arches,
#: ``intact`` the supraspinous ligament).
LIGAMENT_OF_STAGE = {"ALL": "ALL", "PLL": "PLL", "facets": "ITL", "CL": "CL", "LF": "LF",
                     "ISL": "ISL", "intact": "SSL"}
#: The ligaments whose in situ slack the calibration fits (``ligaments.slack_<NAME>``, mm), as
#: bounds in units of Pintar's first measured elongation (20 % of failure), below which the
#: curve is not measured: the interspinous and supraspinous ligaments may be lax in the neutral
#: posture (slack 0 to 1), the ligamentum flavum pre-tensioned (-1 to 0; Nachemson & Evans 1968,
#: J Biomech 1:211, found it under tension in the neutral posture), and so the longitudinal
#: ligaments (-1 to 0): Heuer et al. 2007's specimens moved their neutral 0.75 deg towards
#: extension when the ALL was cut (an anterior tension, a flexion moment) and 0.21 deg towards
#: flexion when the PLL was cut (a posterior tension, an extension moment). The intertransverse
#: ligament likewise (-1 to 0, in units of 20 % of its failure elongation, Chazal et al. 1985:
#: Pintar did not test it): the specimens moved their neutral 1.54 deg towards flexion when the
#: vertebral arches, with the transverse processes, were cut (a posterior tension at the arches,
#: an extension moment).
SLACK_LIGAMENTS = {"ALL": (-1.0, 0.0), "PLL": (-1.0, 0.0), "LF": (-1.0, 0.0),
                   "ISL": (0.0, 1.0), "SSL": (0.0, 1.0), "ITL": (-1.0, 0.0)}
#: The fraction of the failure elongation at which Pintar et al. 1992's curves start.
FIRST_MEASURED_FRACTION = 0.2


def first_measured_elongation(name: str) -> float:
    """The elongation (mm) the slack bounds of ligament ``name`` are in units of.

    Pintar et al. 1992's first measured point (20 % of failure) of the mean curve; for the
    intertransverse ligament, which Pintar did not test, the same fraction of its failure
    elongation at L4-L5 (Chazal et al. 1985's failure strain times the reference length of
    ``spinefem/data/ligaments_pintar1992.csv``).
    """
    from spinefem.io.reference import pintar_corridors
    from spinefem.mechanics.ligaments.laws import pintar1992_measurements

    if name == "ITL":
        return FIRST_MEASURED_FRACTION * pintar1992_measurements()[("ITL", "L4-L5")][1]
    return pintar_corridors()[name].elongation_mm[0]


@dataclass(frozen=True)
class Parameter:
    """One calibration parameter: a value in [lo, hi] written into the configuration.

    ``scale``: the value multiplies the base values of ``keys`` (start 1); otherwise it sets
    ``keys`` (start: the base value of the first key). ``log``: mapped logarithmically.
    """

    name: str
    stage: str
    keys: tuple[str, ...]
    lo: float
    hi: float
    unit: str = "-"
    scale: bool = False
    log: bool = True

    def initial(self, base: dict[str, Any]) -> float:
        """Starting value from the base configuration (clipped to the bounds)."""
        value = 1.0 if self.scale else float(get_key(base, self.keys[0]))
        return float(min(max(value, self.lo), self.hi))

    def to_unit(self, value: float) -> float:
        """Value -> u in [0, 1]."""
        if self.log:
            return math.log(value / self.lo) / math.log(self.hi / self.lo)
        return (value - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        """Unit coordinate u in [0, 1] (clipped) -> value."""
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return float(self.lo * (self.hi / self.lo) ** u)
        return float(self.lo + u * (self.hi - self.lo))


def _annulus_parameters(stage: str, sector_factors: bool, matrix: bool) -> list[Parameter]:
    sec = "materials.annulus.sectors"
    out = [Parameter("annulus.a1_scale", stage, tuple(f"{sec}.{s.value}.a1" for s in Sector),
                     0.2, 5.0, scale=True),
           Parameter("annulus.a2_scale", stage, tuple(f"{sec}.{s.value}.a2" for s in Sector),
                     0.2, 5.0, scale=True)]
    if sector_factors:
        out += [Parameter(f"annulus.k_{s.value}", stage,
                          (f"{sec}.{s.value}.a1", f"{sec}.{s.value}.a2"), 0.5, 2.0, scale=True)
                for s in Sector]
    if matrix:
        out += [Parameter(f"annulus.{c}_scale", stage, (f"materials.annulus.{c}",), 0.2,
                          5.0, scale=True) for c in ("c1", "c3")]
    return out


def _facet_parameters(stage: str, facet_gaps: bool, level: str = "l4_l5") -> list[Parameter]:
    out = [Parameter(f"facets.{level}.{k}", stage, (f"facets.{level}.{k}",), 5.0, 5000.0,
                     unit="N/mm") for k in FACET_LABELS]
    if facet_gaps:
        out += [Parameter(f"facets.{level}.gap_offset_{k}", stage,
                          (f"facets.{level}.gap_offset_{k}",), -0.45, 0.5, unit="mm",
                          log=False) for k in FACET_LABELS]
    return out


def stage_parameters(stage: str, sector_factors: bool = False,
                     facet_gaps: bool = False, matrix: bool = False) -> list[Parameter]:
    """The parameters of the structure ``stage`` adds (see the module docstring).

    ``sector_factors``: also a factor per annulus sector; ``facet_gaps``: also the gap offset
    of each facet spring (mm, from the anatomy's facet_gap); ``matrix``: also scales of the
    annulus matrix coefficients c1 and c3.
    """
    from .data import CALIBRATION_STAGES, L5S1_STAGE

    if stage not in CALIBRATION_STAGES:
        raise InputError(f"stage {stage!r} is not one of {', '.join(CALIBRATION_STAGES)}")
    if stage == L5S1_STAGE:
        return _facet_parameters(stage, facet_gaps, level="l5_s1")
    if stage == "annulus_only":
        return _annulus_parameters(stage, sector_factors, matrix)
    if stage == "disc":
        return [Parameter("swelling.dT", stage, ("swelling.dT",), 0.0, 0.5, unit="degC",
                          log=False)]
    from spinefem.mechanics.ligaments.laws import corridor_scale_bounds

    name = LIGAMENT_OF_STAGE[stage]
    lo, hi = corridor_scale_bounds(name)
    out = [Parameter(f"ligaments.scale_{name}", stage, (f"ligaments.scale_{name}",), lo, hi)]
    if name in SLACK_LIGAMENTS:
        first = first_measured_elongation(name)
        lo, hi = (first * b for b in SLACK_LIGAMENTS[name])
        out.append(Parameter(f"ligaments.slack_{name}", stage, (f"ligaments.slack_{name}",),
                             lo, hi, unit="mm", log=False))
    if stage == "facets":
        out += _facet_parameters(stage, facet_gaps)
    return out


def get_key(tree: dict[str, Any], key: str) -> Any:
    """The value at a dotted key of a nested configuration dict."""
    for part in key.split("."):
        tree = tree[part]
    return tree


def set_key(tree: dict[str, Any], key: str, value: Any) -> None:
    """Set the value at a dotted key of a nested configuration dict (in place)."""
    *head, last = key.split(".")
    for part in head:
        tree = tree[part]
    tree[last] = value


def config_values(base: dict[str, Any], params: Sequence[Parameter],
                  values: Sequence[float]) -> dict[str, float]:
    """The dotted configuration keys and values a parameter vector sets (scales compounded)."""
    out: dict[str, float] = {}
    for p, v in zip(params, values, strict=True):
        for key in p.keys:
            if p.scale:
                out[key] = out.get(key, float(get_key(base, key))) * float(v)
            else:
                out[key] = float(v)
    return out


def config_with(config: Any, params: Sequence[Parameter], values: Sequence[float]) -> Any:
    """A copy of ``config`` with a parameter vector applied (validated by the config schema)."""
    from spinefem.config import config_to_dict, parse_config

    base = config_to_dict(config)
    tree = copy.deepcopy(base)
    for key, value in config_values(base, params, values).items():
        set_key(tree, key, value)
    return parse_config(tree)


def config_set(config: Any, values: dict[str, float]) -> Any:
    """A copy of ``config`` with dotted keys set to ``values`` (validated)."""
    from spinefem.config import config_to_dict, parse_config

    tree = config_to_dict(config)
    for key, value in values.items():
        set_key(tree, key, value)
    return parse_config(tree)
