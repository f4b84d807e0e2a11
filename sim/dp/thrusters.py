"""Thruster status for the DP system: which thrusters the allocation may use, and failures found from the
feedback (docs/theory/allocation.md §9).

A thruster is in the allocation when the operator has it enabled for DP and its drive reports it ready (a trip
drops the ready signal: the DP system is told). Failures it is not told about are found by comparing each
feedback (shaft speed, rudder angle) with what the actuator should do with the commands it was given: the
monitor runs the actuators' nominal dynamics (first-order shaft-speed lag, rate-limited rudders:
docs/theory/vessel-and-environment.md §2) on the commands and raises an alarm, with its likely cause, when a
feedback stays away from that expectation for `PERSIST` seconds:
  - shaft faster than expected and near its limit: running away to full thrust;
  - shaft slower than expected in the same direction: thrust loss (the share of thrust, ∝ ω² (E.5));
  - rudder not moving while it should: stuck.
"""
from __future__ import annotations

import math

PERSIST = 1.0               # [s] a mismatch must last this long before the alarm
OMEGA_TOL = (0.05, 0.10)    # shaft-speed tolerance: share of ω_max + share of the expected speed
DELTA_TOL = math.radians(3.0)


class ThrusterMonitor:
    """One per DP system, for the vessel's layout: ω per thruster, δ per rudder (in the layout's order)."""

    def __init__(self, vessel, ideal: bool = False):
        units = vessel.thrusters
        self.names = tuple(t.name for t in units)
        n = len(units)
        self.rudder_of = tuple(i for i, t in enumerate(units) if getattr(t, "rudder", None) is not None)
        rudders = [units[i].rudder for i in self.rudder_of]
        self.omega_max = tuple(t.omega_max for t in units)
        self.delta_max = tuple(math.radians(r.delta_max_deg) for r in rudders)
        self.tc = (0.0,) * n if ideal else tuple(t.time_constant for t in units)
        self.rate = tuple(math.inf if (ideal or r.rate_max_deg <= 0) else math.radians(r.rate_max_deg)
                          for r in rudders)
        m = len(rudders)
        self.enabled = [True] * n                # the operator's choice
        self.ready = [True] * n                  # the drives' ready signals
        self._w = [0.0] * n                      # expected shaft speeds [rev/s]
        self._d = [0.0] * m                      # expected rudder angles [rad]
        self._cmd: tuple | None = None           # the last command: (ω, δ), clamped as the drives clamp it
        self._bad_w = [0.0] * n                  # time each feedback has been off [s]
        self._bad_d = [0.0] * m
        self.faults: list[str | None] = [None] * n      # detected cause per thruster (the alarm)
        self.details: list[str | None] = [None] * n     # its numbers
        self.rudder_faults: list[str | None] = [None] * m
        self.rudder_details: list[str | None] = [None] * m
        self.alarms: list[str] = []
        self._k, self._k_for = [0.0] * n, None

    @property
    def available(self) -> tuple[bool, ...]:
        return tuple(e and r for e, r in zip(self.enabled, self.ready))

    def set_enabled(self, name: str, enabled: bool) -> None:
        if name not in self.names:
            raise ValueError(f"thruster: unknown thruster {name!r} (allowed: {', '.join(self.names)})")
        self.enabled[self.names.index(name)] = bool(enabled)

    def commanded(self, omega, delta) -> None:
        """The command sent to the drives this control period (held until the next)."""
        w, d = _floats(omega), _floats(delta)
        self._cmd = (tuple(max(-m, min(m, x)) for x, m in zip(w, self.omega_max)),
                     tuple(max(-m, min(m, x)) for x, m in zip(d, self.delta_max)))

    def update(self, omega_fb, delta_fb, ready, h: float) -> None:
        """Advance the expectation over the period just ended (under the last command) and compare."""
        if ready is not None:
            self.ready = [bool(r) for r in ready]
        if omega_fb is None or delta_fb is None:
            return
        if self._cmd is not None:
            w_cmd, d_cmd = self._cmd
            if self._k_for != h:            # the shaft-lag factors e^{−h/T}, per control period length
                self._k = [math.exp(-h / tc) if tc > 0 else 0.0 for tc in self.tc]
                self._k_for = h
            for i, k in enumerate(self._k):
                self._w[i] = w_cmd[i] + (self._w[i] - w_cmd[i]) * k
            for j, rate in enumerate(self.rate):
                step = rate * h
                self._d[j] += max(-step, min(step, d_cmd[j] - self._d[j]))
        for i, m in enumerate(self.omega_max):
            fb, exp = float(omega_fb[i]), self._w[i]
            if not self.ready[i]:            # a trip is reported: expect what it does (it stops)
                self._w[i], self._bad_w[i], self.faults[i], self.details[i] = fb, 0.0, None, None
                continue
            off = abs(fb - exp) > OMEGA_TOL[0] * m + OMEGA_TOL[1] * abs(exp)
            self._bad_w[i] = self._bad_w[i] + h if off else 0.0
            if self._bad_w[i] >= PERSIST:
                self.faults[i], self.details[i] = self._cause(i, fb, exp)
            elif not off:
                self.faults[i] = self.details[i] = None
        for j, unit in enumerate(self.rudder_of):
            fb, exp = float(delta_fb[j]), self._d[j]
            off = abs(fb - exp) > DELTA_TOL
            self._bad_d[j] = self._bad_d[j] + h if off else 0.0
            if self._bad_d[j] >= PERSIST:
                self.rudder_faults[j] = f"{self.names[unit]} rudder not following its command: stuck rudder"
                self.rudder_details[j] = f"at {math.degrees(fb):.1f}° for {math.degrees(exp):.1f}°"
            elif not off:
                self.rudder_faults[j] = self.rudder_details[j] = None
        self.alarms = self._alarms()

    def _cause(self, i: int, fb: float, exp: float) -> tuple[str, str]:
        """(the alarm, a steady text; the detail with the numbers)."""
        name, m = self.names[i], self.omega_max[i]
        numbers = f"{fb:.1f} rev/s for {exp:.1f}"
        if abs(fb) >= 0.9 * m and (fb * exp < 0.0 or abs(fb) > abs(exp)):
            return (f"{name} thruster at full thrust {'ahead' if fb > 0 else 'astern'} against its command: runaway",
                    numbers)
        if fb * exp >= 0.0 and abs(fb) < abs(exp):
            share = (fb / exp) ** 2 if exp else 0.0
            return f"{name} thruster short of its command: thrust loss", f"{numbers}, about {100 * (1 - share):.0f} %"
        return f"{name} thruster not following its command", numbers

    def _alarms(self) -> list[str]:
        if all(self.ready) and all(self.enabled) and not any(self.faults) and not any(self.rudder_faults):
            return []                        # the usual case, every control period: nothing to say
        out = []
        for i, name in enumerate(self.names):
            if not self.ready[i]:
                out.append(f"{name} thruster tripped: out of the allocation")
            elif not self.enabled[i]:
                out.append(f"{name} thruster disabled for DP by the operator")
            if self.faults[i]:
                out.append(self.faults[i])
        out.extend(f for f in self.rudder_faults if f)
        return out

    def snapshot(self) -> list[dict]:
        out = []
        for i, n in enumerate(self.names):
            d = {"name": n, "enabled": self.enabled[i], "ready": self.ready[i], "available": self.available[i],
                 "fault": self.faults[i], "detail": self.details[i]}
            if i in self.rudder_of:
                j = self.rudder_of.index(i)
                d.update(rudder_fault=self.rudder_faults[j], rudder_detail=self.rudder_details[j])
            out.append(d)
        return out


def _floats(v) -> list:
    """A command vector (array or sequence) as a list of floats."""
    return v.tolist() if hasattr(v, "tolist") else [float(x) for x in v]
