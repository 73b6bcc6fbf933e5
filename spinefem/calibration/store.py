"""The stored evaluations of a calibration, and their replay on ``--resume``.

Each evaluation is written as it completes to ``OUT/evaluations/<stage>-<hash>.json`` (atomic
write), keyed by a SHA-256 of the stage, the base configuration, the options that change the
model values or the objective (increments, one side, pressure weight), the stage's data and the
parameter vector. On ``--resume`` the optimiser replays stored evaluations instead of
recomputing them; as the optimiser is deterministic it follows the same path and ends at the
same parameters. An evaluation already made in this run (the same key) is replayed as well.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .data import StageData
from .parameters import Parameter

__all__ = ["EvaluationStore", "evaluation_key"]


def evaluation_key(stage: str, base: dict[str, Any], params: Sequence[Parameter],
                   values: Sequence[float], data: StageData, increments: int, one_side: bool,
                   pressure_weight: float) -> str:
    """``<stage>-<first 16 hex digits of the SHA-256>`` of what defines one evaluation."""
    blob = json.dumps({"stage": stage, "base": base, "increments": increments,
                       "one_side": one_side, "pressure_weight": pressure_weight,
                       "data": [dataclasses.asdict(p) for p in data.rom]
                       + [dataclasses.asdict(p) for p in data.pressures],
                       "params": [[p.name, repr(float(v))] for p, v in
                                  zip(params, values, strict=True)]},
                      sort_keys=True, default=str)
    return f"{stage}-{hashlib.sha256(blob.encode()).hexdigest()[:16]}"


def _read_record(path: Path, key: str) -> tuple[dict[str, Any] | None, str | None]:
    """(record, None), or (None, why it cannot be replayed): unreadable, or not an evaluation."""
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"{type(exc).__name__}: {exc}"
    if not isinstance(rec, dict):
        return None, f"a JSON {type(rec).__name__}, not an evaluation record"
    if rec.get("key") != key or not isinstance(rec.get("cases"), list):
        return None, "not the evaluation its name says (its 'key' or 'cases' do not match)"
    return rec, None


class EvaluationStore:
    """The evaluation records of one calibration output directory.

    ``replayed`` counts the records :meth:`replay` returned; ``seen`` holds the keys evaluated or
    replayed in this run.
    """

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.seen: set[str] = set()
        self.replayed = 0

    def path(self, key: str) -> Path:
        """The file of the evaluation ``key``."""
        return self.out / "evaluations" / f"{key}.json"

    def load(self, key: str | None, collective: bool = True) -> dict[str, Any] | None:
        """A stored evaluation, or None; collective: rank 0 reads, every rank gets it."""
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
        got: tuple[dict[str, Any] | None, str | None] = (None, None)
        if (comm.rank == 0 or not collective) and key and self.path(key).is_file():
            got = _read_record(self.path(key), key)
        rec, problem = comm.bcast(got, root=0) if collective else got
        if problem is not None:
            from spinefem.study.store import damaged_record

            raise damaged_record(self.path(key or ""), problem)
        return rec

    def replay(self, key: str, resume: bool) -> dict[str, Any] | None:
        """The stored record of ``key`` to replay (with ``resume`` or if seen), else None.

        Collective.
        """
        rec = self.load(key) if resume or key in self.seen else None
        if rec is not None:
            self.replayed += 1
            self.seen.add(key)
        return rec

    def save(self, key: str, record: dict[str, Any]) -> None:
        """Write ``record`` as the evaluation ``key``; collective.

        Rank 0 writes; every rank returns once the file is there (or raises what the write
        raised) and marks the key seen.
        """
        from mpi4py import MPI

        from spinefem.io.outputs import atomic_write_json
        from spinefem.study.runner import on_root

        def write() -> None:
            self.path(key).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(self.path(key), record)

        on_root(MPI.COMM_WORLD, write)
        self.seen.add(key)
