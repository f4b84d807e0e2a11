"""Innovation supervision: reject reference samples that do not move as the vessel does, and
re-initialise the estimate when a consistent reference keeps disagreeing with it
(docs/decisions.md, "Innovation supervisor").

Per channel (position, heading) and control period the supervisor sees the innovation (the held
sample less the estimate's prediction for the time the sample was taken) and, for each new sample,
its increment since the previous one against the increment predicted from a rate that does not
depend on the estimate's own error: the gyro for the heading, the estimated velocity for the
position (a 0.3 m/s velocity error is 3 cm over a 0.1 s sample interval).
  - Consistent: the increment agrees within `scatter`, or it agrees with the previous increment (a
    smooth reference; the estimated velocity may be what went wrong). After `streak` consistent samples in a row
    the reference is trusted and its samples are used even when the innovation is large, so an
    estimate that has drifted in a violent manoeuvre keeps being corrected.
  - Not yet trusted and beyond the gate: the sample is rejected (the observer dead-reckons). A
    scattered reference (a jump, a noisy sensor) is never followed.
  - Trusted and beyond the gate for `reset_time`: the estimate is what is wrong; the observer
    re-initialises that channel from the measurement.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

OK, REJECT, RESET = "ok", "reject", "reset"
STREAK = 3            # consistent samples in a row before a reference is trusted beyond the gate
SCATTER = 0.4         # allowed increment mismatch, as a fraction of the gate


@dataclass
class ChannelGate:
    limit: float              # gate on the innovation [m or rad]
    reset_time: float         # [s] beyond the gate before a trusted reference resets the estimate
    bad_t: float = 0.0        # time beyond the gate
    innovation: float = 0.0
    streak: int = 0           # consistent samples in a row
    measured_rate: tuple | None = None   # the reference's own rate, averaged over its last samples
    _last: tuple | None = None
    _pred: tuple | None = None    # predicted increment accumulated since the last sample
    _dt: float = 0.0              # time since the last sample
    _inc: tuple | None = None     # the last sample increment

    def advance(self, rate: tuple, h: float) -> None:
        """Accumulate the predicted increment over one control period (rate in units/s)."""
        p = self._pred or (0.0,) * len(rate)
        # every control period for both channels: position (2) and heading (1) spelled out, no generator
        if len(rate) == 2:
            self._pred = (p[0] + h * rate[0], p[1] + h * rate[1])
        elif len(rate) == 1:
            self._pred = (p[0] + h * rate[0],)
        else:
            self._pred = tuple(a + h * r for a, r in zip(p, rate))
        self._dt += h

    def check(self, innovation: float, meas: tuple, new: bool, h: float, angle: bool = False) -> str:
        """Verdict on this control period's sample: OK, REJECT or RESET."""
        self.innovation = innovation
        if new:
            if self._last is not None and self._pred is not None:
                tol = SCATTER * self.limit
                inc = [_diff(m, a, True) for m, a in zip(meas, self._last)] if angle else \
                    [m - a for m, a in zip(meas, self._last)]
                d = math.hypot(*[i - p for i, p in zip(inc, self._pred)])
                # or smooth on its own: the second difference of the samples (the estimated velocity may
                # itself be what has gone wrong after a violent manoeuvre)
                d2 = math.hypot(*[i - p for i, p in zip(inc, self._inc)]) if self._inc is not None else math.inf
                ok = (math.isfinite(d) and d <= tol) or (math.isfinite(d2) and d2 <= tol)
                self.streak = self.streak + 1 if ok else 0
                self._inc = tuple(inc)
                if ok and self._dt > 0.0:
                    rate = tuple(i / self._dt for i in inc)       # inc is _diff(meas, last), as computed above
                    old = self.measured_rate or rate
                    self.measured_rate = tuple(0.5 * (x + y) for x, y in zip(old, rate))
            self._last, self._pred, self._dt = meas, None, 0.0
        if math.isfinite(innovation) and innovation <= self.limit:
            self.bad_t = 0.0
            return OK
        self.bad_t += h
        if not self.trusted:
            return REJECT
        if self.bad_t >= self.reset_time:
            self.bad_t = 0.0
            return RESET
        return OK

    def clear(self) -> None:
        """The reference is invalid: forget its history."""
        self.bad_t, self.streak, self._last, self._pred, self._dt, self._inc = 0.0, 0, None, None, 0.0, None
        self.measured_rate = None

    @property
    def trusted(self) -> bool:
        return self.streak >= STREAK

    @property
    def rejecting(self) -> bool:
        return self.bad_t > 0.0 and not self.trusted

    @property
    def beyond(self) -> bool:
        return self.bad_t > 0.0


def _diff(b: float, a: float, angle: bool) -> float:
    d = b - a
    return math.atan2(math.sin(d), math.cos(d)) if angle else d
