"""Sensors: position reference, heading and IMU, each with fault hooks (docs/theory/sensors.md).

Each sensor samples on its own grid of physics steps (rate rounded to a whole number of steps),
draws its noise from its own seeded stream, and holds its latest sample in between.
Faults (the signal-quality list of Sec. 1.1.1): dropout, freeze, jump, drift, noisy.
  - position: jump/drift magnitude in m (m/s) added to North
  - heading: jump/drift magnitude in deg (deg/s)
  - imu: jump/drift magnitude in m/s² (m/s³) added to the surge accelerometer bias
  - noisy: noise std multiplied by (1 + magnitude)
Redundant sensors (docs/theory/sensors.md §6): up to three position references (`position`, `position2`,
`position3`), three gyrocompasses (`heading`…`heading3`) and two anemometers (`wind`, `wind2`), each with its
own settings and seeded stream; the DP system pools them (sim/dp/references.py).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim.config import SensorSettings
from sim.interfaces import Measurements, Sample
from sim.names import SENSOR_FAULT_MODES as FAULT_MODES
from sim.names import SENSOR_NAMES


class NotFitted(ValueError):
    """A sensor of a valid name that this vessel does not have."""


@dataclass
class Fault:
    mode: str = "none"
    magnitude: float = 0.0
    since: float = 0.0

    def offset(self, t: float) -> float:
        if self.mode == "jump":
            return self.magnitude
        if self.mode == "drift":
            return self.magnitude * (t - self.since)
        return 0.0

    def noise_factor(self) -> float:
        return 1.0 + abs(self.magnitude) if self.mode == "noisy" else 1.0


def _age(t: float, t_sample: float) -> float:
    return t - t_sample if math.isfinite(t_sample) else 0.0


def steps_per_sample(rate: float, dt: float) -> int:
    return max(1, int(round(1.0 / (rate * dt))))


class _Sampled:
    """Common sample-and-hold and fault logic."""

    def __init__(self, every: int, rng: np.random.Generator, fault_mode: str, fault_mag: float):
        self.every = every
        self.rng = rng
        self.fault = Fault(fault_mode, fault_mag, 0.0)
        self.valid = True
        self.new = False
        self.t_sample = -math.inf

    def set_fault(self, mode: str, magnitude: float, t: float) -> None:
        if mode not in FAULT_MODES:
            raise ValueError(f"fault mode: must be one of {', '.join(FAULT_MODES)}, got {mode!r}")
        self.fault = Fault(mode, float(magnitude), t)

    def fresh(self, step: int, n_noise: int) -> list[float] | None:
        """On a sample step, draw the noise (always, so the stream does not depend on faults) and apply
        dropout/freeze. Returns the noise draws when a fresh value should be taken, else None."""
        if step % self.every:
            return None
        noise = self.rng.standard_normal(n_noise).tolist()
        mode = self.fault.mode
        self.valid = mode != "dropout"
        self.new = self.valid
        return noise if mode not in ("dropout", "freeze") else None

    def stamp(self, t: float) -> None:
        self.t_sample = t


class PositionReference(_Sampled):
    def __init__(self, cfg, dt: float, rng: np.random.Generator):
        super().__init__(steps_per_sample(cfg.rate, dt), rng, cfg.fault.mode, cfg.fault.magnitude)
        self.noise = cfg.noise
        self.delay_steps = int(round(cfg.delay / dt))
        self.buffer: deque = deque(maxlen=self.delay_steps + 1)
        self.value = np.zeros(2)

    def sample(self, step: int, t: float, true_ne) -> None:
        self.buffer.append(true_ne)
        n = self.fresh(step, 2)
        if n is None:
            return
        f, sd = self.fault, self.noise * self.fault.noise_factor()
        north, east = self.buffer[0]
        self.value = np.array([north + n[0] * sd + f.offset(t), east + n[1] * sd])
        self.stamp(t)


class HeadingSensor(_Sampled):
    def __init__(self, cfg, dt: float, rng: np.random.Generator):
        super().__init__(steps_per_sample(cfg.rate, dt), rng, cfg.fault.mode, cfg.fault.magnitude)
        self.noise = math.radians(cfg.noise_deg)
        self.value = 0.0

    def sample(self, step: int, t: float, true_psi: float) -> None:
        n = self.fresh(step, 1)
        if n is None:
            return
        psi = true_psi + n[0] * self.noise * self.fault.noise_factor() + math.radians(self.fault.offset(t))
        self.value = math.atan2(math.sin(psi), math.cos(psi))
        self.stamp(t)


class Imu(_Sampled):
    """Accelerometers (specific force, 3.16-3.18) and rate gyros, with noise, bias and lever arm."""

    def __init__(self, cfg, dt: float, rng: np.random.Generator, g: float, lever_arm):
        super().__init__(steps_per_sample(cfg.rate, dt), rng, cfg.fault.mode, cfg.fault.magnitude)
        self.cfg = cfg
        self.g = g
        self.lever = tuple(float(v) for v in lever_arm)
        self.bias = tuple(float(v) for v in cfg.accel_bias)
        self._accel = (0.0, 0.0, -g)
        self._accel_comp = (0.0, 0.0, 0.0)
        self._gyro = (0.0, 0.0, 0.0)
        lp = cfg.lowpass_hz
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * lp * dt * self.every) if lp > 0 else 1.0

    def sample(self, step: int, t: float, acc_b, gyro_true, r_dot: float, tilt, tilt_comp) -> None:
        """acc_b: true acceleration of the body origin in b (3); tilt: (roll, pitch) true; tilt_comp: what the
        VRU knows."""
        n = self.fresh(step, 6)
        if n is None:
            return
        cfg, f = self.cfg, self.fault
        r = gyro_true[2]
        x, y, _ = self.lever
        g = _gravity(self.g, *tilt)
        gc = g if tilt_comp == tilt else _gravity(self.g, *tilt_comp)
        na, ng = cfg.accel_noise * f.noise_factor(), cfg.gyro_noise * f.noise_factor()
        bx = self.bias[0] + f.offset(t)
        # Lever arm (3.13) in the plane: a_I = a + (S²(ω) + S(ω̇)) p_bI; specific force f = a − g^b (3.16).
        spec = (acc_b[0] - r * r * x - r_dot * y - g[0] + bx + n[0] * na,
                acc_b[1] - r * r * y + r_dot * x - g[1] + self.bias[1] + n[1] * na,
                acc_b[2] - g[2] + self.bias[2] + n[2] * na)
        gyro = (gyro_true[0] + n[3] * ng, gyro_true[1] + n[4] * ng, gyro_true[2] + cfg.gyro_bias + n[5] * ng)
        a = self.alpha
        if a < 1.0:
            spec = tuple(p + a * (q - p) for p, q in zip(self._accel, spec))
            gyro = tuple(p + a * (q - p) for p, q in zip(self._gyro, gyro))
        self._accel, self._gyro = spec, gyro
        # Static g-compensation (3.29): â = y_acc + R̂ g^p with the VRU's roll/pitch.
        self._accel_comp = (spec[0] + gc[0], spec[1] + gc[1], spec[2] + gc[2])
        self.stamp(t)

    # Arrays for readers; the hot path keeps tuples.
    @property
    def accel(self) -> np.ndarray:
        return np.array(self._accel)

    @property
    def accel_comp(self) -> np.ndarray:
        return np.array(self._accel_comp)

    @property
    def gyro(self) -> np.ndarray:
        return np.array(self._gyro)


class Anemometer(_Sampled):
    """True wind speed and direction with noise (faults: jump/drift on the speed in m/s)."""

    def __init__(self, cfg, dt: float, rng: np.random.Generator):
        super().__init__(steps_per_sample(cfg.rate, dt), rng, cfg.fault.mode, cfg.fault.magnitude)
        self.noise, self.noise_dir = cfg.noise, math.radians(cfg.noise_deg)
        self.value = (0.0, 0.0)

    def sample(self, step: int, t: float, speed: float, direction: float) -> None:
        n = self.fresh(step, 2)
        if n is None:
            return
        k = self.fault.noise_factor()
        self.value = (max(0.0, speed + n[0] * self.noise * k + self.fault.offset(t)),
                      direction + n[1] * self.noise_dir * k)
        self.stamp(t)


def _gravity(g: float, roll: float, pitch: float) -> tuple[float, float, float]:
    """g^b = g [−sin θ, sin φ cos θ, cos φ cos θ] (3.17)."""
    cp = math.cos(pitch)
    return -g * math.sin(pitch), g * math.sin(roll) * cp, g * math.cos(roll) * cp


class Sensors:
    def __init__(self, cfg: SensorSettings, dt: float, rngs: list[np.random.Generator], g: float, lever_arm,
                 extra_rngs: dict | None = None):
        """rngs: position, heading, imu, anemometer; extra_rngs: {"position2": rng, ...} for the redundant ones."""
        self.position = PositionReference(cfg.position, dt, rngs[0])
        self.heading = HeadingSensor(cfg.heading, dt, rngs[1])
        self.imu = Imu(cfg.imu, dt, rngs[2], g, lever_arm)
        self.wind = Anemometer(cfg.wind, dt, rngs[3])
        extra = extra_rngs or {}
        self.positions = [self.position] + [PositionReference(c, dt, extra[f"position{i + 2}"])
                                            for i, c in enumerate(cfg.position_extra)]
        self.headings = [self.heading] + [HeadingSensor(c, dt, extra[f"heading{i + 2}"])
                                          for i, c in enumerate(cfg.heading_extra)]
        self.winds = [self.wind] + [Anemometer(c, dt, extra[f"wind{i + 2}"]) for i, c in enumerate(cfg.wind_extra)]
        self.position_cfg = [cfg.position, *cfg.position_extra]
        self.heading_cfg = [cfg.heading, *cfg.heading_extra]
        self.wind_cfg = [cfg.wind, *cfg.wind_extra]
        self._named = {"position": self.position, "heading": self.heading, "imu": self.imu, "wind": self.wind}
        for base, group in (("position", self.positions), ("heading", self.headings), ("wind", self.winds)):
            for i, sensor in enumerate(group[1:], start=1):
                self._named[_name(base, i)] = sensor
        self.redundant = len(self.positions) > 1 or len(self.headings) > 1 or len(self.winds) > 1

    def by_name(self, name: str) -> _Sampled:
        try:
            return self._named[name]
        except KeyError:
            if name in SENSOR_NAMES:       # a valid name, not on this vessel (the server answers 409)
                raise NotFitted(f"sensor: {name!r} is not fitted on this vessel (fitted: {', '.join(self._named)})") \
                    from None
            raise ValueError(f"sensor: must be one of {', '.join(self._named)}, got {name!r}") from None

    def names(self) -> list[str]:
        return list(self._named)

    def measurements(self, t: float) -> Measurements:
        """The GNC's view at a control instant; clears the 'new sample' flags."""
        p, h, i = self.position, self.heading, self.imu
        m = Measurements(t=t, position=p.value.copy(), position_valid=p.valid, position_new=p.new and p.valid,
                         heading=h.value, heading_valid=h.valid, heading_new=h.new and h.valid,
                         accel=i.accel, accel_comp=i.accel_comp, gyro=i.gyro,
                         imu_valid=i.valid, position_age=_age(t, p.t_sample), heading_age=_age(t, h.t_sample),
                         wind_speed=self.wind.value[0], wind_direction=self.wind.value[1],
                         wind_valid=self.wind.valid)
        if self.redundant:
            # every sensor as a Sample (names as in by_name), for the DP system's pooling and voting
            m.position_refs = tuple(Sample(_name("position", k), tuple(s.value.tolist()), s.valid,
                                           s.new and s.valid, _age(t, s.t_sample))
                                    for k, s in enumerate(self.positions))
            m.gyros = tuple(Sample(_name("heading", k), (s.value,), s.valid, s.new and s.valid, _age(t, s.t_sample))
                            for k, s in enumerate(self.headings))
            m.winds = tuple(Sample(_name("wind", k), tuple(s.value), s.valid, s.new and s.valid, _age(t, s.t_sample))
                            for k, s in enumerate(self.winds))
            for s in (*self.positions, *self.headings, *self.winds):
                s.new = False
        p.new = h.new = i.new = False
        return m

    def snapshot(self, t: float) -> dict:
        p, h, i = self.position, self.heading, self.imu
        snap = {
            "position": {"value": p.value.tolist(), "valid": p.valid,
                         "age": t - p.t_sample if p.t_sample > -1e300 else None},
            "heading": {"value": h.value, "valid": h.valid},
            "imu": {"accel": i.accel.tolist(), "accel_comp": i.accel_comp.tolist(), "gyro": i.gyro.tolist(),
                    "valid": i.valid},
            "wind": {"speed": self.wind.value[0], "direction": self.wind.value[1], "valid": self.wind.valid},
            "faults": {n: {"mode": s.fault.mode, "magnitude": s.fault.magnitude} for n, s in self._named.items()},
        }
        if self.redundant:
            snap["redundant"] = {
                "position": [{"name": _name("position", k), "kind": c.kind, "value": s.value.tolist(), "valid": s.valid}
                             for k, (s, c) in enumerate(zip(self.positions, self.position_cfg))],
                "heading": [{"name": _name("heading", k), "value": s.value, "valid": s.valid}
                            for k, s in enumerate(self.headings)],
                "wind": [{"name": _name("wind", k), "speed": s.value[0], "direction": s.value[1], "valid": s.valid}
                         for k, s in enumerate(self.winds)]}
        return snap


def _name(base: str, k: int) -> str:
    return base if k == 0 else f"{base}{k + 1}"
