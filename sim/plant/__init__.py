"""The process plant: what the DP system controls and measures.

vessel.py (3-DOF low-frequency model), unified.py and kinematics.py (Fossen 2005 6-DOF plant,
docs/unified-model.md), actuators.py, sensors.py, attitude.py (heave/roll/pitch for the 3D view),
environment/ (current, wind, waves, wave loads)."""
