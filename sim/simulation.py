"""The deterministic fixed-step loop: vessel, actuators, environment, sensors and the GNC hook.

    sim = Simulation.from_scenario("current", seed=1)
    sim.run(20.0)
    snap = sim.snapshot()

Order inside one step (dt): scripted events → GNC (every control period, on the sensors'
latest samples) → actuator dynamics → forces (held over the step) → RK4 vessel → attitude →
waves at the new time → sensors sample the new state.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sim.config import Environment, Scenario, check_scenario, load_scenario, load_vessel, validate
from sim.frames import wrap
from sim.interfaces import ActuatorCommand
from sim.plant.actuators import NAMES, ActuatorDynamics, omega_limits
from sim.plant.attitude import Attitude
from sim.plant.environment.current import Current
from sim.plant.environment.waves import Waves
from sim.plant.environment.wind import Wind
from sim.plant.sensors import Sensors
from sim.plant.vessel import VesselModel

# Independent random streams, spawned from the seed in this fixed order.
# Appending a stream leaves the earlier ones unchanged (SeedSequence children are per index).
STREAMS = ("waves", "current", "wind", "position", "heading", "imu", "anemometer")
RESYNC = 1000   # re-evaluate the wave phasors from t every RESYNC steps (bounds rounding drift)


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
        self.model = VesselModel(self.vessel, s.coriolis, s.nonlinear_damping, scenario.environment.current.model)
        self.actuators = ActuatorDynamics(self.vessel, self.dt, ideal=s.ideal_actuators)
        self.attitude = Attitude(self.vessel, self.dt)
        env = scenario.environment
        self.environment = env
        self.waves = Waves(env.waves, rngs["waves"])
        self.current = Current(env.current, self.dt, rngs["current"])
        self.wind = Wind(env.wind, self.dt, rngs["wind"], self.vessel.hull.length)
        sensor_rngs = [rngs["position"], rngs["heading"], rngs["imu"], rngs["anemometer"]]
        self.sensors = Sensors(scenario.sensors, self.dt, sensor_rngs,
                               self.vessel.g, self.vessel.sensors.imu_xyz)
        self.step_count = 0
        self.x = np.array([*scenario.initial.eta, *scenario.initial.nu], dtype=float)   # (N, E, ψ, u, v, r)
        self.nu_dot = np.zeros(3)
        self.tau_thr = np.zeros(3)
        self.tau_env = np.zeros(3)
        self._ideal_tau: np.ndarray | None = None
        self.last_command: ActuatorCommand | None = None
        self.gnc: Any = None
        self.energy = np.zeros(3)   # J per actuator since the start
        self.power = np.zeros(3)    # W per actuator
        self._events = sorted(scenario.events, key=lambda e: e.t)
        self._next_event = 0
        self._omega_max = omega_limits(self.vessel)
        self._gravity_leak = scenario.sensors.imu.gravity_leak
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
        return self.x[:3].copy()

    @property
    def nu(self) -> np.ndarray:
        return self.x[3:].copy()

    # ------------------------------------------------------------------ commands
    def set_actuators(self, omega, delta) -> None:
        """Direct set-points (Init/Standby): rev/s and rad, through the actuator dynamics."""
        omega = np.asarray(omega, dtype=float).reshape(3)
        delta = np.asarray(delta, dtype=float).reshape(2)
        if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(delta))):
            raise ValueError("actuators: omega and delta must be finite numbers")
        self._ideal_tau = None
        self.actuators.command(omega, delta)

    def set_tau(self, tau) -> None:
        """Ideal generalised force [N, N, N m], bypassing the actuators (None to release)."""
        if tau is None:
            self._ideal_tau = None
            return
        tau = np.asarray(tau, dtype=float).reshape(3)
        if not np.all(np.isfinite(tau)):
            raise ValueError("tau: must be finite numbers")
        self._ideal_tau = tau

    def set_environment(self, changes: dict) -> Environment:
        """Apply a partial environment change, validated against sim.config.Environment."""
        env = validate(Environment, _merge(self.environment.model_dump(), changes), "environment")
        if env.current != self.environment.current:
            self.current.configure(env.current)
        if env.wind != self.environment.wind:
            self.wind.configure(env.wind)
        if env.waves != self.environment.waves:
            self.waves.configure(env.waves)
            self.waves.update(self.t)
        self.environment = env
        return env

    def set_fault(self, target: str, mode: str, magnitude: float = 0.0) -> None:
        """Sensor faults (position, heading, imu) and actuator faults (trip, stuck rudder)."""
        if not math.isfinite(magnitude):
            raise ValueError("fault magnitude: must be a finite number")
        actuators = {"port": 0, "starboard": 1, "bow": 2}
        rudders = {"port_rudder": 0, "starboard_rudder": 1}
        if target in actuators:
            if mode not in ("none", "trip"):
                raise ValueError(f"fault mode for {target}: must be 'none' or 'trip', got {mode!r}")
            self.actuators.tripped[actuators[target]] = mode == "trip"
        elif target in rudders:
            if mode not in ("none", "stuck"):
                raise ValueError(f"fault mode for {target}: must be 'none' or 'stuck', got {mode!r}")
            self.actuators.rudder_stuck[rudders[target]] = mode == "stuck"
        else:
            self.sensors.by_name(target).set_fault(mode, magnitude, self.t)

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
        if self.gnc is not None and self.step_count % self.control_every == 0:
            cmd = self.gnc.update(self.sensors.measurements(self.t), self.control_period)
            if cmd is not None:
                self._ideal_tau = None
                self.last_command = cmd
                self.actuators.command(cmd.omega, cmd.delta)
        self.actuators.step()
        tau_thr = self.actuators.tau() if self._ideal_tau is None else self._ideal_tau
        x = self.x
        psi = x[2]
        c, s = math.cos(psi), math.sin(psi)
        fx, fy = self.waves.drift_force_n()
        wx, wy, wn = self.wind.load(psi, x[3], x[4])
        tau_env = np.array([c * fx + s * fy + wx, -s * fx + c * fy + wy, wn])   # Rᵀ(ψ) drift + wind
        self.x, _, self.nu_dot = self.model.advance(x, tau_thr + tau_env, self.current.velocity_n, self.dt)
        self.tau_thr = tau_thr
        self.tau_env = tau_env
        self.step_count += 1
        t = self.t
        self.current.step()
        self.wind.step()
        if self.step_count % RESYNC == 0:
            self.waves.update(t)
        else:
            self.waves.advance(self.dt)
        self.eta_wf, self.nu_wf, self.acc_wf = self.waves.wf_motion(self.x[2])
        self.attitude.step(self.tau_thr, self.waves.elevation, self.waves.slope, self.waves.direction - self.x[2])
        p = self.actuators.power() if self._ideal_tau is None else np.zeros(3)
        self.energy = self.energy + (0.5 * self.dt) * (self.power + p)   # trapezoid
        self.power = p
        self._sample_sensors()

    def _sample_sensors(self) -> None:
        k, t, x = self.step_count, self.t, self.x
        wf = self.eta_wf
        self.sensors.position.sample(k, t, (x[0] + wf[0], x[1] + wf[1]))
        self.sensors.heading.sample(k, t, wrap(x[2] + wf[2]))
        u, v, r = x[3], x[4], x[5]
        nd, aw = self.nu_dot, self.acc_wf
        acc_b = (nd[0] - r * v + aw[0], nd[1] + r * u + aw[1], 0.0)   # a^b = ν̇ + r S ν (3.15, 4.75) + WF
        att = self.attitude
        tilt = (att.roll, att.pitch)
        tilt_comp = (att.lf[1], att.lf[2]) if self._gravity_leak else tilt
        gyro = (att.rates[1], att.rates[2], r + self.nu_wf[2])
        self.sensors.imu.sample(k, t, acc_b, gyro, nd[2] + aw[2], tilt, tilt_comp)
        self.sensors.wind.sample(k, t, self.wind.speed, self.wind.direction)

    def run(self, seconds: float) -> Simulation:
        """Advance by `seconds` of simulated time, as fast as it goes."""
        for _ in range(int(round(seconds / self.dt))):
            self.step()
        return self

    # ------------------------------------------------------------------ output
    def snapshot(self) -> dict:
        """The full state as a plain JSON-serialisable dict (Python floats, as json and orjson expect)."""
        a = self.actuators.state
        forces = self.actuators.forces()
        thrust = np.hypot(forces[:, 0], forces[:, 1]).tolist()
        forces = forces.tolist()
        omega, omega_cmd = a.omega.tolist(), a.omega_cmd.tolist()
        delta, delta_cmd = a.delta.tolist(), a.delta_cmd.tolist()
        power = self.power.tolist()
        util = (np.abs(a.omega) / self._omega_max).tolist()
        tripped, stuck = self.actuators.tripped.tolist(), self.actuators.rudder_stuck.tolist()
        actuators = {}
        for i, name in enumerate(NAMES):
            d = {"omega": omega[i], "omega_cmd": omega_cmd[i], "force": forces[i], "thrust": thrust[i],
                 "power": power[i], "utilisation": util[i], "tripped": tripped[i]}
            if i < 2:
                d.update(delta=delta[i], delta_cmd=delta_cmd[i], rudder_stuck=stuck[i])
            actuators[name] = d
        env = self.environment
        att = self.attitude
        energy = self.energy.tolist()
        x = self.x.tolist()
        snap = {
            "t": self.t,
            "step": self.step_count,
            "scenario": self.scenario.name,
            "seed": self.seed,
            "eta": x[:3],
            "nu": x[3:],
            "nu_dot": self.nu_dot.tolist(),
            "attitude": {"heave": float(att.heave), "roll": float(att.roll), "pitch": float(att.pitch)},
            "eta_wf": [float(v) for v in self.eta_wf],
            "actuators": actuators,
            "power_total": float(sum(power)),
            "energy": {"port": energy[0], "starboard": energy[1], "bow": energy[2], "total": float(sum(energy))},
            "tau_thr": self.tau_thr.tolist(),
            "tau_env": self.tau_env.tolist(),
            "environment": {
                "current": {"speed": self.current.speed, "direction": self.current.direction},
                "wind": {"speed": self.wind.speed, "direction": self.wind.direction},
                "waves": {"hs": env.waves.hs, "tp": env.waves.tp, "direction": self.waves.direction,
                          "elevation": self.waves.elevation, "drift_force": self.waves.drift},
            },
            "sensors": self.sensors.snapshot(self.t),
            "mode": getattr(self.gnc, "mode", "standby") if self.gnc is not None else "standby",
        }
        if self.gnc is not None:
            snap["gnc"] = self.gnc.snapshot()
        return snap


def _merge(base: dict, changes: dict) -> dict:
    """Deep-merge `changes` into a copy of `base` (dicts only)."""
    out = dict(base)
    for k, v in changes.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
