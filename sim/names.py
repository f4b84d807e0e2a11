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

# The redundant sensors (sim/plant/sensors.py, sim/dp/references.py): up to three position references,
# three gyrocompasses, two anemometers; the first of each keeps its old name. The operator selects them.
PositionRef = Literal["position", "position2", "position3"]
Gyro = Literal["heading", "heading2", "heading3"]
WindSensorName = Literal["wind", "wind2"]
POSITION_REFS: tuple[str, ...] = get_args(PositionRef)
GYROS: tuple[str, ...] = get_args(Gyro)
WIND_SENSORS: tuple[str, ...] = get_args(WindSensorName)
SensorName = Literal["position", "position2", "position3", "heading", "heading2", "heading3", "wind", "wind2"]
SENSOR_NAMES: tuple[str, ...] = get_args(SensorName)

# The thrusters, in the order of ω (port, starboard, bow); the operator enables them for DP.
Thruster = Literal["port", "starboard", "bow"]
THRUSTERS: tuple[str, ...] = get_args(Thruster)

# What a fault can hit: the sensors, the IMU, the three thrusters, the two rudders.
FaultTarget = Literal["position", "position2", "position3", "heading", "heading2", "heading3", "imu",
                      "wind", "wind2", "port", "starboard", "bow", "port_rudder", "starboard_rudder"]
FAULT_TARGETS: tuple[str, ...] = get_args(FaultTarget)

# Fault modes of a sensor (sim/plant/sensors.py), and all fault modes. A thruster trips (the DP system is told:
# its ready signal drops), loses thrust or runs away to full thrust (it is not told: sim/dp/thrusters.py finds
# them from the feedback); a rudder sticks (not told either).
SensorFaultMode = Literal["none", "dropout", "freeze", "jump", "drift", "noisy"]
SENSOR_FAULT_MODES: tuple[str, ...] = get_args(SensorFaultMode)
ThrusterFaultMode = Literal["none", "trip", "loss", "runaway"]
THRUSTER_FAULT_MODES: tuple[str, ...] = get_args(ThrusterFaultMode)
RudderFaultMode = Literal["none", "stuck"]
RUDDER_FAULT_MODES: tuple[str, ...] = get_args(RudderFaultMode)
FaultMode = Literal["none", "trip", "loss", "runaway", "stuck", "dropout", "freeze", "jump", "drift", "noisy"]
FAULT_MODES: tuple[str, ...] = get_args(FaultMode)

RUDDERS: tuple[str, ...] = ("port_rudder", "starboard_rudder")


def fault_modes_of(target: str) -> tuple[str, ...]:
    """The fault modes a target has (the fault catalogue: GET /api/faults, the instructor's panel): a sensor's,
    a rudder's ("<thruster>_rudder"), or else a thruster's (any layout's thruster names)."""
    if target in SENSOR_NAMES or target == "imu":
        return SENSOR_FAULT_MODES
    if target in RUDDERS or target.endswith("_rudder"):
        return RUDDER_FAULT_MODES
    return THRUSTER_FAULT_MODES
