"""A worker's lifting or carrying task: who lifts, what, how it is held, and in which posture(s).

A task is a tree of frozen dataclasses (the shape :mod:`spinefem.config` introspects)::

    Task
      worker:   Worker   body mass [kg], stature [mm]
      load:     Load     mass [kg], hold, side
      postures: tuple[Posture, ...]   one posture, or the sequence of a whole lift

In TOML a single posture is a table and a sequence is an array of tables::

    name = "50 kg bag, stoop lift"
    [worker]
    body_mass_kg = 73.0
    [load]
    mass_kg = 50.0
    hold = "both_hands_front"
    [[posture]]                 # or [posture] for one posture
    kind = "stoop"
    trunk_flexion_deg = 85.0

Angles: trunk flexion is the forward inclination of the trunk line (L5-S1 to C7-T1) from the
vertical, positive forward (a rotation about +y); lateral lean is positive to the right (a
rotation about +x); twist is positive to the left (a rotation about +z), as in
:mod:`spinefem.names`.

Every malformed task raises :class:`spinefem.errors.InputError` with one line naming the dotted
key, e.g. ``task.load.mass_kg = -5: must be >= 0 kg (allowed range [0, 200] kg)``.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
import unicodedata
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from spinefem.config import read_toml
from spinefem.errors import InputError
from spinefem.parameters import check, format_key, format_value, param, validate

__all__ = [
    "CANONICAL_TASKS",
    "HOLDS",
    "POSTURE_KINDS",
    "Load",
    "Posture",
    "Task",
    "Worker",
    "load_task",
    "parse_task",
    "task_from_options",
]

HOLDS = ("both_hands_front", "shoulder", "back", "one_hand_side")
POSTURE_KINDS = ("stoop", "squat", "upright")
SIDES = ("right", "left")

# The canonical tasks, shipped as TOML files in spinefem/data/.
CANONICAL_TASKS = {
    "stoop_50kg": "task_stoop_50kg.toml",
    "squat_50kg": "task_squat_50kg.toml",
    "carry_back_50kg": "task_carry_back_50kg.toml",
    "carry_shoulder_50kg": "task_carry_shoulder_50kg.toml",
    "stoop_lift_sequence_50kg": "task_stoop_lift_sequence_50kg.toml",
}


# ------------------------------------------------------------------------------------------------
# The task description.


@dataclass(frozen=True)
class Worker:
    """The worker: body mass [kg] and stature [mm].

    Defaults: the ICRP reference adult male (ICRP Publication 89, 2002: 73 kg, 1760 mm), a widely
    used reference. The seed paper's subject is a 22-year-old Colombian male worker chosen from the
    Colombian social-security anthropometric survey (ACOPLA95, Estrada et al., Universidad de
    Antioquia / Instituto de Seguros Sociales 1995); its body mass and stature tables were not at
    hand, so they are not the default. For comparison, Meisel & Vega (2004, Banco de la Republica
    working paper 45) report a mean stature of about 1700-1710 mm for Colombian men born in the
    1980s, within 4 % of the default.
    """

    body_mass_kg: float = param(73.0, "kg", "ICRP Publication 89 (2002) reference adult male",
                                bounds=(30.0, 200.0), doc="total body mass")
    stature_mm: float = param(1760.0, "mm", "ICRP Publication 89 (2002) reference adult male",
                              bounds=(1300.0, 2200.0), doc="standing height")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Load:
    """The handled load: mass [kg] and how it is held.

    ``hold``: ``both_hands_front`` (in both hands in front of the body), ``shoulder`` (on one
    shoulder), ``back`` (on the upper back), ``one_hand_side`` (in one hand at the side).
    ``side`` says which shoulder or hand for the asymmetric holds.
    """

    mass_kg: float = param(0.0, "kg", "task input", bounds=(0.0, 200.0),
                           doc="mass of the handled load")
    hold: str = param("both_hands_front", "-", "task input", choices=HOLDS,
                      doc="how the load is held")
    side: str = param("right", "-", "task input", choices=SIDES,
                      doc="shoulder or hand for the shoulder and one_hand_side holds")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Posture:
    """One static posture of the task.

    ``load_distance_mm`` is the horizontal distance of the load's centre of mass in front of
    L5-S1 (negative: behind); unset (None) derives it from the posture and the hold
    (see :mod:`spinefem.occupational.loadmodel`). ``kind`` names the technique and is recorded with
    the
    results; the loads follow from the angles and the load distance alone (a squat differs from
    a stoop by its smaller trunk flexion and a closer load, which the task gives).
    """

    kind: str = param("upright", "-", "task input", choices=POSTURE_KINDS,
                      doc="lifting technique: stoop (knees straight), squat, or upright")
    trunk_flexion_deg: float = param(0.0, "deg", "task input", bounds=(-30.0, 120.0),
                                     doc="forward inclination of the trunk from the vertical")
    load_distance_mm: float | None = param(None, "mm", "task input (unset: from the posture)",
                                           bounds=(-1000.0, 1000.0),
                                           doc="horizontal distance of the load in front of "
                                           "L5-S1")
    lateral_lean_deg: float = param(0.0, "deg", "task input", bounds=(-45.0, 45.0),
                                    doc="sideways lean of the trunk, positive to the right")
    twist_deg: float = param(0.0, "deg", "task input", bounds=(-60.0, 60.0),
                             doc="axial twist of the trunk, positive to the left")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Task:
    """A lifting or carrying task: worker, load and one posture or a sequence of postures."""

    name: str = param("", "-", "task input", doc="free-text description")
    worker: Worker = field(default_factory=Worker)
    load: Load = field(default_factory=Load)
    postures: tuple[Posture, ...] = param((Posture(),), "-", "task input",
                                          doc="one posture or a whole lift")

    def __post_init__(self) -> None:
        if isinstance(self.postures, Posture):
            object.__setattr__(self, "postures", (self.postures,))
        if not isinstance(self.postures, tuple) or not self.postures:
            raise InputError("task.posture: must be one posture or a non-empty sequence")
        for i, p in enumerate(self.postures):
            if not isinstance(p, Posture):
                raise InputError(f"task.posture[{i}] = {format_value(p)}: must be a Posture")
        validate(self)

    @property
    def posture(self) -> Posture:
        """The first (or only) posture."""
        return self.postures[0]

    def to_dict(self) -> dict[str, Any]:
        """The task as plain nested dicts, in the TOML layout (for result files)."""
        out: dict[str, Any] = {"name": self.name,
                               "worker": dataclasses.asdict(self.worker),
                               "load": dataclasses.asdict(self.load)}
        postures = [{k: v for k, v in dataclasses.asdict(p).items() if v is not None}
                    for p in self.postures]
        out["posture"] = postures[0] if len(postures) == 1 else postures
        return out

    @classmethod
    def canonical(cls, name: str) -> Task:
        """One of the canonical tasks (see :data:`CANONICAL_TASKS`)."""
        if name not in CANONICAL_TASKS:
            raise InputError(f"task: unknown canonical task {name!r}; known: "
                             f"{', '.join(CANONICAL_TASKS)}")
        text = resources.files("spinefem").joinpath("data", CANONICAL_TASKS[name]).read_text(
            encoding="utf-8")
        return parse_task(tomllib.loads(text))

    @classmethod
    def stoop_50kg(cls) -> Task:
        """A 50 kg bag lifted from the floor by stooping (see data/task_stoop_50kg.toml)."""
        return cls.canonical("stoop_50kg")

    @classmethod
    def squat_50kg(cls) -> Task:
        """A 50 kg bag lifted by squatting, held close (see data/task_squat_50kg.toml)."""
        return cls.canonical("squat_50kg")

    @classmethod
    def carry_back_50kg(cls) -> Task:
        """A 50 kg bag carried on the upper back (see data/task_carry_back_50kg.toml)."""
        return cls.canonical("carry_back_50kg")

    @classmethod
    def carry_shoulder_50kg(cls) -> Task:
        """A 50 kg bag carried on the right shoulder (data/task_carry_shoulder_50kg.toml)."""
        return cls.canonical("carry_shoulder_50kg")


# ------------------------------------------------------------------------------------------------
# Building a task from nested dicts (TOML) or flat command-line options.


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise InputError(f"{prefix} = {format_value(data)}: must be a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise InputError(f"{prefix}.{format_key(unknown[0])}: unknown key; known keys: "
                         f"{', '.join(sorted(fields))}")
    kwargs = {name: check(f"{prefix}.{name}", value, hints[name], fields[name].metadata)
              for name, value in data.items()}
    return cls(**kwargs)


def parse_task(data: dict[str, Any]) -> Task:
    """Build a :class:`Task` from nested dicts (as TOML gives), over the defaults.

    A top-level ``[task]`` table is accepted too (the task inside a larger configuration).
    """
    if not isinstance(data, dict):
        raise InputError(f"task = {format_value(data)}: must be a table")
    if set(data) == {"task"}:
        data = data["task"]
        if not isinstance(data, dict):
            raise InputError(f"task = {format_value(data)}: must be a table")
    known = ("name", "worker", "load", "posture")
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise InputError(f"task.{format_key(unknown[0])}: unknown key; known keys: "
                         f"{', '.join(known)}")
    kwargs: dict[str, Any] = {}
    if "name" in data:
        kwargs["name"] = check("task.name", data["name"], str)
        control = [c for c in kwargs["name"] if unicodedata.category(c) == "Cc"]
        if control:  # the name titles the figures and tables: one printable line
            raise InputError(f"task.name = {format_value(kwargs['name'])}: contains the control "
                             f"character U+{ord(control[0]):04X}; give one line of printable text")
    if "worker" in data:
        kwargs["worker"] = _build(Worker, data["worker"], "task.worker")
    if "load" in data:
        kwargs["load"] = _build(Load, data["load"], "task.load")
    if "posture" in data:
        raw = data["posture"]
        if isinstance(raw, dict):
            kwargs["postures"] = (_build(Posture, raw, "task.posture"),)
        elif isinstance(raw, list):
            if not raw:
                raise InputError("task.posture = []: must hold at least one posture")
            kwargs["postures"] = tuple(_build(Posture, p, f"task.posture[{i}]")
                                       for i, p in enumerate(raw))
        else:
            raise InputError(f"task.posture = {format_value(raw)}: must be a table or an array of "
                             "tables")
    return Task(**kwargs)


def load_task(path: str | Path) -> Task:
    """Read a task from a TOML file."""
    return parse_task(read_toml(path, "task"))


# Command-line option -> (table, key) in the task layout.
_OPTIONS = {
    "body_mass_kg": ("worker", "body_mass_kg"),
    "stature_mm": ("worker", "stature_mm"),
    "mass_kg": ("load", "mass_kg"),
    "hold": ("load", "hold"),
    "side": ("load", "side"),
    "posture": ("posture", "kind"),
    "trunk_flexion_deg": ("posture", "trunk_flexion_deg"),
    "load_distance_mm": ("posture", "load_distance_mm"),
    "lateral_lean_deg": ("posture", "lateral_lean_deg"),
    "twist_deg": ("posture", "twist_deg"),
}


def task_from_options(base: Task | None = None, **options: Any) -> Task:
    """A task from flat command-line options (``mass_kg=50, posture="stoop", ...``).

    Options left as None keep the value of ``base`` (default: the default task). With a
    ``base`` holding a sequence, posture options apply to every posture of it.
    """
    data = (base or Task()).to_dict()
    for opt, value in options.items():
        if opt not in _OPTIONS:
            raise InputError(f"--{opt.replace('_', '-')}: unknown task option; known: "
                             f"{', '.join('--' + o.replace('_', '-') for o in _OPTIONS)}")
        if value is None:
            continue
        table, key = _OPTIONS[opt]
        if table == "posture":
            targets = data["posture"] if isinstance(data["posture"], list) else [data["posture"]]
            for t in targets:
                t[key] = value
        else:
            data[table][key] = value
    return parse_task(data)
