"""The step-wise calibration: L4-L5 stage by stage on the step-wise experiments, then L5-S1.

Modules, in the order of one evaluation:

- :mod:`.parameters`: the free parameters of each stage (:class:`Parameter`) and how a parameter
  vector sets the configuration;
- :mod:`.data`: the targets of each stage (:class:`StageData`);
- :mod:`.forward`: the forward model, the cases of one evaluation run on the rank groups;
- :mod:`.objective`: the stage objective from the misses in units of their tolerances;
- :mod:`.optimiser`: :class:`Calibration`, the stages in order, Nelder-Mead within a budget,
  coarse to fine by output space mapping;
- :mod:`.store`: the stored evaluations and their replay on ``--resume``;
- :mod:`.overlay`: ``calibrated.toml`` and ``config.toml``, and their installation;
- :mod:`.report`: ``report.md`` and the figures of each stage;
- :mod:`.run`: ``spinefem calibrate`` from its options to its output directory.

The targets and tolerances the report checks are those of :mod:`spinefem.validation.acceptance`.
"""

from .data import (
    CALIBRATION_STAGES,
    FIT_MOMENTS_NM,
    PRESSURE_CASES,
    PRESSURE_MOMENTS_NM,
    MomentPressure,
    StageData,
    collect_data,
    rom_case,
)
from .forward import (
    ModelCache,
    cases_of,
    computed_case,
    computed_direction,
    evaluate_cases,
    updated_in_place,
)
from .objective import NORMS, extrapolated_rotation_at, objective
from .optimiser import Calibration, StageResult
from .overlay import config_text, install, overlay_text, provenance_texts, write_overlay
from .parameters import (
    FACET_LABELS,
    LIGAMENT_OF_STAGE,
    Parameter,
    config_set,
    config_values,
    config_with,
    stage_parameters,
)
from .report import mesh_label, write_report
from .run import run_calibration, write_outputs
from .store import EvaluationStore, evaluation_key

__all__ = ["CALIBRATION_STAGES",
    "FACET_LABELS",
    "FIT_MOMENTS_NM",
    "LIGAMENT_OF_STAGE",
    "NORMS",
    "PRESSURE_CASES",
    "PRESSURE_MOMENTS_NM",
    "Calibration",
    "EvaluationStore",
    "ModelCache",
    "MomentPressure",
    "Parameter",
    "StageData",
    "StageResult",
    "cases_of",
    "collect_data",
    "computed_case",
    "computed_direction",
    "config_set",
    "config_text",
    "config_values",
    "config_with",
    "evaluate_cases",
    "evaluation_key",
    "extrapolated_rotation_at",
    "install",
    "mesh_label",
    "objective",
    "overlay_text",
    "provenance_texts",
    "rom_case",
    "run_calibration",
    "stage_parameters",
    "updated_in_place",
    "write_outputs",
    "write_overlay",
    "write_report",
]
