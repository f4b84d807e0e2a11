"""The named choices of the DP system, defined once: each as a `Literal` type (for pydantic models,
so a wrong name is refused with the allowed ones listed) and as a tuple of its values (for checks
and messages). sim/ and server/ both import them from here.
"""
from __future__ import annotations

from typing import Literal, get_args

# Operating modes (sim/dp/modes.py): the thesis' App. E modes plus the joystick variants.
Mode = Literal["standby", "joystick", "joystick_heading", "auto_heading", "auto_position"]
MODES: tuple[str, ...] = get_args(Mode)

# Thrust allocation methods (sim/dp/allocation/): pseudo-inverse, constrained QP, rudder-assisted.
AllocationMethod = Literal["pinv", "qp", "rudder"]
ALLOCATION_METHODS: tuple[str, ...] = get_args(AllocationMethod)

# Gain groups of DPSystem.set_gains (and of a saved preset).
GainGroup = Literal["observer", "controller", "reference", "joystick", "allocation"]
GAIN_GROUPS: tuple[str, ...] = get_args(GainGroup)

# What a fault can hit: the four sensors, the three thrusters, the two rudders.
FaultTarget = Literal["position", "heading", "imu", "wind",
                      "port", "starboard", "bow", "port_rudder", "starboard_rudder"]
FAULT_TARGETS: tuple[str, ...] = get_args(FaultTarget)

# Fault modes of a sensor (sim/plant/sensors.py), and all fault modes: a thruster trips, a rudder sticks.
SensorFaultMode = Literal["none", "dropout", "freeze", "jump", "drift", "noisy"]
SENSOR_FAULT_MODES: tuple[str, ...] = get_args(SensorFaultMode)
# A thruster trips (shaft speed to zero) or fails to full thrust (runs away to +ω_max whatever it is told).
ThrusterFaultMode = Literal["none", "trip", "full_thrust"]
THRUSTER_FAULT_MODES: tuple[str, ...] = get_args(ThrusterFaultMode)
RudderFaultMode = Literal["none", "stuck"]
RUDDER_FAULT_MODES: tuple[str, ...] = get_args(RudderFaultMode)
FaultMode = Literal["none", "trip", "full_thrust", "stuck", "dropout", "freeze", "jump", "drift", "noisy"]
FAULT_MODES: tuple[str, ...] = get_args(FaultMode)

THRUSTERS: tuple[str, ...] = ("port", "starboard", "bow")
RUDDERS: tuple[str, ...] = ("port_rudder", "starboard_rudder")


def fault_modes_of(target: str) -> tuple[str, ...]:
    """The fault modes a target has (the fault catalogue: GET /api/faults, the instructor's panel)."""
    if target in THRUSTERS:
        return THRUSTER_FAULT_MODES
    if target in RUDDERS:
        return RUDDER_FAULT_MODES
    return SENSOR_FAULT_MODES
