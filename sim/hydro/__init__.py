"""Hydrodynamic data (ShipX/VERES output as shipped with the MSS toolbox) and fluid-memory identification."""
