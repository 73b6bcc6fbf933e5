"""Tag numbers of the disc meshes: the one place they are defined.

Both discs live in one mesh. A cell or facet of level ``i`` (0 for L4-L5, 1 for L5-S1) carries

    tag(level, member) = 100 * (i + 1) + int(member)

with ``member`` a :class:`Region` (cells) or a :class:`Surface` (facets). Use :func:`tag`,
:func:`decode`, :func:`level_number` and :func:`member_code`; never write tag literals or the
stride 100 elsewhere.

The annulus sectors of the seed paper (its Fig. 3) are named here once, in :data:`SECTORS`
("antero-lateral", the name results are keyed by). Where a sector must be a Python identifier
(the fields of :class:`spinefem.forms.AnnulusSectors`, configuration keys) it is spelled as in
:data:`SECTOR_KEYS` ("antero_lateral"); the regions keep their enum names
(``ANNULUS_ANTEROLATERAL_LEFT``). :func:`sector_of` reads any of these spellings.
"""

from __future__ import annotations

from enum import IntEnum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

__all__ = ["ANNULUS", "LEVELS", "SECTORS", "SECTOR_KEYS", "Region", "Surface", "decode",
           "level_number", "member_code", "sector_of", "tag"]

#: The disc levels of the segment, cranial first.
LEVELS: tuple[str, ...] = ("L4-L5", "L5-S1")

_STRIDE = 100


class Region(IntEnum):
    """Volume regions of one disc."""

    NUCLEUS = 1
    ANNULUS_ANTERIOR = 2
    ANNULUS_ANTEROLATERAL_LEFT = 3
    ANNULUS_ANTEROLATERAL_RIGHT = 4
    ANNULUS_LATERAL_LEFT = 5
    ANNULUS_LATERAL_RIGHT = 6
    ANNULUS_POSTEROLATERAL_LEFT = 7
    ANNULUS_POSTEROLATERAL_RIGHT = 8
    ANNULUS_POSTERIOR = 9
    ENDPLATE_CRANIAL = 10
    ENDPLATE_CAUDAL = 11


class Surface(IntEnum):
    """Tagged facets of one disc.

    INTERFACE_CRANIAL / INTERFACE_CAUDAL: the outer faces of the bony endplates, where the disc is
    tied to its cranial / caudal vertebra. OUTER_ANNULUS: the outer lateral surface of the annulus
    (bulging). NUCLEUS_BOUNDARY: the nucleus-annulus interface (inner annulus surface).
    """

    INTERFACE_CRANIAL = 21
    INTERFACE_CAUDAL = 22
    OUTER_ANNULUS = 23
    NUCLEUS_BOUNDARY = 24


#: The five sectors of the seed paper (its Fig. 3) and the regions that make each of them.
SECTORS: dict[str, tuple[Region, ...]] = {
    "anterior": (Region.ANNULUS_ANTERIOR,),
    "antero-lateral": (Region.ANNULUS_ANTEROLATERAL_LEFT, Region.ANNULUS_ANTEROLATERAL_RIGHT),
    "lateral": (Region.ANNULUS_LATERAL_LEFT, Region.ANNULUS_LATERAL_RIGHT),
    "postero-lateral": (Region.ANNULUS_POSTEROLATERAL_LEFT, Region.ANNULUS_POSTEROLATERAL_RIGHT),
    "posterior": (Region.ANNULUS_POSTERIOR,),
}

#: Every annulus region, in sector order.
ANNULUS: tuple[Region, ...] = tuple(r for regs in SECTORS.values() for r in regs)

#: The identifier spelling of each sector (field names of parameter tables, configuration keys).
SECTOR_KEYS: dict[str, str] = {s: s.replace("-", "_") for s in SECTORS}


def sector_of(name: str | Region) -> str:
    """The sector (a key of :data:`SECTORS`) of a region, or of a region or sector name.

    Any case, with or without ``annulus_`` and ``_left``/``_right``, with a hyphen, an underscore
    or nothing in antero-/postero-lateral: ``"ANNULUS_ANTEROLATERAL_LEFT"``, ``"antero_lateral"``
    and ``"antero-lateral"`` are all the antero-lateral sector. ValueError if it names none.
    """
    if isinstance(name, Region):
        for sector, regions in SECTORS.items():
            if name in regions:
                return sector
        raise ValueError(f"region {name.name} belongs to no annulus sector")
    key = str(name).lower().replace("-", "").replace("_", "").removeprefix("annulus")
    key = key.removesuffix("left").removesuffix("right")
    for sector in SECTORS:
        if sector.replace("-", "") == key:
            return sector
    raise ValueError(f"{name!r} names no annulus sector ({', '.join(SECTORS)})")


def tag(level: str, member: Region | Surface) -> int:
    """Return the mesh tag of a region or surface of a level: 100 * (level index + 1) + member."""
    try:
        index = LEVELS.index(level)
    except ValueError:
        raise ValueError(f"unknown level {level!r}; known levels: {', '.join(LEVELS)}") from None
    return _STRIDE * (index + 1) + int(member)


def decode(value: int) -> tuple[str, Region | Surface]:
    """Return (level, Region or Surface) of a mesh tag; inverse of :func:`tag`."""
    index, code = divmod(int(value), _STRIDE)
    if not 1 <= index <= len(LEVELS):
        raise ValueError(f"tag {value} does not belong to any level")
    if code in Region._value2member_map_:
        return LEVELS[index - 1], Region(code)
    if code in Surface._value2member_map_:
        return LEVELS[index - 1], Surface(code)
    raise ValueError(f"tag {value} has no region or surface code {code}")


def level_number[T: (int, "np.ndarray")](value: T) -> T:
    """The level index (0 for L4-L5, 1 for L5-S1) of a tag or of an array of tags."""
    return value // _STRIDE - 1


def member_code[T: (int, "np.ndarray")](value: T) -> T:
    """The Region or Surface code of a tag or of an array of tags (an int, not the enum)."""
    return value % _STRIDE


def name(member: Region | Surface) -> str:
    """Return the lower-case name of a region or surface (as used in reports)."""
    return member.name.lower()
