"""Kept so that scripts written against the flat layout still run: allocation is sim.dp.allocation."""
from sim.dp.allocation import *  # noqa: F401,F403
from sim.dp.allocation import make_allocator  # noqa: F401
