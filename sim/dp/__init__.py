"""The DP system: what runs on the vessel's DP computer.

observer.py, reference.py, control.py, joystick.py, feedforward.py, innovation.py (the reference
supervisor), allocation/, and modes.py (DPSystem, which strings them together per mode)."""
