"""Training exercises: a scenario, a timeline of events and the objectives, from config/exercises/*.toml.

    ex = load_exercise("drift-off")           # pydantic-typed; a bad file raises ConfigError (file, field, reason)
    sim = Simulation.from_scenario(ex.scenario, ex.seed)
    ex.schedule_into(sim)                      # every timeline item onto the simulation's timeline

A timeline item is a fault (target, mode, magnitude), an environment change (current/wind/waves, partial,
ramped over ramp_s seconds) or a message to the trainee, at a simulation time t. The items go onto the
simulation's own timeline (sim/simulation.py), so an exercise replays bit for bit like any session.
The objectives say what the trainee is judged on; `Progress` follows them while the session runs.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, create_model, model_validator

from sim import config as _config
from sim.config import ConfigError, Current, F, Strict, Waves, Wind, _read_toml, _shown, validate
from sim.names import FaultMode, FaultTarget, fault_modes_of
from sim.simulation import MAX_RAMP_S


def exercise_dir() -> Path:
    """config/exercises beside config/scenarios (or the --config-dir's)."""
    return _config.SCENARIO_DIR.parent / "exercises"


def _partial(model: type[BaseModel]) -> type[Strict]:
    """`model` with every field optional, ranges kept: an item names only what changes."""
    fields = {}
    for name, info in model.model_fields.items():
        lo = next((m.ge for m in info.metadata if hasattr(m, "ge")), None)
        hi = next((m.le for m in info.metadata if hasattr(m, "le")), None)
        fields[name] = (info.annotation | None, Field(None, ge=lo, le=hi, description=info.description))
    return create_model(f"{model.__name__}Change", __base__=Strict, **fields)


CurrentChange, WindChange, WavesChange = _partial(Current), _partial(Wind), _partial(Waves)
T = Annotated[float, Field(ge=0.0, le=1e6, description="simulation time of the item [s]")]


class FaultItem(Strict):
    t: T
    kind: Literal["fault"]
    target: FaultTarget
    mode: FaultMode
    magnitude: float = F(0.0, -1000.0, 1000.0, "", "jump offset / drift rate / noise factor")

    @model_validator(mode="after")
    def _mode_of_target(self) -> FaultItem:
        modes = fault_modes_of(self.target)
        if self.mode not in modes:
            raise ValueError(f"mode: {self.mode!r} is not a fault of {self.target} (allowed: {', '.join(modes)})")
        return self

    def payload(self) -> dict:
        return {"target": self.target, "mode": self.mode, "magnitude": self.magnitude}


class EnvironmentItem(Strict):
    t: T
    kind: Literal["environment"]
    ramp_s: float = F(0.0, 0.0, MAX_RAMP_S, "s", "the change ramps over this time (0 = a step)")
    current: CurrentChange | None = None        # type: ignore[valid-type]
    wind: WindChange | None = None              # type: ignore[valid-type]
    waves: WavesChange | None = None            # type: ignore[valid-type]

    @model_validator(mode="after")
    def _something(self) -> EnvironmentItem:
        if not self.changes():
            raise ValueError("give at least one of current, wind, waves (each a table of the fields that change)")
        return self

    def changes(self) -> dict:
        return {p: getattr(self, p).model_dump(exclude_none=True) for p in ("current", "wind", "waves")
                if getattr(self, p) is not None and getattr(self, p).model_dump(exclude_none=True)}

    def payload(self) -> dict:
        return {"changes": self.changes(), "ramp_s": self.ramp_s}


class MessageItem(Strict):
    t: T
    kind: Literal["message"]
    text: str = Field(min_length=1, max_length=500)

    def payload(self) -> dict:
        return {"text": self.text}


Item = Annotated[FaultItem | EnvironmentItem | MessageItem, Field(discriminator="kind")]


class Objectives(Strict):
    """What the trainee is judged on (each optional)."""
    alarm_radius_m: float | None = F(None, 0.01, 100.0, "m", "stay within this distance of the setpoint")
    heading_limit_deg: float | None = F(None, 0.1, 180.0, "deg", "keep the heading error within this")
    react_within_s: float | None = F(None, 0.5, 3600.0, "s", "act (any command) within this time of the first "
                                                           "fault")
    text: str = Field("", max_length=2000, description="the objectives in words, for the trainee")


class Exercise(Strict):
    name: str
    title: str = Field("", max_length=200)
    description: str = Field("", max_length=2000)
    scenario: str
    seed: int = F(1, 0, 2**53 - 1, "", "seed of all random streams")
    timeline: list[Item] = Field([], max_length=500)
    objectives: Objectives = Objectives()

    def schedule_into(self, sim) -> None:
        """Every item onto the simulation's timeline, in file order for items at the same time."""
        for item in sorted(self.timeline, key=lambda i: i.t):
            sim.schedule(item.t, item.kind, item.payload())

    def first_fault_t(self) -> float | None:
        return min((i.t for i in self.timeline if i.kind == "fault" and i.mode != "none"), default=None)


def parse_exercise(data: dict, source: str = "") -> Exercise:
    ex = validate(Exercise, data, source)
    scenarios = _config.catalog().scenarios
    if ex.scenario not in scenarios:
        bad = next((b for b in _config.catalog().invalid if b["name"] == ex.scenario and b["kind"] == "scenario"),
                   None)
        why = f"scenario {ex.scenario!r} is invalid" if bad else f"unknown scenario {ex.scenario!r}"
        raise ConfigError(f"{source}: scenario: {why} (allowed: {', '.join(sorted(scenarios))})")
    return ex


def load_exercise(name_or_path: str | Path) -> Exercise:
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = exercise_dir() / f"{name_or_path}.toml"
    data = _read_toml(path)
    data.setdefault("name", path.stem)
    return parse_exercise(data, str(path))


def exercise_catalog() -> tuple[dict[str, Exercise], list[dict]]:
    """Every file in config/exercises: the valid exercises by name, and the invalid files with their reason
    ({"kind": "exercise", "name", "file", "error"}), as sim.config.catalog does for scenarios."""
    good: dict[str, Exercise] = {}
    bad: list[dict] = []
    for path in sorted(exercise_dir().glob("*.toml")):
        try:
            good[path.stem] = load_exercise(path)
        except ConfigError as err:
            bad.append({"kind": "exercise", "name": path.stem, "file": _shown(path),
                        "error": str(err).replace(str(path), _shown(path))})
    return good, bad


class Progress:
    """The objectives followed while a session runs: the largest position and heading error from the
    setpoint (auto modes), and the time from the first fault to the trainee's first command after it."""

    def __init__(self, ex: Exercise | dict[str, Any]):
        self.ex = ex if isinstance(ex, Exercise) else Exercise.model_validate(ex)
        self.fault_t = self.ex.first_fault_t()
        self.max_dev = 0.0
        self.max_heading_deg = 0.0
        self.reaction_s: float | None = None

    def after_step(self, t: float, eta, setpoint, mode: str) -> None:
        if setpoint is None or mode not in ("auto_position", "auto_heading", "joystick_heading"):
            return
        if mode == "auto_position":
            self.max_dev = max(self.max_dev, math.hypot(eta[0] - setpoint[0], eta[1] - setpoint[1]))
        e = (eta[2] - setpoint[2] + math.pi) % (2.0 * math.pi) - math.pi
        self.max_heading_deg = max(self.max_heading_deg, abs(math.degrees(e)))

    def command(self, t: float) -> None:
        if self.fault_t is not None and self.reaction_s is None and t >= self.fault_t:
            self.reaction_s = t - self.fault_t

    def report(self, t: float) -> dict:
        o = self.ex.objectives
        out: dict[str, Any] = {"name": self.ex.name, "title": self.ex.title, "text": o.text, "objectives": []}
        if o.alarm_radius_m is not None:
            out["objectives"].append({"key": "radius", "limit": o.alarm_radius_m, "value": self.max_dev,
                                      "ok": self.max_dev <= o.alarm_radius_m,
                                      "text": f"stay within {o.alarm_radius_m:g} m of the setpoint"})
        if o.heading_limit_deg is not None:
            out["objectives"].append({"key": "heading", "limit": o.heading_limit_deg, "value": self.max_heading_deg,
                                      "ok": self.max_heading_deg <= o.heading_limit_deg,
                                      "text": f"keep the heading within {o.heading_limit_deg:g}°"})
        if o.react_within_s is not None and self.fault_t is not None:
            waiting = self.reaction_s is None and t >= self.fault_t
            late = self.reaction_s is None and t - self.fault_t > o.react_within_s
            ok = None if (waiting and not late) or t < self.fault_t else (
                self.reaction_s is not None and self.reaction_s <= o.react_within_s)
            out["objectives"].append({"key": "reaction", "limit": o.react_within_s, "value": self.reaction_s,
                                      "ok": ok, "text": f"react within {o.react_within_s:g} s of the first fault"})
        return out
