"""The deterministic fixed-step loop: vessel, actuators, environment, sensors and the GNC hook.

    sim = Simulation.from_scenario("current", seed=1)
    sim.run(20.0)
    snap = sim.snapshot()

Order inside one step (dt): scripted events and due timeline items → GNC (every control period, on the
sensors' latest samples) → actuator dynamics → forces (held over the step) → RK4 vessel → environment
ramps to the new step → current, wind, waves and attitude at the new time → sensors sample the new state.

Live changes are deterministic by construction: an environment ramp is a command at step k with a
duration of n steps (the values after step k + m are the start + m/n of the way to the target), and a
timeline item (a fault, an environment change or a message to the trainee, scheduled for a simulation
time) fires at the start of the first step at or after that time. A replay that issues the same commands
at the same steps reproduces both bit for bit (docs/decisions.md, "Ramps and the timeline").
"""
from __future__ import annotations

import bisect
import math
from pathlib import Path
from typing import Any

import numpy as np

from sim.config import (
    Environment,
    NotForVessel,
    Scenario,
    check_environment,
    check_scenario,
    load_scenario,
    load_vessel,
    validate,
)
from sim.frames import wrap
from sim.interfaces import ActuatorCommand
from sim.names import FAULT_TARGETS, RUDDER_FAULT_MODES, RUDDERS, THRUSTER_FAULT_MODES, THRUSTERS, fault_modes_of
from sim.plant.actuators import ALPHA, ActuatorDynamics
from sim.plant.attitude import Attitude
from sim.plant.environment.current import Current
from sim.plant.environment.waves import Waves
from sim.plant.environment.wind import Wind
from sim.plant.seaway import SeawayHull, SeawayWaves, check_peak_period, hydro_data
from sim.plant.sensors import Sensors
from sim.plant.vessel import VesselModel

SENSOR_TARGETS = tuple(t for t in FAULT_TARGETS if t not in THRUSTERS + RUDDERS)   # the sensors and the IMU

# Independent random streams, spawned from the seed in this fixed order.
# Appending a stream leaves the earlier ones unchanged (SeedSequence children are per index).
STREAMS = ("waves", "current", "wind", "position", "heading", "imu", "anemometer",
           "position2", "position3", "heading2", "heading3", "wind2")   # the redundant sensors
RESYNC = 1000   # re-evaluate the wave phasors from t every RESYNC steps (bounds rounding drift)
MAX_RAMP_S = 3600.0     # longest environment ramp [s]
MAX_MESSAGES = 20       # messages to the trainee kept in the snapshot
MAX_TIMELINE = 500      # timeline items pending at once
TIMELINE_KINDS = ("fault", "environment", "message")


LOSS_RANGE = (0.0, 1.0)  # a thrust loss takes a share in (0, 1] of the thrust


def check_loss(magnitude: float, field: str) -> None:
    """A thrust loss's magnitude, the share of thrust lost: in (0, 1]."""
    lo, hi = LOSS_RANGE
    if not lo < magnitude <= hi:
        raise ValueError(f"{field}: the share of thrust lost, in the allowed range ({lo:g}, {hi:g}], got {magnitude:g}")


class RampBusy(ValueError):
    """A sea-state change while a sea-state ramp is under way (the server answers 409)."""


class Simulation:
    def __init__(self, scenario: Scenario, seed: int = 0):
        check_scenario(scenario, f"scenario {scenario.name}")
        self.scenario = scenario
        self.seed = int(seed)
        self.vessel = load_vessel(scenario.vessel)
        s = scenario.simulation
        self.dt = s.dt
        self.control_every = int(round(s.control_period / s.dt))
        self.control_period = self.control_every * self.dt
        rngs = dict(zip(STREAMS, (np.random.Generator(np.random.PCG64(ss))
                                  for ss in np.random.SeedSequence(self.seed).spawn(len(STREAMS)))))
        self.actuators = ActuatorDynamics(self.vessel, self.dt, ideal=s.ideal_actuators)
        env = scenario.environment
        self.environment = env
        # a vessel with hydrodynamic data runs on the 6-DOF unified model (sim/plant/seaway.py)
        self.seaway = self.vessel.hydro is not None
        if self.seaway:
            self.waves = SeawayWaves(env.waves, rngs["waves"], hydro_data(self.vessel))
            self.model = SeawayHull(self.vessel, self.waves)
            self.attitude = self.model.attitude
        else:
            self.model = VesselModel(self.vessel, s.coriolis, s.nonlinear_damping, env.current.model)
            self.attitude = Attitude(self.vessel, self.dt)
            self.waves = Waves(env.waves, rngs["waves"])
        self.current = Current(env.current, self.dt, rngs["current"])
        self.wind = Wind(env.wind, self.dt, rngs["wind"], self.vessel.hull.length)
        sensor_rngs = [rngs["position"], rngs["heading"], rngs["imu"], rngs["anemometer"]]
        extra = {k: rngs[k] for k in ("position2", "position3", "heading2", "heading3", "wind2")}
        self.sensors = Sensors(scenario.sensors, self.dt, sensor_rngs,
                               self.vessel.g, self.vessel.sensors.imu_xyz, extra)
        self.step_count = 0
        self.x = tuple(float(v) for v in (*scenario.initial.eta, *scenario.initial.nu))
        if self.seaway:
            self.model.set_horizontal(self.x)
        self.nu_dot = (0.0, 0.0, 0.0)
        self.tau_thr = (0.0, 0.0, 0.0)
        self.tau_env = (0.0, 0.0, 0.0)
        self._ideal_tau: np.ndarray | None = None
        self.last_command: ActuatorCommand | None = None
        self.gnc: Any = None
        n = len(self.actuators.names)
        self.energy = [0.0] * n         # J per thruster since the start
        self.power = (0.0,) * n         # W per thruster
        self._events = sorted(scenario.events, key=lambda e: e.t)
        self._next_event = 0
        self._omega_max = self.actuators.omega_max
        self._gravity_leak = scenario.sensors.imu.gravity_leak
        self._ramps: dict[str, tuple] = {}   # part -> (start step, steps, start config, target config)
        self.timeline: list[tuple] = []      # (step, order, item), sorted: the items not fired yet
        self._timeline_seq = 0
        self.messages: list[dict] = []       # {t, text}: the latest messages to the trainee
        self.waves.update(0.0)
        self.eta_wf, self.nu_wf, self.acc_wf = self.waves.wf_motion(self.x[2])
        self._sample_sensors()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scenario(cls, scenario: str | Path | Scenario, seed: int = 0, **overrides) -> Simulation:
        """Build from a scenario name, a TOML path or a Scenario object."""
        scen = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        if overrides:
            scen = validate(Scenario, _merge(scen.model_dump(), overrides), f"scenario {scen.name}")
        return cls(scen, seed)

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        # Time from the step count: no accumulated rounding over long runs.
        return self.step_count * self.dt

    @property
    def eta(self) -> np.ndarray:
        return np.array(self.x[:3])

    @property
    def nu(self) -> np.ndarray:
        return np.array(self.x[3:])

    # ------------------------------------------------------------------ commands
    def set_actuators(self, omega, delta, alpha=()) -> None:
        """Direct set-points (Init/Standby), through the actuator dynamics: shaft speeds [rev/s] of every
        thruster, angles [rad] of every rudder and of every azimuth, in the layout's order."""
        a = self.actuators
        omega = np.asarray(omega, dtype=float).reshape(len(a.names))
        delta = np.asarray(delta, dtype=float).reshape(len(a.rudders))
        alpha = np.asarray(alpha, dtype=float).reshape(len(a.azimuths) if len(alpha) else 0)
        if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(delta)) and np.all(np.isfinite(alpha))):
            raise ValueError("actuators: omega, delta and alpha must be finite numbers")
        self._ideal_tau = None
        a.command(omega, delta, alpha)

    @property
    def rudder_names(self) -> tuple[str, ...]:
        """The rudders as fault targets: "<thruster>_rudder" (Cybership II: sim.names.RUDDERS)."""
        a = self.actuators
        return tuple(f"{a.names[i]}_rudder" for i in a.rudders)

    def set_tau(self, tau) -> None:
        """Ideal generalised force [N, N, N m], bypassing the actuators (None to release)."""
        if tau is None:
            self._ideal_tau = None
            return
        tau = np.asarray(tau, dtype=float).reshape(3)
        if not np.all(np.isfinite(tau)):
            raise ValueError("tau: must be finite numbers")
        self._ideal_tau = tau

    def set_environment(self, changes: dict, ramp_s: float = 0.0) -> Environment:
        """Apply a partial environment change, validated against sim.config.Environment; returns the target.

        ramp_s = 0: a step, now. ramp_s > 0: each changed part (current, wind, waves) moves from its present
        value to the target over round(ramp_s / dt) steps, linearly (directions the short way round);
        a new ramp of a part that is still ramping starts from where it has got to."""
        if not (isinstance(ramp_s, int | float) and math.isfinite(ramp_s) and 0.0 <= ramp_s <= MAX_RAMP_S):
            raise ValueError(f"ramp_s: must be a number of seconds (allowed range [0, {MAX_RAMP_S:g}] s)")
        env = self._checked(validate(Environment, _merge(self.environment.model_dump(), changes), "environment"))
        n = int(round(ramp_s / self.dt))
        if n >= 1:
            parts = [p for p in ("current", "wind", "waves") if p in changes]
            if "waves" in parts and "waves" in self._ramps and env.waves != self._ramps["waves"][3]:
                k0, m = self._ramps["waves"][:2]
                raise RampBusy(f"waves: a sea-state ramp is under way until t = {(k0 + m) * self.dt:g} s; change "
                               "the sea state again when it has finished")
            for part in parts:
                if part == "waves":
                    if "waves" in self._ramps or env.waves == self.environment.waves:
                        continue
                    self.waves.start_blend(env.waves, self.t)
                self._ramps[part] = (self.step_count, n, getattr(self.environment, part), getattr(env, part))
            return env
        for part in ("current", "wind", "waves"):
            if part in changes and part != "waves":
                self._ramps.pop(part, None)          # a step ends a ramp of that part
        if "waves" in changes and "waves" in self._ramps:
            until = sum(self._ramps["waves"][:2]) * self.dt
            raise RampBusy(f"waves: a sea-state ramp is under way until t = {until:g} s; change the sea state "
                           "when it has finished")
        if env.current != self.environment.current:
            self.current.configure(env.current)
        if env.wind != self.environment.wind:
            self.wind.configure(env.wind)
        if env.waves != self.environment.waves:
            self.waves.configure(env.waves)
            self.waves.update(self.t)
        self.environment = env
        return env

    def _checked(self, env: Environment) -> Environment:
        """The ranges that depend on the vessel: its scale, and the frequencies of its wave data."""
        check_environment(env, self.vessel)
        if self.seaway and env.waves.hs > 0.0:
            check_peak_period(env.waves.tp, self.waves.data)
        return env

    @property
    def ramps(self) -> dict:
        """The ramps under way: {part: {"from_t", "until_t", "target": {...}}}."""
        return {p: {"from_t": k0 * self.dt, "until_t": (k0 + n) * self.dt, "target": b.model_dump()}
                for p, (k0, n, a, b) in self._ramps.items()}

    def _advance_ramps(self) -> None:
        k = self.step_count
        env = self.environment
        done = []
        for part, (k0, n, a, b) in self._ramps.items():
            f = min(1.0, (k - k0) / n)
            cfg = b if f >= 1.0 else _interpolate(a, b, f)
            if part == "current":
                self.current.configure(cfg)
            elif part == "wind":
                self.wind.configure(cfg)
            else:
                self.waves.blend(f, cfg)
                if f >= 1.0:
                    self.waves.finish_blend()
            env = env.model_copy(update={part: cfg})
            if f >= 1.0:
                done.append(part)
        for part in done:
            del self._ramps[part]
        self.environment = env

    def _finish_waves_ramp(self) -> None:
        k0, n, a, b = self._ramps.pop("waves")
        self.waves.blend(1.0, b)
        self.waves.finish_blend()
        self.environment = self.environment.model_copy(update={"waves": b})

    # ------------------------------------------------------------------ the timeline
    def schedule(self, t: float, kind: str, payload: dict) -> dict:
        """A fault, an environment change ({changes, ramp_s}) or a message ({text}) at simulation time t
        (now or later: it fires at the start of the first step at or after t). Checked now, so a bad item
        is refused when it is scheduled, never when it fires. Returns the item as it will fire."""
        if not (isinstance(t, int | float) and math.isfinite(t) and 0.0 <= t <= 1e6):
            raise ValueError("at: must be a simulation time in seconds (allowed range [0, 1e+06] s)")
        if kind not in TIMELINE_KINDS:
            raise ValueError(f"kind: must be one of {', '.join(TIMELINE_KINDS)}, got {kind!r}")
        if len(self.timeline) >= MAX_TIMELINE:
            raise ValueError(f"timeline: {MAX_TIMELINE} items are pending already")
        item = {"kind": kind, **_check_item(self, kind, payload)}
        step = max(self.step_count, int(math.ceil(t / self.dt - 1e-9)))
        self._timeline_seq += 1
        bisect.insort(self.timeline, (step, self._timeline_seq, item), key=lambda e: (e[0], e[1]))
        return {"at": step * self.dt, **item}

    def message(self, text: str) -> dict:
        """A message to the trainee, shown on the console now (kept in the snapshot, the latest MAX_MESSAGES)."""
        if not isinstance(text, str) or not 1 <= len(text) <= 500:
            raise ValueError("text: must be a text of 1 to 500 characters")
        msg = {"t": self.t, "text": text}
        self.messages = [*self.messages, msg][-MAX_MESSAGES:]
        return msg

    def _fire_timeline(self) -> None:
        while self.timeline and self.timeline[0][0] <= self.step_count:
            _, _, item = self.timeline.pop(0)
            kind = item["kind"]
            if kind == "fault":
                self.set_fault(item["target"], item["mode"], item["magnitude"])
            elif kind == "environment":
                if "waves" in item["changes"] and "waves" in self._ramps:
                    self._finish_waves_ramp()     # a timeline item cannot be refused: the running ramp ends first
                self.set_environment(item["changes"], item["ramp_s"])
            else:
                self.message(item["text"])

    def set_fault(self, target: str, mode: str, magnitude: float = 0.0) -> None:
        """Sensor faults (sim.names.SENSOR_NAMES, imu) and actuator faults: a thruster trips (the DP system sees
        its ready signal drop), loses thrust (magnitude: the share of thrust lost, in (0, 1]) or runs away to full
        thrust (magnitude: its sign, ahead or astern); a rudder sticks."""
        if not math.isfinite(magnitude):
            raise ValueError("fault magnitude: must be a finite number")
        names, rudders = self.actuators.names, self.rudder_names
        if target in names:
            if mode not in THRUSTER_FAULT_MODES:
                raise ValueError(f"fault mode for {target}: must be one of {', '.join(THRUSTER_FAULT_MODES)}, "
                                 f"got {mode!r}")
            if mode == "loss":
                check_loss(magnitude, "fault magnitude")
            self.actuators.set_fault(names.index(target), mode, magnitude)
        elif target in rudders:
            if mode not in RUDDER_FAULT_MODES:
                raise ValueError(f"fault mode for {target}: must be 'none' or 'stuck', got {mode!r}")
            self.actuators.set_rudder_stuck(rudders.index(target), mode == "stuck")
        elif target in SENSOR_TARGETS:
            self.sensors.by_name(target).set_fault(mode, magnitude, self.t)
        else:
            raise NotForVessel(f"target: {target!r} is not a thruster or rudder of this vessel "
                               f"(thrusters: {', '.join(names)}; rudders: {', '.join(rudders) or 'none'})")

    # ------------------------------------------------------------------ loop
    def _apply_events(self) -> None:
        while self._next_event < len(self._events) and self._events[self._next_event].t <= self.t + 1e-9:
            ev = self._events[self._next_event]
            self._next_event += 1
            v = ev.value
            if ev.type == "tau":
                self.set_tau(v["tau"])
            elif ev.type == "actuators":
                self.set_actuators(v["omega"], v["delta"])
            elif self.gnc is not None and ev.type == "setpoint":
                self.gnc.set_setpoint(v.get("north", 0.0), v.get("east", 0.0), math.radians(v.get("heading_deg", 0.0)))
            elif self.gnc is not None and ev.type == "mode":
                self.gnc.request_mode(v["mode"])

    def step(self) -> None:
        if self._next_event < len(self._events):
            self._apply_events()
        if self.timeline and self.timeline[0][0] <= self.step_count:
            self._fire_timeline()
        if self.gnc is not None and self.step_count % self.control_every == 0:
            meas = self.sensors.measurements(self.t)
            a = self.actuators
            # thruster feedback: shaft speeds, rudder angles, ready signals (sim/dp/thrusters.py)
            meas.omega_fb, meas.delta_fb = a.feedback
            if a.azimuths:
                meas.alpha_fb = tuple(a.S[list(a.azimuths), ALPHA].tolist())
            meas.ready = a.ready
            cmd = self.gnc.update(meas, self.control_period)
            if cmd is not None:
                self._ideal_tau = None
                self.last_command = cmd
                self.actuators.command(cmd.omega, cmd.delta, cmd.alpha)
        self.actuators.step()
        tau_thr = self.actuators.tau() if self._ideal_tau is None else tuple(self._ideal_tau.tolist())
        x = self.x
        psi = x[2]
        c, s = math.cos(psi), math.sin(psi)
        fx, fy = self.waves.drift_force_n()
        wx, wy, wn = self.wind.load(psi, x[3], x[4])
        tau_env = (c * fx + s * fy + wx, -s * fx + c * fy + wy, wn)
        tau = (tau_thr[0] + tau_env[0], tau_thr[1] + tau_env[1], tau_thr[2] + tau_env[2])
        self.x, nu_dot = self.model.step(x, tau, self.current.velocity_n, self.dt)
        # the 3-DOF step returns ν̇ at its start; the IMU reads it at the new state
        self.nu_dot = nu_dot if self.seaway else \
            self.model.nu_dot(self.x[2], self.x[3], self.x[4], self.x[5], tau, self.current.velocity_n)
        self.tau_thr = tau_thr
        self.tau_env = tau_env
        self.step_count += 1
        t = self.t
        if self._ramps:
            self._advance_ramps()
        self.current.step()
        self.wind.step()
        if self.step_count % RESYNC == 0:
            self.waves.update(t)
        else:
            self.waves.advance(self.dt)
        self.eta_wf, self.nu_wf, self.acc_wf = self.waves.wf_motion(self.x[2])
        self.attitude.step(self.tau_thr, self.waves.elevation, self.waves.slope, self.waves.direction - self.x[2])
        p = self.actuators.power() if self._ideal_tau is None else (0.0,) * len(self.power)
        h, e, q = 0.5 * self.dt, self.energy, self.power
        self.energy = [ei + h * (qi + pi) for ei, qi, pi in zip(e, q, p)]  # trapezoid
        self.power = p
        self._sample_sensors()

    def _sample_sensors(self) -> None:
        k, t, x = self.step_count, self.t, self.x
        wf = self.eta_wf
        ss = self.sensors
        pos, psi = (x[0] + wf[0], x[1] + wf[1]), wrap(x[2] + wf[2])
        ss.position.sample(k, t, pos)
        ss.heading.sample(k, t, psi)
        if ss.redundant:
            for ref in ss.positions[1:]:
                ref.sample(k, t, pos)
            for gyro in ss.headings[1:]:
                gyro.sample(k, t, psi)
        u, v, r = x[3], x[4], x[5]
        nd, aw = self.nu_dot, self.acc_wf
        acc_b = (nd[0] - r * v + aw[0], nd[1] + r * u + aw[1], 0.0)   # a^b = ν̇ + r S ν (3.15, 4.75) + WF
        att = self.attitude
        tilt = (att.roll, att.pitch)
        tilt_comp = (att.lf[1], att.lf[2]) if self._gravity_leak else tilt
        gyro = (att.rates[1], att.rates[2], r + self.nu_wf[2])
        self.sensors.imu.sample(k, t, acc_b, gyro, nd[2] + aw[2], tilt, tilt_comp)
        for anemometer in ss.winds:
            anemometer.sample(k, t, self.wind.speed, self.wind.direction)

    def run(self, seconds: float) -> Simulation:
        """Advance by `seconds` of simulated time, as fast as it goes."""
        for _ in range(int(round(seconds / self.dt))):
            self.step()
        return self

    # ------------------------------------------------------------------ output
    def snapshot(self) -> dict:
        """The full state as a plain JSON-serialisable dict."""
        dyn = self.actuators
        a = dyn.state
        forces = dyn.forces().tolist()
        actuators = {}
        for i, name in enumerate(dyn.names):
            d = {"omega": float(a.omega[i]), "omega_cmd": float(a.omega_cmd[i]),
                 "force": list(forces[i]),
                 "thrust": math.hypot(*forces[i]),
                 "power": float(self.power[i]),
                 "utilisation": float(abs(a.omega[i]) / self._omega_max[i]),
                 "tripped": bool(self.actuators.tripped[i]),
                 "fault": self.actuators.fault_mode[i]}
            if i in dyn.rudders:
                j = dyn.rudders.index(i)
                d.update(delta=float(a.delta[j]), delta_cmd=float(a.delta_cmd[j]),
                         rudder_stuck=bool(dyn.rudder_stuck[j]))
            if i in dyn.azimuths:
                j = dyn.azimuths.index(i)
                d.update(alpha=float(a.alpha[j]), alpha_cmd=float(a.alpha_cmd[j]))
            actuators[name] = d
        env = self.environment
        snap = {
            "t": self.t,
            "step": self.step_count,
            "scenario": self.scenario.name,
            "seed": self.seed,
            "eta": list(self.x[:3]),
            "nu": list(self.x[3:]),
            "nu_dot": list(self.nu_dot),
            "attitude": {"heave": self.attitude.heave, "roll": self.attitude.roll, "pitch": self.attitude.pitch},
            "eta_wf": [float(v) for v in self.eta_wf],
            "actuators": actuators,
            "power_total": float(sum(self.power)),
            "energy": {**dict(zip(dyn.names, self.energy)), "total": float(sum(self.energy))},
            "tau_thr": [float(v) for v in self.tau_thr],
            "tau_env": [float(v) for v in self.tau_env],
            "environment": {
                "current": {"speed": self.current.speed, "direction": self.current.direction},
                "wind": {"speed": self.wind.speed, "direction": self.wind.direction, "gust_std": env.wind.gust_std},
                "waves": {"hs": env.waves.hs, "tp": env.waves.tp, "direction": self.waves.direction,
                          "elevation": self.waves.elevation, "drift_force": self.waves.drift},
            },
            "sensors": self.sensors.snapshot(self.t),
            "mode": getattr(self.gnc, "mode", "standby") if self.gnc is not None else "standby",
            "messages": self.messages,
            "timeline": [{"at": k * self.dt, **item} for k, _, item in self.timeline[:10]],
        }
        if self._ramps:
            snap["environment"]["ramps"] = self.ramps
        if self.gnc is not None:
            snap["gnc"] = self.gnc.snapshot()
        return snap


def _interpolate(a, b, f: float):
    """The config a + f (b − a), field by field: numbers linearly, directions (…direction_deg) the short way
    round, anything else (a flag, a model name) switches to b at the end."""
    out = {}
    for name in type(a).model_fields:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float | int) and not isinstance(x, bool) and isinstance(y, float | int) and x != y:
            if name.endswith("direction_deg"):
                d = (y - x + 180.0) % 360.0 - 180.0
                out[name] = x + f * d
            elif isinstance(x, int) and isinstance(y, int):
                out[name] = x if f < 1.0 else y
            else:
                out[name] = x + f * (y - x)
    return a.model_copy(update=out)


def _check_item(sim: Simulation, kind: str, p: dict) -> dict:
    """A timeline item's payload, checked and with its defaults: what fires later cannot fail then."""
    if kind == "fault":
        target, mode = p.get("target"), p.get("mode")
        units, rudders = sim.actuators.names, sim.rudder_names
        targets = (*SENSOR_TARGETS, *units, *rudders)
        if target not in targets:
            if isinstance(target, str) and target not in SENSOR_TARGETS:   # a name, not this vessel's
                raise NotForVessel(f"target: {target!r} is not a thruster or rudder of this vessel "
                                   f"(allowed: {', '.join(targets)})")
            raise ValueError(f"target: must be one of {', '.join(targets)}, got {target!r}")
        kinds = THRUSTER_FAULT_MODES if target in units else RUDDER_FAULT_MODES if target in rudders else \
            fault_modes_of(target)
        if mode not in kinds:
            modes = ", ".join(kinds)
            raise ValueError(f"mode: {mode!r} is not a fault of {target} (allowed: {modes})")
        mag = p.get("magnitude", 0.0)
        if not (isinstance(mag, int | float) and math.isfinite(mag) and -1e3 <= mag <= 1e3):
            raise ValueError("magnitude: must be a number (allowed range [-1000, 1000])")
        if mode == "loss":
            check_loss(mag, "magnitude")
        if target not in units + rudders:
            sim.sensors.by_name(target)          # NotFitted (409) for a sensor this vessel does not have
        return {"target": target, "mode": mode, "magnitude": float(mag)}
    if kind == "environment":
        changes, ramp = p.get("changes") or {}, p.get("ramp_s", 0.0)
        if not isinstance(changes, dict) or not changes or set(changes) - {"current", "wind", "waves"}:
            raise ValueError("changes: give one or more of current, wind, waves")
        sim._checked(validate(Environment, _merge(sim.environment.model_dump(), changes), "environment"))
        if not (isinstance(ramp, int | float) and math.isfinite(ramp) and 0.0 <= ramp <= MAX_RAMP_S):
            raise ValueError(f"ramp_s: must be a number of seconds (allowed range [0, {MAX_RAMP_S:g}] s)")
        return {"changes": changes, "ramp_s": float(ramp)}
    text = p.get("text")
    if not isinstance(text, str) or not 1 <= len(text) <= 500:
        raise ValueError("text: must be a text of 1 to 500 characters")
    return {"text": text}


def _merge(base: dict, changes: dict) -> dict:
    """Deep-merge `changes` into a copy of `base` (dicts only)."""
    out = dict(base)
    for k, v in changes.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
