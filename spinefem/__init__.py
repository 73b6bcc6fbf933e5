"""spinefem: a finite element model of the human lumbar L4-L5-S1 segment on FEniCSx.

Importing any part of spinefem (including ``spinefem.geometry`` and ``spinefem.forms``) runs this
module first, which puts the FEniCSx stack in order (see :mod:`spinefem._compat`).

The public API is reachable from the top level (imported on first use)::

    import spinefem

    seg = spinefem.Segment(spinefem.load_config(), segment="L4-L5", stage="intact")
    seg.swell()
    states = seg.moment("flexion", 7.5)
"""

from typing import Any

from spinefem import _compat  # noqa: F401  (must precede every dolfinx import)

__version__ = "0.1.0"

_LAZY = {
    "Segment": "spinefem.segment", "State": "spinefem.segment",
    "ModelConfig": "spinefem.config", "load_config": "spinefem.config",
    "RomStudy": "spinefem.study.rom", "run_cases": "spinefem.study.runner",
    "InputError": "spinefem.errors", "ConvergenceError": "spinefem.errors",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'spinefem' has no attribute {name!r}")
