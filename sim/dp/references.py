"""Redundant sensors: pooling of the position references, voting of the gyrocompasses, the anemometers
(docs/theory/sensors.md §6). Runs before the innovation supervisor (sim/dp/innovation.py), which then sees
one pooled position and one voted heading, as with a single sensor.

Per sensor and control period, in this order:
  1. selection: the operator's choice (a deselected sensor is left out, weight 0);
  2. validity: the sensor's own status (a lost one is left out);
  3. freeze test: `FREEZE_SAMPLES` new samples in a row with the same value (a sensor with noise cannot repeat
     itself; one configured without noise is never called frozen);
  4. variance test: the variance seen in the sensor's second differences, x_k − 2x_{k−1} + x_{k−2}
     (6σ² for white noise, the vessel's own motion is second order in the sample interval), beyond
     VARIANCE_RATIO × its nominal variance;
  5. with three or more left, the median test: a sensor farther than its limit from the component-wise
     median (headings: the angular median) is rejected; with two left that disagree, the one farther from
     the estimate's prediction is rejected (the prediction test);
  6. the ones left are pooled with weights inversely proportional to their variance (the larger of the
     nominal and the estimated one): x̂ = Σ wᵢ xᵢ, wᵢ = σᵢ⁻² / Σⱼ σⱼ⁻² (the minimum-variance unbiased mean).
With one sensor of a kind and nothing configured beyond the thesis' set, nothing here runs: the loop's
measurements go to the observer unchanged (bit for bit).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from sim.frames import wrap
from sim.interfaces import Measurements
from sim.names import GYROS, POSITION_REFS, SENSOR_NAMES, WIND_SENSORS

FREEZE_SAMPLES = 5        # identical new samples in a row before a sensor is called frozen
VARIANCE_RATIO = 9.0      # estimated/nominal variance beyond which a sensor is rejected as noisy (3σ)
VARIANCE_SAMPLES = 20     # samples in the variance estimate's exponential window
VARIANCE_WARMUP = 10      # samples before the variance test judges
VARIANCE_CAP = 25.0       # one second difference counts for at most this × the nominal variance
MEDIAN_SIGMAS = 5.0       # a sensor farther than this many σ of its difference to the median is rejected ...
MEDIAN_MIN = (0.05, math.radians(1.0), 1.0)   # ... and never for less: m, rad, m/s (position, heading, wind)
NOISE_FLOOR = (1e-3, math.radians(0.05), 0.05)   # σ assumed for a sensor configured without noise
ALARM_DELAY = 0.5         # [s] a sensor left out this long raises its alarm (a single stray sample does not)

CAUSE = {"frozen": "identical samples (freeze test)", "noisy": "variance beyond its nominal (variance test)"}
KIND_LABEL = {"camera": "Camera", "dgnss": "DGNSS", "hpr": "HPR", "laser": "Laser"}


def inverse_variance_weights(variances) -> list[float]:
    """wᵢ = σᵢ⁻² / Σⱼ σⱼ⁻²: the weights of the minimum-variance unbiased mean of independent measurements."""
    inv = [1.0 / v for v in variances]
    total = sum(inv)
    return [x / total for x in inv]


def median(values) -> float:
    """The median (the mean of the middle two for an even count)."""
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def angular_median(angles, around: float) -> float:
    """The median of angles taken as deviations from `around` in [−π, π) (no jump at ±π)."""
    return wrap(around + median(wrap(a - around) for a in angles))


@dataclasses.dataclass
class FreezeTest:
    """A sensor whose last `n` new samples are all the same value is frozen (until it changes)."""
    n: int = FREEZE_SAMPLES
    count: int = 0
    last: tuple | None = None

    def update(self, value: tuple) -> bool:
        self.count = self.count + 1 if value == self.last else 0
        self.last = value
        return self.frozen

    @property
    def frozen(self) -> bool:
        return self.count + 1 >= self.n      # count: repeats of the first of the run


@dataclasses.dataclass
class VarianceTest:
    """Variance per axis from second differences: E[(x_k − 2x_{k−1} + x_{k−2})²] = 6σ² for white noise."""
    nominal: float = 1.0          # nominal variance
    angle: bool = False
    window: int = VARIANCE_SAMPLES
    variance: float = 0.0
    samples: int = 0
    _x1: tuple | None = None
    _x2: tuple | None = None

    def update(self, x: tuple) -> float:
        if self._x1 is not None and self._x2 is not None:
            d = [_d(_d(a, b, self.angle), _d(b, c, self.angle), False) for a, b, c in zip(x, self._x1, self._x2)]
            # capped at CAP × the nominal variance: a jump (two large differences) is the median test's, a
            # noisy sensor stays above the test's ratio
            v = min(sum(e * e for e in d) / (6.0 * len(d)), VARIANCE_CAP * self.nominal)
            a = 1.0 / self.window if self.samples >= self.window else 1.0 / (self.samples + 1)
            self.variance += a * (v - self.variance)
            self.samples += 1
        self._x2, self._x1 = self._x1, x
        return self.variance

    def reset(self) -> None:
        self.variance, self.samples, self._x1, self._x2 = 0.0, 0, None, None


def _d(a: float, b: float, angle: bool) -> float:
    return wrap(a - b) if angle else a - b


class Channel:
    """One kind of sensor (position references, gyrocompasses or anemometers): tests, vote and pool."""

    def __init__(self, kind: str, names, labels, sigmas, idx: int):
        self.kind = kind                          # "position" | "heading" | "wind"
        self.names = list(names)
        self.labels = list(labels)
        self.sigma = [max(s, NOISE_FLOOR[idx]) for s in sigmas]
        self.noiseless = [s <= 0.0 for s in sigmas]
        self.median_min = MEDIAN_MIN[idx]
        self.angle = kind == "heading"
        self.selected = [True] * len(self.names)
        self.freeze = [FreezeTest() for _ in self.names]
        self.var = [VarianceTest(nominal=s * s, angle=self.angle) for s in self.sigma]
        self.status = ["ok"] * len(self.names)
        self.weight = [0.0] * len(self.names)
        self.detail = [""] * len(self.names)
        self.cause = [""] * len(self.names)
        self.pooled: tuple | None = None
        self.since: list[float | None] = [None] * len(self.names)   # when each one's present status began
        self.t = 0.0

    def select(self, name: str, selected: bool) -> None:
        i = self.names.index(name)
        self.selected[i] = bool(selected)
        if not selected:              # judged afresh when it comes back
            self.freeze[i], self.var[i] = FreezeTest(), VarianceTest(nominal=self.sigma[i] ** 2, angle=self.angle)

    def variance(self, i: int) -> float:
        return max(self.sigma[i] ** 2, self.var[i].variance if self.var[i].samples >= VARIANCE_WARMUP else 0.0)

    def limit(self, i: int, others, var) -> float:
        """Rejection limit of sensor i against a value made of `others`: K σ of the difference (the median's
        variance taken as the smallest of the others'); var: each sensor's variance this period."""
        v = var[i] + min((var[j] for j in others if j != i), default=var[i])
        return max(self.median_min, MEDIAN_SIGMAS * math.sqrt(v))

    def update(self, samples, predicted: tuple | None, t: float = 0.0, vel: tuple | None = None) -> list[int]:
        """The indices pooled this period; statuses and weights are set for all. `vel`: the estimated rate
        (N, E velocity or yaw rate) that brings each sample to the control instant before the comparison
        (a late reference is not an outlier)."""
        left = self._tests(samples)
        var = [self.variance(i) for i in range(len(self.names))]
        values = [self._vector(samples[i].value) for i in left]
        if vel is not None and self.kind != "wind":
            values = [tuple(x + samples[i].age * v for x, v in zip(val, vel)) for i, val in zip(left, values)]
        if len(left) >= 3:
            mid = self._median(values)
            keep = []
            for i, x in zip(left, values):
                dev = self._dist(x, mid)
                if dev > self.limit(i, left, var):
                    self.status[i] = "rejected"
                    self.cause[i] = "median test"
                    self.detail[i] = f"{dev * self._k():.2f} {self._unit()} from the median of {len(left)}"
                else:
                    keep.append(i)
            left = keep
        elif len(left) == 2 and predicted is not None:
            a, b = left
            xa, xb = values
            gap = self._dist(xa, xb)
            if gap > self.limit(a, left, var) + self.limit(b, left, var):
                p = self._vector(predicted)
                bad = a if self._dist(xa, p) > self._dist(xb, p) else b
                self.status[bad] = "rejected"
                self.cause[bad] = "disagrees with the other one, farther from the estimate"
                self.detail[bad] = f"{gap * self._k():.2f} {self._unit()} from the other one, farther from the " \
                                   "estimate"
                left = [b if bad == a else a]
        w = inverse_variance_weights([var[i] for i in left]) if left else []
        self.weight = [0.0] * len(self.names)
        for i, wi in zip(left, w):
            self.weight[i] = wi
        for i, st in enumerate(self.status):
            if st in ("ok", "deselected"):
                self.since[i] = None
            elif self.since[i] is None:
                self.since[i] = t
        self.t = t
        return left

    def alarming(self, i: int) -> bool:
        return self.since[i] is not None and self.t - self.since[i] >= ALARM_DELAY - 1e-9

    def _tests(self, samples) -> list[int]:
        left = []
        for i, s in enumerate(samples):
            self.detail[i] = ""
            if not self.selected[i]:
                self.status[i] = "deselected"
                continue
            if not s.valid:
                self.status[i] = "lost"
                continue
            if s.new:
                self.freeze[i].update(s.value)
                self.var[i].update(s.value)
            if self.freeze[i].frozen and not self.noiseless[i]:
                self.status[i] = "frozen"
                self.detail[i] = f"{self.freeze[i].count + 1} identical samples"
                continue
            v = self.var[i]
            if v.samples >= VARIANCE_WARMUP and v.variance > VARIANCE_RATIO * self.sigma[i] ** 2:
                self.status[i] = "noisy"
                self.detail[i] = f"σ {math.sqrt(v.variance) * self._k():.3g} {self._unit()} against " \
                                 f"{self.sigma[i] * self._k():.3g} {self._unit()} nominal"
                continue
            self.status[i] = "ok"
            left.append(i)
        return left

    # -- geometry per kind: positions and winds are vectors (wind in Earth axes), headings angles
    def _vector(self, value: tuple) -> tuple:
        if self.kind == "wind":
            return value[0] * math.cos(value[1]), value[0] * math.sin(value[1])
        return tuple(value)

    def _median(self, values) -> tuple:
        if self.angle:
            return (angular_median([v[0] for v in values], values[0][0]),)
        return tuple(median(c) for c in zip(*values))

    def _dist(self, a: tuple, b: tuple) -> float:
        if self.angle:
            return abs(wrap(a[0] - b[0]))
        return math.hypot(*(x - y for x, y in zip(a, b)))

    def _k(self) -> float:
        return 180.0 / math.pi if self.angle else 1.0

    def _unit(self) -> str:
        return "°" if self.angle else "m/s" if self.kind == "wind" else "m"


class References:
    """All redundant sensors of a DP system: `pool(meas)` gives the observer's Measurements."""

    def __init__(self, sensors_cfg=None):
        pos = [sensors_cfg.position, *sensors_cfg.position_extra] if sensors_cfg is not None else []
        head = [sensors_cfg.heading, *sensors_cfg.heading_extra] if sensors_cfg is not None else []
        wind = [sensors_cfg.wind, *sensors_cfg.wind_extra] if sensors_cfg is not None else []
        counts = {}
        labels = []
        for c in pos:
            counts[c.kind] = counts.get(c.kind, 0) + 1
            labels.append(f"{KIND_LABEL[c.kind]} {counts[c.kind]}")
        self.position = Channel("position", POSITION_REFS[:len(pos)], labels, [c.noise for c in pos], 0)
        self.kinds = [c.kind for c in pos]
        self.heading = Channel("heading", GYROS[:len(head)], [f"Gyro {k + 1}" for k in range(len(head))],
                               [math.radians(c.noise_deg) for c in head], 1)
        self.wind = Channel("wind", WIND_SENSORS[:len(wind)], [f"Wind {k + 1}" for k in range(len(wind))],
                            [c.noise for c in wind], 2)
        self.channels = {"position": self.position, "heading": self.heading, "wind": self.wind}
        self.alarms: list[str] = []

    def channel_of(self, name: str) -> Channel:
        if name not in SENSOR_NAMES:
            raise ValueError(f"sensor: unknown sensor {name!r} (allowed: {', '.join(SENSOR_NAMES)})")
        for ch in self.channels.values():
            if name in ch.names:
                return ch
        have = [n for ch in self.channels.values() for n in ch.names]
        raise ValueError(f"sensor: {name!r} is not fitted on this vessel (fitted: {', '.join(have)})")

    def select(self, name: str, selected: bool) -> dict:
        ch = self.channel_of(name)
        ch.select(name, selected)
        return {"sensor": name, "selected": bool(selected)}

    def pool(self, meas: Measurements, predicted_ne: tuple | None = None, predicted_psi: float | None = None,
             vel_ne: tuple | None = None, yaw_rate: float | None = None) -> Measurements:
        """The measurements with the pooled position, the voted heading and the pooled wind. The predictions
        (the estimate's position and heading, wave motion included) settle a disagreement of two; the rates
        bring late samples to the control instant for the comparisons."""
        if not meas.position_refs:
            return self._single(meas)        # the thesis' set: one of each, nothing to pool
        out = {}
        p = self.position
        left = p.update(meas.position_refs, predicted_ne, meas.t, vel_ne)
        if left:
            refs = meas.position_refs
            if len(left) == 1:               # exactly its value
                s = refs[left[0]]
                ne, age = s.value, s.age
            else:
                w = [p.weight[i] for i in left]
                ne = tuple(sum(wi * refs[i].value[k] for wi, i in zip(w, left)) for k in range(2))
                age = sum(wi * refs[i].age for wi, i in zip(w, left))
            p.pooled = ne
            out.update(position=_array(ne), position_valid=True, position_age=age,
                       position_new=any(refs[i].new for i in left))
        else:
            held = p.pooled if p.pooled is not None else tuple(meas.position.tolist())
            out.update(position=_array(held), position_valid=False, position_new=False)
        g = self.heading
        left = g.update(meas.gyros, None if predicted_psi is None else (predicted_psi,), meas.t,
                        None if yaw_rate is None else (yaw_rate,))
        if left:
            gy = meas.gyros
            if len(left) == 1:
                s = gy[left[0]]
                psi, age = s.value[0], s.age
            else:
                ref = gy[left[0]].value[0]
                psi = wrap(ref + sum(g.weight[i] * wrap(gy[i].value[0] - ref) for i in left))
                age = sum(g.weight[i] * gy[i].age for i in left)
            g.pooled = (psi,)
            out.update(heading=psi, heading_valid=True, heading_age=age, heading_new=any(gy[i].new for i in left))
        else:
            out.update(heading=g.pooled[0] if g.pooled else meas.heading, heading_valid=False, heading_new=False)
        a = self.wind
        left = a.update(meas.winds, None, meas.t)
        if left:
            vecs = [a._vector(meas.winds[i].value) for i in left]
            if len(left) == 1:
                speed, direction = meas.winds[left[0]].value
            else:
                vn = sum(a.weight[i] * v[0] for i, v in zip(left, vecs))
                ve = sum(a.weight[i] * v[1] for i, v in zip(left, vecs))
                speed, direction = math.hypot(vn, ve), math.atan2(ve, vn)
            out.update(wind_speed=speed, wind_direction=direction, wind_valid=True)
        else:
            out.update(wind_valid=False)
        self.alarms = self._alarms()
        return dataclasses.replace(meas, **out)

    def _single(self, meas: Measurements) -> Measurements:
        """One sensor of each kind: the measurements as they are (bit for bit), unless the operator has
        deselected one; status and weight for the console."""
        out = {}
        for ch, valid, field in ((self.position, meas.position_valid, "position"),
                                 (self.heading, meas.heading_valid, "heading"), (self.wind, meas.wind_valid, "wind")):
            if not ch.names:
                continue
            ok = ch.selected[0] and valid
            ch.status[0] = "ok" if ok else "deselected" if not ch.selected[0] else "lost"
            ch.weight[0] = 1.0 if ok else 0.0
            if not ch.selected[0]:
                out[f"{field}_valid"] = False
                if field != "wind":
                    out[f"{field}_new"] = False
        return dataclasses.replace(meas, **out) if out else meas

    def _alarms(self) -> list[str]:
        out = []
        for kind, ch in self.channels.items():
            for i, (name, label, status) in enumerate(zip(ch.names, ch.labels, ch.status)):
                if not ch.alarming(i):
                    continue
                if status in ("frozen", "noisy", "rejected"):
                    # a steady text (the list keys on it); the numbers are in the snapshot's detail
                    why = ch.cause[i] if status == "rejected" else CAUSE[status]
                    out.append(f"{label} ({name}) {status}: {why}")
                elif status == "lost" and len(ch.names) > 1:
                    out.append(f"{label} ({name}) lost")
            if len(ch.names) > 1 and sum(w > 0 for w in ch.weight) == 1 and any(ch.weight):
                out.append(f"{kind}: one {'reference' if kind == 'position' else 'sensor'} left, no redundancy")
        return out

    def snapshot(self) -> dict:
        return {kind: [{"name": n, "label": lab, "selected": sel, "status": st, "weight": w, "detail": d,
                        **({"kind": k} if kind == "position" else {})}
                       for n, lab, sel, st, w, d, k in zip(ch.names, ch.labels, ch.selected, ch.status, ch.weight,
                                                           ch.detail, self.kinds if kind == "position" else ch.names)]
                for kind, ch in self.channels.items()}


def _array(v: tuple) -> np.ndarray:
    return np.array([float(v[0]), float(v[1])])
