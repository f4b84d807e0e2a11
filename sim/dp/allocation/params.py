"""Allocation parameters: one flat pydantic model, defaults from config/allocation.toml.

Flat so the server can show them as one gain group; every numeric field has a range and a unit
(docs/theory/allocation.md §3). Invalid values raise sim.config.ConfigError (a ValueError) naming the field
and its allowed range.
"""
from __future__ import annotations

from pathlib import Path
from typing import Literal

from sim.config import CONFIG_DIR, F, Strict, _read_toml, validate

PARAMS_FILE = CONFIG_DIR / "allocation.toml"


class AllocationParams(Strict):
    alpha_max_deg: float = F(32.0, 0.0, 45.0, "deg", "rudder force-direction sector α_max (7.55)")
    sector: Literal["inward", "symmetric"] = "inward"
    r0_x: float = F(1.5e-3, 0.0, 1.0, "N", "anti-chatter translation r° of the sector apex along x (7.56), "
                    "the printed mN read as N")
    gamma_r: float = F(0.3, 1e-3, 0.999, "-", "continuity sector width γ_r (7.50)")
    weighing: Literal["sat", "tanh", "erf"] = "sat"
    inverse: Literal["exact", "a", "b", "c"] = "exact"
    newton_tol: float = F(1e-12, 1e-15, 1e-3, "-", "relative force residual at which the exact inverse stops")
    newton_max_iter: int = F(8, 1, 50, "-", "Newton iterations of the exact inverse")
    qp_cost: Literal["power", "norm"] = "power"
    qp_slack_weight: float = F(1e7, 1.0, 1e12, "-", "weight of the τ error when τ is not attainable")
    qp_cap_segments: int = F(6, 1, 32, "-", "chords per side inscribing the ω_max boundary of a rudder unit")
    qp_primal_tol: float = F(1e-9, 1e-12, 1e-4, "N", "DAQP primal feasibility tolerance")
    qp_rate_limit: float = F(0.0, 0.0, 1e3, "N/s", "force rate limit per component; 0 = off")
    qp_dt: float = F(0.04, 1e-4, 1.0, "s", "allocation period the rate limit refers to")


def load_params(path: str | Path | None = None, **overrides) -> AllocationParams:
    """Defaults from the TOML file (if present), then overrides; validated together."""
    p = Path(path) if path is not None else PARAMS_FILE
    data = _read_toml(p) if (path is not None or p.exists()) else {}
    data.update(overrides)
    return validate(AllocationParams, data, str(p))


def updated(params: AllocationParams, changes: dict) -> AllocationParams:
    """A new, validated parameter set; the old one is untouched if validation fails."""
    return validate(AllocationParams, {**params.model_dump(), **changes}, "allocation")
