"""Twin simulation: two copies of one scenario and seed, differing only in the thrust allocation.

    twin = TwinSimulation("training", seed=1, a={"allocation": "pinv"},
                          b={"allocation": "rudder", "alpha_max_deg": 32})
    twin.dp.request_mode("auto_position"); twin.dp.set_setpoint(0.0, 0.3, 0.0)
    twin.run(20.0); snap = twin.snapshot()       # run A at the top level, run B under "b", "twin": {...}

Lock-step by construction: one `step()` steps both, so their times never differ. Every command goes
to both (TwinSimulation for the simulation commands, `twin.dp` (TwinDP) for the DP commands). Both
draw the same random streams from the seed and the waves are evaluated at the Earth origin
(docs/decisions.md, lead), so both see the same sea, current and wind at the same time.

Energy (sim.simulation: trapezoid of the shaft power, J) is reported in Wh at model scale and at full
scale by Froude scaling with λ = vessel.scale: time ×√λ, power ×λ^3.5, hence energy ×λ^4 (same water
density assumed [A]). The running ratio is E_b / E_a, per actuator, mains and total.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict

from sim.config import F, Scenario, format_validation_error
from sim.dp.sizing import froude_ratio
from sim.names import AllocationMethod
from sim.plant.actuators import NAMES
from sim.simulation import Simulation

RUNS = ("a", "b")
METHOD_LABELS = {"pinv": "pseudo-inverse", "qp": "constrained QP", "rudder": "rudder-assisted"}
J_PER_WH = 3600.0


class TwinRun(BaseModel):
    """How one run of the twin allocates thrust (the only thing that differs between the runs)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    allocation: AllocationMethod
    alpha_max_deg: float | None = F(None, 0.0, 45.0, "deg",
                                    "rudder force-direction sector α_max (7.55); the scenario's when omitted")


class TwinConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    a: TwinRun
    b: TwinRun


def parse_twin(data) -> TwinConfig:
    """Validate a twin specification; ValueError names the field and the allowed values."""
    from pydantic import ValidationError
    if isinstance(data, TwinConfig):
        return data
    try:
        return TwinConfig.model_validate(data)
    except ValidationError as err:
        raise ValueError(format_validation_error(err, TwinConfig, "twin")) from None


def froude_factors(scale: float) -> dict:
    """Froude scaling model → full scale (same density): t ×√λ, P ×λ^3.5, E ×λ^4."""
    lam = float(scale)
    return {"scale": lam, "time": math.sqrt(lam), "power": lam ** 3.5, "energy": lam ** 4}


def _ratio(b: float, a: float) -> float | None:
    return b / a if a > 0.0 else None


MAINS = ("port", "starboard")     # Cybership II's main propellers (the rudders sit behind them)


def require_rudders(vessel) -> None:
    """A twin compares allocations that differ in how they use rudders: a vessel without one is refused."""
    if not any(t.type == "propeller" and t.rudder is not None for t in vessel.thrusters):
        raise ValueError(f"twin: vessel {vessel.name!r} has no rudder behind a propeller; the A/B twin compares "
                         "rudder-assisted allocation with allocation without rudders")


def main_propellers(vessel) -> tuple[str, ...]:
    """The names of a vessel's main propellers: the "mains" of the energy breakdown."""
    return tuple(t.name for t in vessel.thrusters if t.type == "propeller")


def energy_breakdown(energy_j, names=NAMES, mains=MAINS) -> dict:
    """{each thruster, mains, total} [J] from the per-thruster energies (in the order of `names`)."""
    e = {n: float(v) for n, v in zip(names, energy_j, strict=True)}
    return {**e, "mains": sum(e[n] for n in mains), "total": sum(e.values())}


# ---------------------------------------------------------------------- energy log
POSE_COLS = ("north", "east", "heading", "sp_north", "sp_east", "sp_heading")


def run_columns(names=NAMES) -> tuple[str, ...]:
    """One run's log columns: pose, setpoint, then power [W] and energy [J] per thruster."""
    return POSE_COLS + tuple(f"power_{n}" for n in names) + tuple(f"energy_{n}" for n in names)


def log_columns(names=NAMES) -> tuple[str, ...]:
    return ("t",) + tuple(f"{r}_{c}" for r in RUNS for c in run_columns(names))


LOG_COLS = log_columns()              # Cybership II's


class EnergyLog:
    """Per-step log of both runs: pose, setpoint, shaft power [W] and energy [J] (LOG_COLS).

    Every physics step is kept up to `max_rows` rows (~44 min at 50 Hz by default); after that the log
    keeps every other row and records every 2nd step, and so on, so the memory stays bounded. The
    energy columns are the simulations' own exact running integrals at every row.
    """

    def __init__(self, max_rows: int = 2 ** 17, columns: tuple[str, ...] = LOG_COLS):
        self.max_rows = int(max_rows)
        self.columns = tuple(columns)
        self.data = np.empty((min(4096, self.max_rows), len(self.columns)))
        self.n = 0
        self.stride = 1         # physics steps between rows
        self._skip = 0

    def append(self, row) -> None:
        if self._skip:
            self._skip -= 1
            return
        self._skip = self.stride - 1
        if self.n == len(self.data):
            if self.n >= self.max_rows:       # thin: keep every other row from now on
                keep = self.data[: self.n: 2].copy()
                self.data[: len(keep)] = keep
                self.n = len(keep)
                self.stride *= 2
                self._skip = self.stride - 1
            else:
                grown = np.empty((min(2 * len(self.data), self.max_rows), len(self.columns)))
                grown[: self.n] = self.data[: self.n]
                self.data = grown
        self.data[self.n] = row
        self.n += 1

    def array(self, every: int = 1) -> np.ndarray:
        """The rows so far (a copy), every `every`-th row (the last row always included)."""
        a = self.data[: self.n]
        if every > 1 and self.n:
            idx = np.arange(0, self.n, every)
            if idx[-1] != self.n - 1:
                idx = np.append(idx, self.n - 1)
            a = a[idx]
        return a.copy()

    def column(self, name: str) -> np.ndarray:
        return self.data[: self.n, self.columns.index(name)].copy()


# ---------------------------------------------------------------------- DP fan-out
class TwinDP:
    """The DPSystem API (docs/architecture.md) over both runs' DP systems: every command goes to both.

    The allocation is what the twin compares, so it is fixed at creation: allocation changes are refused.
    """

    def __init__(self, a, b):
        self.a, self.b = a, b
        self.both = (a, b)

    @property
    def mode(self) -> str:
        return self.a.mode

    def request_mode(self, mode: str) -> tuple[bool, str]:
        # Both runs see identical sensors, so they refuse alike; check both before changing either.
        reasons = []
        for name, dp in zip(RUNS, self.both):
            check = getattr(dp, "_refusal", None)
            if check is not None and mode != dp.mode:
                try:
                    r = check(mode)
                except KeyError:
                    r = ""
                if r:
                    reasons.append(f"{name.upper()}: {r}" if name == "b" else r)
        if reasons:
            return False, reasons[0]
        ok_a, why_a = self.a.request_mode(mode)
        if not ok_a:
            return False, why_a
        ok_b, why_b = self.b.request_mode(mode)
        if not ok_b:     # cannot happen with identical sensors; reported rather than hidden
            return False, f"B: {why_b} (A changed to {mode})"
        return True, ""

    def set_setpoint(self, north: float, east: float, heading: float) -> None:
        for dp in self.both:
            dp.set_setpoint(north, east, heading)

    def set_joystick(self, surge: float, sway: float, yaw: float) -> None:
        for dp in self.both:
            dp.set_joystick(surge, sway, yaw)

    def set_direct(self, omega, delta) -> None:
        for dp in self.both:
            dp.set_direct(omega, delta)

    def select_sensor(self, name: str, selected: bool) -> dict:
        out = self.a.select_sensor(name, selected)
        self.b.select_sensor(name, selected)
        return out

    def set_thruster(self, name: str, enabled: bool) -> dict:
        out = self.a.set_thruster(name, enabled)
        self.b.set_thruster(name, enabled)
        # the common capacity (the smaller of the two allocations'), as at the start
        cap = np.minimum(self.a.capacity, self.b.capacity)
        for dp in self.both:
            dp.capacity = cap.copy()
            dp.controller.capacity = cap.copy()
        return {**out, "capacity": cap.tolist()}

    def set_allocator(self, method: str, alpha_max_deg: float | None = None) -> None:
        raise ValueError("allocation: a twin session compares two allocations fixed at its start; "
                         "start a new twin to compare others")

    def set_gains(self, group: str, values: dict) -> dict:
        if group == "allocation":
            self.set_allocator("")
        out = self.a.set_gains(group, dict(values))
        self.b.set_gains(group, dict(values))
        return out

    def gains(self) -> dict:
        return self.a.gains()

    def gain_schema(self) -> dict:
        return self.a.gain_schema()

    def presets(self) -> dict:
        return self.a.presets()


# ---------------------------------------------------------------------- the twin
class TwinSimulation:
    """Two Simulations of one scenario and seed, stepped together; see the module docstring."""

    def __init__(self, scenario: str | Path | Scenario, seed: int = 0, a: dict | TwinRun | None = None,
                 b: dict | TwinRun | None = None, dp_class=None, log_rows: int = 2 ** 17):
        cfg = parse_twin({"a": _as_dict(a) or {"allocation": "pinv"},
                          "b": _as_dict(b) or {"allocation": "rudder"}})
        if dp_class is None:
            from sim.dp.modes import DPSystem as dp_class
        self.config = cfg
        self.runs: dict[str, Simulation] = {}
        dps = {}
        for name in RUNS:
            sim = Simulation.from_scenario(scenario, seed)
            require_rudders(sim.vessel)
            dp = dp_class(sim.vessel, sim.scenario)
            run = getattr(cfg, name)
            dp.set_allocator(run.allocation, run.alpha_max_deg)
            sim.gnc = dp
            self.runs[name] = sim
            dps[name] = dp
        self.a, self.b = self.runs["a"], self.runs["b"]
        # The joystick and the integrator limit scale with the thrust capacity per axis, which depends on
        # the allocation; a common (smaller) capacity keeps the two runs' force demands identical.
        if hasattr(dps["a"], "capacity") and hasattr(dps["b"], "capacity"):
            cap = np.minimum(dps["a"].capacity, dps["b"].capacity)
            for dp in dps.values():
                dp.capacity = cap.copy()
                if hasattr(dp, "controller"):
                    dp.controller.capacity = cap.copy()
        self.dp = TwinDP(dps["a"], dps["b"])
        self.froude = froude_factors(self.a.vessel.scale)
        self.thrusters = tuple(self.a.actuators.names)
        self.k = froude_ratio(self.a.vessel)    # length over Cybership II's: the sway step is 0.3 k m
        self.mains = main_propellers(self.a.vessel)
        self.log = EnergyLog(log_rows, log_columns(self.thrusters))
        self._log_row()

    # ------------------------------------------------------------------ what the server reads
    @property
    def scenario(self) -> Scenario:
        return self.a.scenario

    @property
    def seed(self) -> int:
        return self.a.seed

    @property
    def vessel(self):
        return self.a.vessel

    @property
    def dt(self) -> float:
        return self.a.dt

    @property
    def control_every(self) -> int:
        return self.a.control_every

    @property
    def control_period(self) -> float:
        return self.a.control_period

    @property
    def step_count(self) -> int:
        return self.a.step_count

    @property
    def t(self) -> float:
        return self.a.t

    @property
    def environment(self):
        return self.a.environment

    def run_config(self) -> dict:
        """The effective allocation of each run (method, α_max, label)."""
        out = {}
        for name, dp in zip(RUNS, self.dp.both):
            method = getattr(dp, "allocation_method", getattr(self.config, name).allocation)
            alpha = float(dp.allocator.params.alpha_max_deg)
            label = METHOD_LABELS.get(method, method) + (f" α_max {alpha:g}°" if method != "pinv" else "")
            out[name] = {"allocation": method, "alpha_max_deg": alpha, "label": label}
        return out

    # ------------------------------------------------------------------ loop
    def step(self) -> None:
        self.a.step()
        self.b.step()
        if self.a.step_count != self.b.step_count:      # pragma: no cover - guards the invariant
            raise RuntimeError(f"twin out of lock-step: {self.a.step_count} vs {self.b.step_count}")
        self._log_row()

    def run(self, seconds: float) -> TwinSimulation:
        for _ in range(int(round(seconds / self.dt))):
            self.step()
        return self

    def _log_row(self) -> None:
        row = [self.a.t]
        for sim, dp in zip((self.a, self.b), self.dp.both):
            sp = _setpoint(dp)
            row += [*sim.x[:3], *sp, *sim.power, *sim.energy]
        self.log.append(row)

    # ------------------------------------------------------------------ commands (fanned out)
    def set_environment(self, changes: dict, ramp_s: float = 0.0):
        env = self.a.set_environment(changes, ramp_s)     # validated here; B gets the same, valid change
        self.b.set_environment(changes, ramp_s)
        return env

    def schedule(self, t: float, kind: str, payload: dict) -> dict:
        item = self.a.schedule(t, kind, payload)
        self.b.schedule(t, kind, payload)
        return item

    def message(self, text: str) -> dict:
        self.b.message(text)
        return self.a.message(text)

    @property
    def messages(self) -> list:
        return self.a.messages

    def set_fault(self, target: str, mode: str, magnitude: float = 0.0) -> None:
        self.a.set_fault(target, mode, magnitude)
        self.b.set_fault(target, mode, magnitude)

    def set_actuators(self, omega, delta) -> None:
        self.a.set_actuators(omega, delta)
        self.b.set_actuators(omega, delta)

    def set_tau(self, tau) -> None:
        self.a.set_tau(tau)
        self.b.set_tau(tau)

    # ------------------------------------------------------------------ output
    def energies(self) -> dict:
        """{a, b: breakdown [J]} from the simulations' running integrals."""
        return {r: energy_breakdown(sim.energy, self.thrusters, self.mains) for r, sim in self.runs.items()}

    def ratios(self) -> dict:
        """E_b / E_a per actuator, mains and total (None while run A has used no energy)."""
        e = self.energies()
        return {k: _ratio(e["b"][k], e["a"][k]) for k in e["a"]}

    def twin_summary(self) -> dict:
        e = self.energies()
        fr = self.froude
        wh = {r: {k: v / J_PER_WH for k, v in e[r].items()} for r in RUNS}
        errors = {}
        for name, sim, dp in zip(RUNS, (self.a, self.b), self.dp.both):
            sp = _setpoint(dp)
            d = math.atan2(math.sin(sim.x[2] - sp[2]), math.cos(sim.x[2] - sp[2]))
            errors[name] = {"north": sim.x[0] - sp[0], "east": sim.x[1] - sp[1],
                            "position": math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]),
                            "heading_deg": math.degrees(d)}
        power = {name: {**{n: float(p) for n, p in zip(self.thrusters, sim.power)}, "total": float(sum(sim.power))}
                 for name, sim in zip(RUNS, (self.a, self.b))}
        return {
            "runs": self.run_config(),
            "thrusters": list(self.thrusters),
            "mains": list(self.mains),
            "lockstep": self.a.step_count == self.b.step_count,
            "energy_wh": wh,
            "energy_wh_full": {r: {k: v * fr["energy"] for k, v in wh[r].items()} for r in RUNS},
            "power_w": power,
            "power_w_full": {r: {k: v * fr["power"] for k, v in power[r].items()} for r in RUNS},
            "ratio": self.ratios(),
            "error": errors,
            "froude": {**fr, "t_full": self.t * fr["time"]},
            "k": self.k,
            "log": {"rows": self.log.n, "stride": self.log.stride},
        }

    def snapshot(self) -> dict:
        """Run A's snapshot at the top level (every page and the 3D view work on a twin as on one
        session), run B's under "b", and the comparison under "twin"."""
        snap = self.a.snapshot()
        snap["b"] = self.b.snapshot()
        snap["twin"] = self.twin_summary()
        return snap


def _setpoint(dp) -> tuple[float, float, float]:
    ref = getattr(dp, "reference", None)
    if ref is None:
        return (math.nan, math.nan, math.nan)
    sp = ref.setpoint
    return (float(sp[0]), float(sp[1]), float(sp[2]))


def _as_dict(run):
    if run is None:
        return None
    return run.model_dump() if isinstance(run, BaseModel) else dict(run)
