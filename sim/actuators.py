"""Kept so that scripts written against the flat layout still run: the actuators are sim.plant.actuators."""
from sim.plant.actuators import *  # noqa: F401,F403
from sim.plant.actuators import actuator_forces  # noqa: F401
