"""Result files: guarded output directories, atomic writes, provenance.

Every result file says how it was made: :func:`provenance` gives the configuration, the software
versions, the mesh size, the command line, the number of ranks and the date. Files are written
on rank 0 by write-then-rename, so a killed run never leaves a half-written file, and an output
directory that already holds results is never overwritten without ``--force``.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import io
import json
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from spinefem.errors import InputError

__all__ = ["atomic_write_bytes", "atomic_write_csv", "atomic_write_json", "atomic_write_text",
           "prepare_output_dir", "provenance"]

MARKER = ".spinefem-results"


def prepare_output_dir(out: str | Path, force: bool = False, resume: bool = False,
                       comm: Any = None) -> Path:
    """Make ``out`` ready for results, refusing to overwrite earlier results.

    A directory is "holding results" when it contains any file. ``force`` allows writing over
    them; ``resume`` allows continuing a run there. The check is made on rank 0 and its verdict
    broadcast, so every rank raises (or not) together.
    """
    out = Path(out)
    if comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    error = None
    if comm.rank == 0:
        if out.exists() and not out.is_dir():
            error = f"--out {out} is a file, not a directory; choose a directory"
        elif out.is_dir() and any(out.iterdir()) and not (force or resume):
            error = (f"--out {out} already holds results; pass --force to overwrite them, "
                     "--resume to continue, or choose another directory")
        else:
            try:
                out.mkdir(parents=True, exist_ok=True)
                if not (out / MARKER).exists():  # a resumed run changes no file before its checks
                    (out / MARKER).touch()
            except OSError as exc:
                error = f"--out {out} cannot be created ({exc.strerror}); choose a writable path"
    error = comm.bcast(error, root=0)
    if error:
        raise InputError(error)
    return out


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` by writing a temporary file beside it and renaming it.

    A write that fails (a full disk, say) leaves ``path`` as it was and no temporary file, and
    raises an ``OSError`` that names ``path`` (see :func:`spinefem.errors.storage_message`).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from exc


def atomic_write_text(path: str | Path, text: str) -> None:
    """Atomically write UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Atomically write ``obj`` as indented JSON."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default)
                      + "\n")


def atomic_write_csv(path: str | Path, header: Sequence[str], rows: Iterable[Sequence[Any]],
                     comments: Sequence[str] = ()) -> None:
    """Atomically write a CSV table, optionally preceded by ``# comment`` lines."""
    buf = io.StringIO()
    for line in comments:
        buf.write(f"# {line}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_csv_cell(v) for v in row])
    atomic_write_text(path, buf.getvalue())


def _csv_cell(value: Any) -> Any:
    if isinstance(value, float):
        return f"{value:.10g}"
    return value


def _json_default(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def provenance(config: Any = None, mesh: dict[str, Any] | None = None, comm: Any = None,
               **extra: Any) -> dict[str, Any]:
    """How a result was made: configuration, versions, mesh size, command, ranks, date."""
    from spinefem._compat import versions
    from spinefem.config import config_to_dict

    if comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    record: dict[str, Any] = {
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "ranks": comm.size,
        "versions": versions(),
    }
    if config is not None:
        record["config"] = config_to_dict(config)
    if mesh is not None:
        record["mesh"] = mesh
    record.update(extra)
    return record
