"""Thrust allocation for Cybership II: pseudo-inverse, constrained QP and rudder-assisted (docs/theory/allocation.md).

    alloc = make_allocator("rudder", vessel, alpha_max_deg=32.0)   # also "pinv", "qp"
    cmd = alloc.allocate(tau)          # sim.interfaces.ActuatorCommand
    alloc.configure(alpha_max_deg=20.0, r0_x=0.0)   # live; ValueError names field + range
"""
from __future__ import annotations

from sim.config import Vessel, is_cybership_layout
from sim.dp.allocation.base import Allocator
from sim.dp.allocation.params import AllocationParams, load_params
from sim.names import ALLOCATION_METHODS as METHODS


def make_allocator(method: str, vessel: Vessel, alpha_max_deg: float = 32.0, **params) -> Allocator:
    """An allocator of `method` with defaults from config/allocation.toml, overridden by params. A layout other
    than Cybership II's gets the layout QP (sim/dp/allocation/layout.py) for every method: "pinv" there keeps
    the rudders at zero, "rudder" and "qp" use them."""
    if not is_cybership_layout(vessel):
        from sim.dp.allocation.layout import LayoutAllocator
        if method not in METHODS:
            raise ValueError(f"method: unknown allocation method {method!r} (allowed: {', '.join(METHODS)})")
        return LayoutAllocator(vessel, load_params(alpha_max_deg=alpha_max_deg, **params), method=method)
    from sim.dp.allocation.pinv import PinvAllocator
    from sim.dp.allocation.qp import QPAllocator
    from sim.dp.allocation.rudder import RudderAllocator
    classes = {"pinv": PinvAllocator, "qp": QPAllocator, "rudder": RudderAllocator}
    if method not in classes:
        raise ValueError(f"method: unknown allocation method {method!r} (allowed: {', '.join(METHODS)})")
    return classes[method](vessel, load_params(alpha_max_deg=alpha_max_deg, **params))


__all__ = ["METHODS", "Allocator", "AllocationParams", "load_params", "make_allocator"]
