"""The fitted values of a calibration as configuration files, and their installation.

``calibrated.toml`` (:func:`overlay_text`) is the overlay that
:func:`spinefem.config.load_config` applies over the literature defaults: ``[values.*]`` tables
of the fitted values and a ``[provenance]`` table with one text per dotted key (stage, fitted
parameters, data, objective, mesh), which ``spinefem config show`` prints. ``config.toml``
(:func:`config_text`) holds the same values as a plain configuration for ``--config``.
:func:`install` writes the overlay into the package (``spinefem/data/calibrated.toml``) or
another file, keeping the values of an earlier overlay that were not refitted.
"""

from __future__ import annotations

import datetime
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spinefem.errors import InputError

from .parameters import config_values

if TYPE_CHECKING:
    from .optimiser import Calibration

log = logging.getLogger(__name__)

__all__ = ["config_text", "install", "overlay_text", "provenance_texts", "write_overlay"]


def provenance_texts(cal: Calibration, mesh: str) -> tuple[dict[str, float], dict[str, str]]:
    """Dotted config keys of every fitted value of ``cal``, their values and provenance texts."""
    from spinefem.config import config_to_dict

    start = config_to_dict(cal.config)
    values: dict[str, float] = {}
    texts: dict[str, str] = {}
    date = datetime.date.today().isoformat()
    known = cal.known_parameters()
    for r in cal.results:
        if r.objective_best is None:
            continue
        params = [known[name] for name in r.parameters]
        by_name = dict(zip(r.parameters, r.best, strict=True))
        for key, v in config_values(start, params, [by_name[p.name] for p in params]).items():
            values[key] = v
            owner = [p for p in params if key in p.keys]
            how = ", ".join(f"{p.name} = {by_name[p.name]:.6g}" for p in owner)
            texts[key] = (f"spinefem calibrate {date}: stage {r.stage} ({how}), data: "
                          f"{'; '.join(r.sources)}; objective {r.objective_initial:.4g} -> "
                          f"{r.objective_best:.4g} in {r.evaluations} evaluations; mesh "
                          f"{mesh}{'; ' + cal.label if cal.label else ''}")
    return values, texts


def _toml_number(v: float) -> str:
    return repr(float(v))


def _flatten(previous: tuple[dict[str, Any], dict[str, str]]
             ) -> tuple[dict[str, Any], dict[str, str]]:
    """The dotted keys, values and provenance texts of an overlay's nested values."""
    old_values, old_prov = previous
    flat: dict[str, Any] = {}
    prov: dict[str, str] = {}

    def walk(tree: dict[str, Any], prefix: str) -> None:
        for k, v in tree.items():
            key = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                walk(v, key)
            else:
                flat[key] = v
                prov[key] = old_prov.get(key, "earlier calibration")

    walk(old_values, "")
    return flat, prov


def overlay_text(values: dict[str, float], texts: dict[str, str],
                 previous: tuple[dict[str, Any], dict[str, str]] | None = None) -> str:
    """The ``calibrated.toml`` overlay (``[values.*]`` tables and ``[provenance]``).

    ``previous``: an older overlay whose values not refitted now are kept with their provenance.
    """
    flat, prov = _flatten(previous) if previous is not None else ({}, {})
    flat.update(values)
    prov.update(texts)
    tables: dict[str, list[tuple[str, float]]] = {}
    for key in sorted(flat):
        table, leaf = key.rsplit(".", 1)
        tables.setdefault(table, []).append((leaf, flat[key]))
    lines = ["# Calibrated values over the literature defaults, written by "
             "`spinefem calibrate --install`.",
             "# spinefem.config.load_config() applies them as the defaults; "
             "`spinefem config show` shows the provenance.", ""]
    for table, items in tables.items():
        lines.append(f"[values.{table}]")
        lines += [f"{leaf} = {_toml_number(v)}" for leaf, v in items]
        lines.append("")
    lines.append("[provenance]")
    for key in sorted(prov):
        text = prov[key].replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f'"{key}" = "{text}"')
    return "\n".join(lines) + "\n"


def config_text(config: Any, values: dict[str, float], texts: dict[str, str]) -> str:
    """A plain configuration TOML (for ``--config``) of the fitted values.

    Each value is followed by a comment line with its provenance.
    """
    tables: dict[str, list[str]] = {}
    for key in sorted(values):
        table, leaf = key.rsplit(".", 1)
        tables.setdefault(table, []).append(f"{leaf} = {_toml_number(values[key])}\n"
                                            f"# ^ {texts[key]}")
    lines = ["# Calibrated parameters written by `spinefem calibrate` (use with --config).", ""]
    for table, items in tables.items():
        lines += [f"[{table}]", *items, ""]
    return "\n".join(lines)


def write_overlay(path: str | Path, values: dict[str, float], texts: dict[str, str],
                  keep_previous: bool = True) -> Path:
    """Write the overlay read by :func:`spinefem.config.calibrated_overlay` to ``path``.

    The text is validated first: it must parse and its values must form a valid configuration.
    """
    import tomllib

    from spinefem.config import calibrated_overlay, parse_config
    from spinefem.io.outputs import atomic_write_text

    path = Path(path)
    previous = calibrated_overlay(path) if keep_previous and path.is_file() else None
    text = overlay_text(values, texts, previous)
    parse_config(tomllib.loads(text)["values"])
    atomic_write_text(path, text)
    return path


def install(target: bool | str | Path, values: dict[str, float], texts: dict[str, str]) -> Path:
    """Write the overlay into the package defaults (``target`` True) or a file (collective).

    Rank 0 writes (:func:`write_overlay`, keeping earlier values); returns the path written.
    """
    from importlib import resources

    from mpi4py import MPI

    from spinefem.config import CALIBRATED

    if target is False:
        raise InputError("calibration install: target False names no file; give True (the "
                         "package defaults) or a path")
    path = (Path(str(resources.files("spinefem") / "data" / CALIBRATED)) if target is True
            else Path(target))
    if MPI.COMM_WORLD.rank == 0:
        write_overlay(path, values, texts)
        log.info("calibration: installed %d values into %s", len(values), path)
    MPI.COMM_WORLD.barrier()
    return path
