"""Disc material energies, the mixed u-p formulation, and fibre and sector fields.

Units mm, N, MPa throughout. Knows nothing of spinefem but :class:`spinefem.errors.InputError` and
the parameter fields of :mod:`spinefem.parameters`; it works on any tagged dolfinx mesh (tags are
passed in as plain ``int -> object`` mappings).

- :mod:`.invariants`  invariants of F (pure UFL)
- :mod:`.materials`   ``Annulus``, ``Nucleus``, ``BonyEndplate`` (frozen dataclasses, energies)
- :mod:`.sectors`     DG0 a1/a2 fields from cell tags and the five-sector table
- :mod:`.fibres`      Laplace radial coordinate, circumferential direction, fibre fields
- :mod:`.mixed`       ``MixedFormulation``: total potential, residual, tangent on a mesh
"""

from spinefem.forms.materials import (
    Annulus,
    AnnulusSectors,
    BonyEndplate,
    FibreCoefficients,
    Material,
    Nucleus,
)

__all__ = [
    "Annulus",
    "AnnulusSectors",
    "BonyEndplate",
    "FibreCoefficients",
    "Material",
    "Nucleus",
]
