"""Bench-only what-if: the server with sim.observer.Observer.stability() cached per gain set.

`DPSystem.snapshot()` calls `Observer.stability()`, which builds the observer and takes three
35x35 eigenvalue decompositions on every call (~1 ms, ~95 % of a state frame's cost at 20 Hz).
This launcher patches in a cache keyed by the gains object (set_gains replaces it), to measure
what the server holds once issue 3 caches it. Used by `bench/sessions.py --what-if-stability-cache`.
Module level on purpose: spawned worker processes import this file as __mp_main__ and get the patch.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sim.observer as _obs  # noqa: E402

_orig = _obs.Observer.stability


def _cached(self, r_max: float = 1.0) -> dict:
    key = (id(self.gains), r_max)
    if getattr(self, "_whatif_key", None) != key:
        self._whatif_key, self._whatif_val = key, _orig(self, r_max)
    return self._whatif_val


_obs.Observer.stability = _cached

if __name__ == "__main__":
    from server.__main__ import main
    sys.exit(main())
