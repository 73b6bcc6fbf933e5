"""DG0 fields of the annulus fibre coefficients a1 (MPa) and a2 (-) from cell tags.

The annulus is split into five sectors (seed paper Fig. 3): anterior, antero-lateral, lateral,
postero-lateral, posterior (left and right sectors share a value). A caller maps each annulus cell
tag to a :class:`Sector`; :func:`sector_fields` returns DG0 functions a1, a2 that the energy uses
directly, and :meth:`SectorFields.set` changes their values in place (forms stay compiled, as
calibration needs).
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping

import dolfinx

from spinefem.errors import InputError
from spinefem.forms.materials import AnnulusSectors
from spinefem.geometry.tags import SECTOR_KEYS, sector_of


class Sector(enum.StrEnum):
    """The five annulus sectors; values are the field names of :class:`AnnulusSectors`.

    They are the identifier spelling (:data:`spinefem.geometry.tags.SECTOR_KEYS`) of the
    geometry's sectors, in the same order (a test holds the three together).
    """

    ANTERIOR = "anterior"
    ANTERO_LATERAL = "antero_lateral"
    LATERAL = "lateral"
    POSTERO_LATERAL = "postero_lateral"
    POSTERIOR = "posterior"


def sector_from_name(name: str) -> Sector:
    """Return the sector of a region name such as ``"ANNULUS_ANTEROLATERAL_LEFT"``.

    Accepts every spelling :func:`spinefem.geometry.tags.sector_of` reads: upper/lower case,
    with or without ``ANNULUS_`` and ``_LEFT``/``_RIGHT``, and with a hyphen, an underscore or
    nothing in antero-/postero-lateral.
    """
    try:
        return Sector(SECTOR_KEYS[sector_of(name)])
    except ValueError:
        raise InputError(
            f"region {name!r} names no annulus sector ({', '.join(s.value for s in Sector)})"
        ) from None


def _as_sector(value: Sector | str) -> Sector:
    try:
        return Sector(str(value))
    except ValueError:
        return sector_from_name(str(value))


@dataclasses.dataclass
class SectorFields:
    """DG0 fields a1 (MPa) and a2 (-) over the annulus cells, with the tag -> sector map.

    Cells outside ``tag_sectors`` hold a1 = 0, a2 = 1 (no fibre energy, no division by zero).
    """

    a1: dolfinx.fem.Function
    a2: dolfinx.fem.Function
    cell_tags: dolfinx.mesh.MeshTags
    tag_sectors: dict[int, Sector]

    def set(self, table: AnnulusSectors | Mapping[int, AnnulusSectors]) -> None:
        """Write the coefficients of ``table`` (one for all tags, or one per tag) in place."""
        tables = _tables(table, self.tag_sectors)
        V = self.a1.function_space
        self.a1.x.array[:] = 0.0
        self.a2.x.array[:] = 1.0
        for tag, sector in self.tag_sectors.items():
            cells = self.cell_tags.find(tag)
            dofs = V.dofmap.list[cells, 0]
            coeff = tables[tag][sector.value]
            self.a1.x.array[dofs] = coeff.a1
            self.a2.x.array[dofs] = coeff.a2
        self.a1.x.scatter_forward()
        self.a2.x.scatter_forward()


def _tables(
    table: AnnulusSectors | Mapping[int, AnnulusSectors], tag_sectors: Mapping[int, Sector]
) -> dict[int, AnnulusSectors]:
    if isinstance(table, AnnulusSectors):
        return dict.fromkeys(tag_sectors, table)
    missing = sorted(set(tag_sectors) - set(table))
    if missing:
        raise InputError(f"sector table has no entry for annulus cell tag(s) {missing}")
    return {int(t): table[t] for t in tag_sectors}


def sector_fields(
    mesh: dolfinx.mesh.Mesh,
    cell_tags: dolfinx.mesh.MeshTags,
    tag_sectors: Mapping[int, Sector | str],
    table: AnnulusSectors | Mapping[int, AnnulusSectors] | None = None,
) -> SectorFields:
    """Return DG0 a1, a2 fields: each cell tagged t gets ``table[tag_sectors[t]]``.

    ``table`` is one :class:`AnnulusSectors` for every tag (default: the seed paper's Table 1) or
    a mapping tag -> table (e.g. a different annulus per level).
    """
    sectors = {int(t): _as_sector(s) for t, s in tag_sectors.items()}
    tables = _tables(AnnulusSectors() if table is None else table, sectors)  # validate first
    V = dolfinx.fem.functionspace(mesh, ("DG", 0))
    a1 = dolfinx.fem.Function(V, name="a1")
    a2 = dolfinx.fem.Function(V, name="a2")
    fields = SectorFields(a1=a1, a2=a2, cell_tags=cell_tags, tag_sectors=sectors)
    fields.set(tables)
    return fields


__all__ = ["Sector", "SectorFields", "sector_fields", "sector_from_name"]
