"""One session: a Simulation, its DP system (when sim.modes is present) and the event log.

`apply_command` is the only place a command touches the simulation. The live loop (server/host.py)
and the replay (server/replay.py) both call it, at the step index recorded in the log, so a run
replays bit for bit from the seed.
"""
from __future__ import annotations

import logging
import math
import pickle
from typing import Any

import cloudpickle
import numpy as np

from server.commands import NEEDS_DP, NOT_SIMULATION
from server.errors import CommandError
from server.presets import check_gain_set
from sim.config import ConfigError, NotForVessel
from sim.plant.sensors import NotFitted
from sim.simulation import RampBusy, Simulation

log = logging.getLogger("server.session")


def load_dp_class():
    """sim.dp.modes.DPSystem, or (None, reason) when the DP system is not part of this build."""
    try:
        from sim.dp.modes import DPSystem
    except ImportError as err:
        return None, f"the DP system (sim.dp.modes) is not available in this build ({err})"
    except Exception as err:   # a broken module must not take the server down
        log.exception("sim.dp.modes failed to import")
        return None, f"the DP system (sim.dp.modes) failed to load: {type(err).__name__}: {err}"
    return DPSystem, ""


def joystick_capacity(vessel) -> tuple[float, float, float]:
    """Rough thrust capacity per axis [N, N, N m] for the joystick stop-gap without a DP system:
    both mains ahead at ω_max (E.5), the bow tunnel at ω_max, and its moment about the origin."""
    a = vessel.actuators
    x = 2.0 * a.main.k_tp * a.main.omega_max ** 2
    y = a.bow.k_tp * a.bow.omega_max ** 2
    return x, y, abs(a.bow_x) * y


def new_simulation(scenario: str, seed: int, use_dp: bool = True,
                   exercise: dict | None = None) -> tuple[Simulation, Any, str]:
    """Build the simulation and attach the DP system when available: (sim, dp or None, reason). An
    exercise (its dict, as logged in the head entry) puts its timeline on the simulation's."""
    sim = Simulation.from_scenario(scenario, seed)
    if exercise is not None:
        from sim.exercise import Exercise
        Exercise.model_validate(exercise).schedule_into(sim)
    if not use_dp:
        return sim, None, "the DP system is switched off for this session"
    cls, reason = load_dp_class()
    if cls is None:
        return sim, None, reason
    dp = cls(sim.vessel, sim.scenario)
    sim.gnc = dp
    return sim, dp, ""


def _check_limits(sim: Simulation, omega, delta_deg, alpha_deg=None) -> None:
    """The counts and the limits of the session's vessel (its [[thrusters]])."""
    units = sim.vessel.thrusters
    a = sim.actuators
    names = ", ".join(a.names)
    if len(omega) != len(units):
        raise CommandError(409, f"omega: give {len(units)} shaft speeds, one per thruster ({names}), got {len(omega)}")
    if len(delta_deg) != len(a.rudders):
        raise CommandError(409, f"delta_deg: give {len(a.rudders)} rudder angles "
                                f"({', '.join(sim.rudder_names) or 'no rudders'}), got {len(delta_deg)}")
    if alpha_deg is not None and len(alpha_deg) != len(a.azimuths):
        raise CommandError(409, f"alpha_deg: give {len(a.azimuths)} azimuth angles, got {len(alpha_deg)}")
    for i, (w, t) in enumerate(zip(omega, units)):
        m = t.omega_max
        if abs(w) > m:
            raise CommandError(422, f"omega.{i}: {w:g} rev/s is outside the allowed range [{-m:g}, {m:g}] rev/s")
    for i, (d, j) in enumerate(zip(delta_deg, a.rudders)):
        dm = units[j].rudder.delta_max_deg
        if abs(d) > dm:
            raise CommandError(422, f"delta_deg.{i}: {d:g} deg is outside the allowed range [{-dm:g}, {dm:g}] deg")


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def apply_command(sim: Simulation, dp: Any, cmd: dict, dp_reason: str = "") -> Any:
    """Apply one validated command (server.commands.parse_command) to the simulation; returns its result.

    Raises CommandError (status + message naming the field) when refused; a refused command changes
    nothing. Real-time commands (pause, resume, step, speed) are the loop's and are not handled here.
    """
    kind = cmd["type"]
    if kind in NOT_SIMULATION:
        raise CommandError(500, f"{kind}: a command of the session loop, not of the simulation")
    if kind in NEEDS_DP and dp is None:
        raise CommandError(503, f"{kind}: not available: {dp_reason or 'no DP system attached'}")
    try:
        return _jsonable(_apply(sim, dp, kind, cmd))
    except CommandError:
        raise
    except NotForVessel as err:     # valid, but not for this session's vessel
        raise CommandError(409, str(err)) from None
    except ConfigError as err:
        raise CommandError(422, str(err)) from None
    except RampBusy as err:         # valid, but not in this state of the session
        raise CommandError(409, str(err)) from None
    except (ValueError, KeyError, TypeError) as err:
        msg = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
        raise CommandError(422, msg if msg.startswith(kind) or ":" in msg else f"{kind}: {msg}") from None


def _apply(sim: Simulation, dp: Any, kind: str, c: dict) -> Any:
    if kind == "mode":
        ok, reason = dp.request_mode(c["mode"])
        if not ok:
            raise CommandError(409, f"mode: {c['mode']} refused: {reason}")
        return {"mode": dp.mode}
    if kind == "setpoint":
        dp.set_setpoint(c["north"], c["east"], math.radians(c["heading_deg"]))
        return {"north": c["north"], "east": c["east"], "heading_deg": c["heading_deg"]}
    if kind == "gains":
        return _apply_gain_set(dp, {c["group"]: c["values"]}, prefix="values.")[c["group"]]
    if kind == "preset":
        gains = c.get("gains")
        if gains is not None:                    # a preset saved on the server, resolved into the log
            return _apply_gain_set(dp, gains)
        presets = dp.presets()                   # the DP system's named controller presets
        if c["name"] not in presets:
            raise CommandError(404, f"name: unknown preset {c['name']!r} (allowed: {', '.join(presets)})")
        return {"controller": dp.set_gains("controller", {"preset": c["name"]})}
    if kind == "allocation":
        try:
            dp.set_allocator(c["method"], c.get("alpha_max_deg"))
        except ValueError as err:       # the fields are valid (checked before): refused in this session's state
            raise CommandError(409, str(err) if str(err).startswith("allocation") else f"allocation: {err}") from None
        return {"method": c["method"], "alpha_max_deg": c.get("alpha_max_deg")}
    if kind == "joystick":
        if dp is not None:
            dp.set_joystick(c["surge"], c["sway"], c["yaw"])
            return {"mode": dp.mode}
        # Stop-gap without a DP system: the joystick is an ideal force, scaled by a rough capacity.
        cap = joystick_capacity(sim.vessel)
        tau = [c["surge"] * cap[0], c["sway"] * cap[1], c["yaw"] * cap[2]]
        sim.set_tau(tau)
        return {"tau": tau, "note": "no DP system: ideal force, bypassing the actuators"}
    if kind == "actuators":
        a = sim.actuators
        delta_deg = c.get("delta_deg")
        delta_deg = [0.0] * len(a.rudders) if delta_deg is None else delta_deg
        alpha_deg = c.get("alpha_deg")
        _check_limits(sim, c["omega"], delta_deg, alpha_deg)
        delta = [math.radians(d) for d in delta_deg]
        alpha = [math.radians(d) for d in alpha_deg] if alpha_deg is not None else None
        if dp is not None:
            dp.set_direct(c["omega"], delta, alpha)
        else:
            sim.set_actuators(c["omega"], delta, alpha if alpha is not None else sim.actuators.state.alpha)
        out = {"omega": list(c["omega"]), "delta_deg": list(delta_deg)}
        return out if alpha_deg is None else {**out, "alpha_deg": list(alpha_deg)}
    if kind == "environment":
        changes = {k: c[k] for k in ("current", "wind", "waves") if c.get(k) is not None}
        ramp = c.get("ramp_s", 0.0)
        if c.get("at") is not None:
            return {"scheduled": sim.schedule(c["at"], "environment", {"changes": changes, "ramp_s": ramp})}
        env = sim.set_environment(changes, ramp)
        out = {k: getattr(env, k).model_dump() for k in changes}
        if ramp:
            out["ramp"] = {"from_t": sim.t, "until_t": sim.t + round(ramp / sim.dt) * sim.dt}
        return out
    if kind == "sensor":
        try:
            return dp.select_sensor(c["name"], c["selected"])
        except ValueError as err:       # a valid name, not fitted on this vessel
            raise CommandError(409, str(err)) from None
    if kind == "thruster":
        try:
            return dp.set_thruster(c["name"], c["enabled"])
        except ValueError as err:       # a name, not a thruster of this vessel
            raise CommandError(409, str(err)) from None
    if kind == "fault":
        try:
            if c.get("at") is not None:
                return {"scheduled": sim.schedule(c["at"], "fault",
                                                  {k: c[k] for k in ("target", "mode", "magnitude")})}
            sim.set_fault(c["target"], c["mode"], c["magnitude"])
        except NotFitted as err:         # a valid target this vessel does not have
            raise CommandError(409, str(err)) from None
        return {"target": c["target"], "mode": c["mode"], "magnitude": c["magnitude"]}
    if kind == "message":
        if c.get("at") is not None:
            return {"scheduled": sim.schedule(c["at"], "message", {"text": c["text"]})}
        return sim.message(c["text"])
    raise CommandError(400, f"type: unknown command type {kind!r}")


def _apply_gain_set(dp: Any, gains: dict, prefix: str = "gains.{group}.") -> dict:
    """A gain set {group: {name: value}} (a gains command, a preset), groups in a fixed order. Each value
    is checked against the DP system's schema first (422 naming it and its range); what the DP system
    refuses beyond that is the combination with the gains it has (e.g. an unstable closed loop): 409."""
    schema = getattr(dp, "_gain_schema_cache", None)
    if schema is None:                       # ~20 ms to build, and fixed for the DP system's life
        schema = dp._gain_schema_cache = _jsonable(dp.gain_schema())
    check_gain_set(gains, schema, ranges=True, prefix=prefix)
    applied = {}
    for group in sorted(gains):
        try:
            applied[group] = dp.set_gains(group, gains[group])
        except ValueError as err:
            raise CommandError(409, f"gains: {group}: refused with the present gains: {err}") from None
    return applied


MAX_ACKS = 100


def _setpoint_of(dp) -> tuple[float, float, float] | None:
    """The DP system's setpoint (N, E, ψ) (its reference model's, sim/dp/reference.py), or None without one."""
    sp = getattr(getattr(dp, "reference", None), "setpoint", None)
    if sp is None:
        return None
    return float(sp[0]), float(sp[1]), float(sp[2])


class Session:
    """The simulation of one session plus its log. Owned by one worker (server/host.py).

    `events` holds the entries logged since the worker last shipped them to the web process, which
    keeps the log (server/engine.py); `n_events` counts them all."""

    def __init__(self, sid: str, scenario: str, seed: int, use_dp: bool = True, twin: dict | None = None,
                 exercise: dict | None = None, trainee: str | None = None):
        self.id = sid
        self.twin = twin
        if twin is not None:          # an A/B twin: one clock, two runs (server/twin.py)
            from server.twin import new_twin
            self.sim, self.dp, self.dp_reason = new_twin(scenario, seed, twin, use_dp)
            if exercise is not None:
                from sim.exercise import Exercise
                Exercise.model_validate(exercise).schedule_into(self.sim)
        else:
            self.sim, self.dp, self.dp_reason = new_simulation(scenario, seed, use_dp, exercise)
        self._init_roles(exercise, trainee)
        self.scenario = self.sim.scenario.name
        self.seed = int(seed)
        self.events: list[dict] = []
        self.n_events = 0
        self.error: str | None = None
        self.on_log = None                # the worker's hook: this session has entries to ship
        self._log(0, 0.0, {"type": "session", "scenario": scenario, "seed": self.seed, "dp": self.dp is not None,
                           **({"twin": twin} if twin is not None else {}),
                           **({"exercise": exercise} if exercise is not None else {}),
                           **({"trainee": trainee} if trainee is not None else {})}, {"ok": True})

    def _init_roles(self, exercise: dict | None, trainee: str | None) -> None:
        """Who has control, the alarms acknowledged, the last operator action, the exercise's progress."""
        from sim.exercise import Progress
        self.trainee = trainee
        self.holder = "trainee"
        self.acks: dict[str, dict] = {}           # alarm key -> {t, by, text}, the latest MAX_ACKS
        self.last_action: dict | None = None      # {t, type} of the trainee's latest command
        self.progress = Progress(exercise) if exercise is not None else None

    def after_step(self) -> None:
        if self.progress is not None and self.dp is not None:
            sim = getattr(self.sim, "a", self.sim)       # a twin is judged on run A, which its frames show
            dp = self.dp.both[0] if hasattr(self.dp, "both") else self.dp
            self.progress.after_step(sim.t, sim.x, _setpoint_of(dp), self.mode)

    def record(self, cmd: dict, by: str) -> dict:
        """A command of the session loop that is only recorded (ack, control); its result."""
        t = self.sim.t
        if cmd["type"] == "ack":
            entry = {"t": t, "by": by, "text": cmd.get("text", "")}
            self.acks.pop(cmd["key"], None)
            self.acks[cmd["key"]] = entry
            while len(self.acks) > MAX_ACKS:
                self.acks.pop(next(iter(self.acks)))
            result = {"key": cmd["key"], **entry}
        else:
            self.holder = cmd["holder"]
            result = {"holder": self.holder}
        self.log_realtime(cmd, result)
        return result

    def restore_record(self, cmd: dict, result: dict) -> None:
        """A logged ack or handover, back into this state after a restore (not logged again)."""
        if cmd["type"] == "ack":
            self.acks[cmd["key"]] = {k: result.get(k) for k in ("t", "by", "text")}
        else:
            self.holder = cmd["holder"]

    def operator_action(self, cmd: dict, by: str) -> None:
        if by == "trainee" and cmd["type"] not in ("ack", "subscribe"):
            self.last_action = {"t": self.sim.t, "type": cmd["type"]}
            if self.progress is not None:
                self.progress.command(self.sim.t)

    def roles(self) -> dict:
        out = {"holder": self.holder, "trainee": self.trainee, "acks": self.acks, "last_action": self.last_action}
        if self.progress is not None:
            out["exercise"] = self.progress.report(self.sim.t)
        return out

    @classmethod
    def restore(cls, sid: str, head: dict, checkpoint: bytes | None, n_events: int) -> Session:
        """The session of a failed worker, from its checkpoint (or from the seed), before its log since
        is replayed (server/replay.py). Nothing is logged: the log is the web process's already."""
        self = cls.__new__(cls)
        self.id = sid
        self.twin = head.get("twin")
        if checkpoint is not None:
            self.sim, self.dp, self.dp_reason = pickle.loads(checkpoint)
        else:
            from server.replay import start
            self.sim, self.dp, self.dp_reason = start(head)
        self.scenario = self.sim.scenario.name
        self.seed = int(head["seed"])
        self._init_roles(head.get("exercise"), head.get("trainee"))
        self.events = []
        self.n_events = n_events
        self.error = None
        self.on_log = None
        return self

    def checkpoint(self) -> bytes:
        """The whole simulation and DP system, pickled: restored, it steps on bit for bit. cloudpickle,
        because parts of the DP system hold closures the standard pickle refuses."""
        return cloudpickle.dumps((self.sim, self.dp, self.dp_reason), protocol=pickle.HIGHEST_PROTOCOL)

    def _log(self, step: int, t: float, cmd: dict, result: dict) -> None:
        self.events.append({"step": step, "t": t, "command": cmd, "result": result})
        self.n_events += 1
        if self.on_log is not None:
            self.on_log(self.id)

    def apply(self, cmd: dict) -> Any:
        """Apply and log a simulation command at the current step index (before the next step)."""
        step, t = self.sim.step_count, self.sim.t
        try:
            result = apply_command(self.sim, self.dp, cmd, self.dp_reason)
        except CommandError as err:
            self._log(step, t, cmd, {"ok": False, "status": err.status, "error": err.message})
            raise
        self._log(step, t, cmd, {"ok": True, "value": result})
        return result

    def log_realtime(self, cmd: dict, result: Any) -> None:
        self._log(self.sim.step_count, self.sim.t, cmd, {"ok": True, "value": result})

    def log_error(self, message: str) -> None:
        self._log(self.sim.step_count, self.sim.t, {"type": "error"}, {"ok": False, "error": message})

    @property
    def mode(self) -> str:
        return getattr(self.dp, "mode", "standby") if self.dp is not None else "standby"
