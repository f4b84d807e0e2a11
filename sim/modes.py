"""Kept so that scripts written against the flat layout still run: the DP system is sim.dp.modes."""
from sim.dp.modes import *  # noqa: F401,F403
from sim.dp.modes import DPSystem  # noqa: F401
