"""The numeric inner loops, compiled with numba (`njit(cache=True)`), in array notation with the
names of the equations they implement (docs/decisions.md, "Compiled kernels").

- `vessel`: the 3-DOF model ν̇ (2.63)-(2.72) and its RK4 step.
- `actuators`: the forward map (E.5)-(E.8), τ (7.5), shaft-speed lag and rudder rate limit, power.
- `waves`: the wave sum Σ a_k e^{jθ_k} of every wave quantity.
- `observer`: one ZOH step of Observer B x⁺ = Tᵀ(ψ_y)(Φ T(ψ_y) x + Γ u') (4.66)-(4.67) and ν̇̂.
- `control`: the control law τ̂ (5.71), its integrator and acceleration filter.
- `allocation`: the rudder allocation's 2-D geometry (Sec. 7.3) and the exact inverse map (App. D).

Kernels take and return plain numpy arrays and floats, so every object that holds their state
pickles as before. Compiled code is cached on disk (`cache_dir()`); `warm()` loads every kernel,
which a worker does before it reports ready, so a user never waits for the compiler.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _pick_cache_dir() -> str:
    """NUMBA_CACHE_DIR if set; else .cache/numba in the repository when writable (a checkout);
    else a per-user directory under the temporary directory (an installed, read-only tree)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    repo = Path(__file__).resolve().parents[2] / ".cache" / "numba"
    try:
        repo.mkdir(parents=True, exist_ok=True)
        if os.access(repo, os.W_OK):
            return str(repo)
    except OSError:
        pass
    return str(Path(tempfile.gettempdir()) / f"dpconsole-numba-{os.getuid() if hasattr(os, 'getuid') else 0}")


os.environ["NUMBA_CACHE_DIR"] = _pick_cache_dir()

import numba  # noqa: E402  (after the cache directory is chosen)

njit = numba.njit(cache=True, nogil=True)   # used as a decorator: @njit


def cache_dir() -> str:
    return os.environ["NUMBA_CACHE_DIR"]


def warm() -> float:
    """Load (or, the first time, compile) every kernel by calling it once; returns the seconds taken."""
    import time
    t0 = time.perf_counter()
    from sim.kernels import _warm
    _warm.run()
    return time.perf_counter() - t0
