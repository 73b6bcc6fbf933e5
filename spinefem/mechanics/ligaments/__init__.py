"""Ligaments: tension-only nonlinear springs between two rigid vertebrae.

- :mod:`.laws`     the force-elongation laws (toe region, bilinear, Pintar, table), the shipped
  data sets and :class:`LigamentOptions` (the configuration section);
- :mod:`.element`  the :class:`Ligament` point element (energy, gradient, exact Hessian) and
  :func:`assemble_elements`.
"""

from spinefem.mechanics.ligaments.element import (
    BodyQ,
    Forces,
    Ligament,
    Tangents,
    as_points,
    assemble_elements,
    body_dofs,
)
from spinefem.mechanics.ligaments.laws import (
    DATASETS,
    DEFAULT_DATASET,
    LEVELS,
    LIGAMENT_NAMES,
    BilinearLaw,
    LigamentLaw,
    LigamentOptions,
    PintarLaw,
    TabulatedLaw,
    ToeRegionLaw,
    default_law,
    load_bilinear_laws,
    load_pintar_laws,
    load_toe_region_laws,
    piecewise_linear,
    pintar1992_measurements,
    scale_law,
    toe_linear,
)

__all__ = [
    "DATASETS",
    "DEFAULT_DATASET",
    "LEVELS",
    "LIGAMENT_NAMES",
    "BilinearLaw",
    "BodyQ",
    "Forces",
    "Ligament",
    "LigamentLaw",
    "LigamentOptions",
    "PintarLaw",
    "TabulatedLaw",
    "Tangents",
    "ToeRegionLaw",
    "as_points",
    "assemble_elements",
    "body_dofs",
    "default_law",
    "load_bilinear_laws",
    "load_pintar_laws",
    "load_toe_region_laws",
    "piecewise_linear",
    "pintar1992_measurements",
    "scale_law",
    "toe_linear",
]
