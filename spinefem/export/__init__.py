"""Exports of spinefem models to other solvers' input formats (FEBio 4: :mod:`.febio`)."""

from spinefem.export.febio import DISC_STAGES, MATRIX_LAWS, FebioModel, export_febio, gather_model

__all__ = ["DISC_STAGES", "MATRIX_LAWS", "FebioModel", "export_febio", "gather_model"]
