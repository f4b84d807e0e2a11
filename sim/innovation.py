"""Innovation supervision: reject a reference sample that disagrees with the estimate, and
re-initialise the estimate when a consistent reference keeps disagreeing (docs/decisions.md,
"Innovation supervisor").

Per channel (position, heading) and control period the supervisor sees the innovation, the
distance between the held sample and the estimate's prediction for the time the sample was taken.
  - within the gate: the sample is used;
  - beyond it: the sample is rejected (the observer dead-reckons), and the time is counted;
  - beyond it for `reset_time`: if the rejected samples move smoothly (their second differences
    stay within half the gate), the reference is consistent and the estimate is what is wrong:
    the observer re-initialises from the measurement. Scattered samples (a noisy
    reference) are never followed; they stay rejected until they agree again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

OK, REJECT, RESET = "ok", "reject", "reset"


@dataclass
class ChannelGate:
    limit: float              # gate on the innovation [m or rad]
    reset_time: float         # [s] beyond the gate before a consistent reference resets the estimate
    bad_t: float = 0.0
    spread: float = 0.0       # largest second difference of the rejected samples [m or rad]
    innovation: float = 0.0
    inconsistent: bool = False
    _hist: tuple = ()

    def check(self, innovation: float, meas: tuple, new: bool, h: float, angle: bool = False) -> str:
        """Verdict on this control period's sample: OK, REJECT or RESET."""
        self.innovation = innovation
        if math.isfinite(innovation) and innovation <= self.limit:
            self.clear()
            return OK
        if new:
            # A consistent reference moves smoothly: its second differences stay at the noise level
            # (a ship accelerating at 1 m/s² moves 1 cm off a straight line in 0.1 s); a scattered
            # one does not. The estimate is not used here, since it may be what is wrong.
            if len(self._hist) == 2:
                a, b = self._hist
                d = [_diff(z, y, angle) - _diff(y, x, angle) for x, y, z in zip(a, b, meas)]
                self.spread = max(self.spread, math.hypot(*d))
            self._hist = (self._hist + (meas,))[-2:]
        self.bad_t += h
        if self.bad_t >= self.reset_time:
            if self.spread <= 0.5 * self.limit:
                self.clear()
                return RESET
            # scattered: stay rejected and judge the next window afresh
            self.inconsistent, self.bad_t, self.spread = True, h, 0.0
        return REJECT

    def clear(self) -> None:
        self.bad_t, self.spread, self._hist, self.inconsistent = 0.0, 0.0, (), False

    @property
    def rejecting(self) -> bool:
        return self.bad_t > 0.0


def _diff(b: float, a: float, angle: bool) -> float:
    d = b - a
    return math.atan2(math.sin(d), math.cos(d)) if angle else d
