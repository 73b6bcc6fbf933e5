"""The names spinefem knows: levels, segments, load directions, stages, sectors, record points.

Each is defined once, here or (levels, sectors) in :mod:`spinefem.geometry.tags`, whose tag
numbers depend on them; outside the geometry they are imported from here.

Axes (right-handed): x anterior, y left, z cranial. A direction is a rotation of the cranial
vertebra relative to the caudal one about a primary axis, positive in the named sense:

=======================  =========  =====
direction                axis       sign
=======================  =========  =====
flexion                  +y         +1
extension                +y         -1
lateral_bending_right    +x         +1
lateral_bending_left     +x         -1
axial_rotation_left      +z         +1
axial_rotation_right     +z         -1
=======================  =========  =====

Stages each add structures to the one before, in the reverse of the resection order of the
step-wise experiments (Heuer et al. 2007, J Biomech 40:271), so that every stage has its
experimental condition:

================  =====================================================  ==================
stage             adds                                                   condition (Heuer)
================  =====================================================  ==================
``annulus_only``  annulus and endplates (the nucleus a cavity)           w/oNUC
``disc``          the nucleus: the disc alone                            w/oALL
``ALL``           anterior longitudinal ligament                         w/oPLL
``PLL``           posterior longitudinal ligament                        w/oVA
``facets``        vertebral arches: facet contact and the ITL            w/oFC
``CL``            facet capsules                                         w/oFL
``LF``            ligamentum flavum                                      w/oISL
``ISL``           interspinous ligament                                  w/oSSL
``intact``        supraspinous ligament: the intact segment              intact
================  =====================================================  ==================

The intertransverse ligament (ITL) joins the transverse processes, which are resected with the
vertebral arches, so it goes with ``facets``. ``SSL`` (the stage that adds the SSL) is another
name of ``intact``: :func:`parse_stage` accepts it.
"""

from __future__ import annotations

import numpy as np

from spinefem.errors import InputError
from spinefem.geometry.tags import LEVELS, SECTOR_KEYS, SECTORS

__all__ = [
    "CALIBRATION_STAGES",
    "DIRECTIONS",
    "L5S1_STAGE",
    "LEVELS",
    "RECORD_MOMENTS_NM",
    "SECTORS",
    "SECTOR_KEYS",
    "SEGMENTS",
    "STAGES",
    "STAGE_ALIASES",
    "STAGE_CONDITIONS",
    "direction_axis",
    "facets_in_stage",
    "ligaments_in_stage",
    "nucleus_in_stage",
    "parse_directions",
    "parse_stage",
    "parse_swelling_dT",
    "ramp_fractions",
    "segment_levels",
]

#: The six load directions (signs and axes in the table above).
DIRECTIONS = ("flexion", "extension", "lateral_bending_left", "lateral_bending_right",
              "axial_rotation_left", "axial_rotation_right")

#: The stages of the step-wise protocol, in order (each adds structures; table above).
STAGES = ("annulus_only", "disc", "ALL", "PLL", "facets", "CL", "LF", "ISL", "intact")
#: Other names of stages: the stage that adds the SSL is the intact segment.
STAGE_ALIASES = {"SSL": "intact"}
#: The calibration's stage of the L5-S1 facet springs (fitted in the intact L4-S1 segment after
#: the L4-L5 stages), and the stages of a calibration in order.
L5S1_STAGE = "L5-S1"
CALIBRATION_STAGES = (*STAGES, L5S1_STAGE)
#: The step-wise experiments' condition of each stage (Heuer et al. 2007).
STAGE_CONDITIONS = {"annulus_only": "w/oNUC", "disc": "w/oALL", "ALL": "w/oPLL",
                    "PLL": "w/oVA", "facets": "w/oFC", "CL": "w/oFL", "LF": "w/oISL",
                    "ISL": "w/oSSL", "intact": "intact"}

_AXES = {
    "flexion": (1, +1.0), "extension": (1, -1.0),
    "lateral_bending_right": (0, +1.0), "lateral_bending_left": (0, -1.0),
    "axial_rotation_left": (2, +1.0), "axial_rotation_right": (2, -1.0),
}

#: Moments (N*m) every pure-moment ramp records exactly.
RECORD_MOMENTS_NM = (1.0, 2.5, 5.0, 7.5, 10.0)

#: Segments a study may load: name -> (levels, fixed body, loaded body).
SEGMENTS = {
    "L4-L5": (("L4-L5",), "L5", "L4"),
    "L5-S1": (("L5-S1",), "S1", "L5"),
    "L4-S1": (("L4-L5", "L5-S1"), "S1", "L4"),
}

#: The structures each stage adds (ligament names as in the ligament tables).
_ADDED = {"annulus_only": ("annulus",), "disc": ("nucleus",), "ALL": ("ALL",),
          "PLL": ("PLL",), "facets": ("facets", "ITL"), "CL": ("CL",), "LF": ("LF",),
          "ISL": ("ISL",), "intact": ("SSL",)}
#: The ligaments, in the order the stages add them.
LIGAMENTS = tuple(part for parts in _ADDED.values() for part in parts
                  if part not in ("annulus", "nucleus", "facets"))


def direction_axis(direction: str) -> np.ndarray:
    """Unit vector (segment frame) about which ``direction`` is a positive rotation."""
    index, sign = _AXES[parse_directions([direction])[0]]
    axis = np.zeros(3)
    axis[index] = sign
    return axis


def primary_index(direction: str) -> tuple[int, float]:
    """(axis index 0/1/2, sign) of a direction."""
    return _AXES[parse_directions([direction])[0]]


def parse_directions(names: list[str] | tuple[str, ...] | str) -> list[str]:
    """Validate direction names ("all" or a comma-separated string allowed)."""
    if isinstance(names, str):
        names = list(DIRECTIONS) if names == "all" else [n.strip() for n in names.split(",")]
    out = []
    for name in names:
        if name not in _AXES:
            raise InputError(f"direction {name!r} is not one of {', '.join(DIRECTIONS)} (or all)")
        out.append(name)
    if not out:
        raise InputError("no direction given; name at least one of " + ", ".join(DIRECTIONS))
    return out


def parse_stage(stage: str) -> str:
    """Validate a stage name; returns the stage (an alias of :data:`STAGE_ALIASES` resolved)."""
    stage = STAGE_ALIASES.get(stage, stage)
    if stage not in STAGES:
        raise InputError(f"stage {stage!r} is not one of {', '.join(STAGES)}")
    return stage


def parse_swelling_dT(value: float | None) -> float | None:
    """Validate a ``--swelling-dT`` override (None: the configuration's swelling.dT).

    The allowed range is that of the configuration key ``swelling.dT``.
    """
    if value is None:
        return None
    import dataclasses

    from spinefem.config import Swelling
    from spinefem.parameters import check

    dT = next(f for f in dataclasses.fields(Swelling) if f.name == "dT")
    return float(check("--swelling-dT", value, float, dT.metadata))


def segment_levels(segment: str) -> tuple[tuple[str, ...], str, str]:
    """(levels, fixed body, loaded body) of a segment name."""
    if segment not in SEGMENTS:
        raise InputError(f"segment {segment!r} is not one of {', '.join(SEGMENTS)}")
    return SEGMENTS[segment]


def _present(stage: str) -> set[str]:
    order = list(STAGES)
    return {part for s in order[: order.index(parse_stage(stage)) + 1] for part in _ADDED[s]}


def nucleus_in_stage(stage: str) -> bool:
    """Whether the nucleus is present (every stage but ``annulus_only``)."""
    return "nucleus" in _present(stage)


def facets_in_stage(stage: str) -> bool:
    """Whether the vertebral arches and facet contact springs are present."""
    return "facets" in _present(stage)


def ligaments_in_stage(stage: str) -> tuple[str, ...]:
    """The ligaments present at ``stage``, in the order the stages add them."""
    present = _present(stage)
    return tuple(name for name in LIGAMENTS if name in present)


def ramp_fractions(peak: float, record: tuple[float, ...] = RECORD_MOMENTS_NM) -> np.ndarray:
    """Fractions of a ramp to ``peak`` that the stepping must land on exactly (sorted, <= 1)."""
    if peak <= 0:
        raise InputError(f"peak load {peak:g} must be > 0")
    marks = sorted({r / peak for r in record if 0 < r < peak} | {1.0})
    return np.asarray(marks)
