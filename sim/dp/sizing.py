"""The DP system sized to its vessel: Froude similarity from Cybership II, on which the defaults are tuned.

A vessel k = L/L_ref times longer than the 1.255 m model (docs/theory/controller.md §9) gets every default
gain scaled as Froude scaling scales its unit: times by √k, frequencies by 1/√k, lengths by k, speeds by √k,
angular accelerations by 1/k; forces go with k³ (so N/m with k², N s/m with k^2.5, ...); ratios, damping
ratios and angles stay. The controller's K_p = M Ω², K_d = 2MΛΩ − D then come from the vessel's own M and D
(5.55)-(5.64) with the scaled Ω; the reference model's accelerations are capped by the thrust capacity
(`capped_reference`). For Cybership II k = 1 and nothing changes.
"""
from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel

REFERENCE_LENGTH = 1.255      # m, Cybership II's L_OA: the defaults are its tuning

# The power of k each unit scales with under Froude similarity (same density and gravity).
UNIT_POWER = {
    "-": 0.0, "deg": 0.0, "rad": 0.0, "m/s^2": 0.0,
    "s": 0.5, "m": 1.0, "m/s": 0.5,
    "rad/s": -0.5, "1/s": -0.5, "deg/s": -0.5, "deg/s^2": -1.0, "1/s^3": -1.5,
    "N/m": 2.0, "N s/m": 2.5, "N/(m s)": 1.5,
    "N m/rad": 4.0, "N m s/rad": 4.5, "N m/(rad s)": 3.5,
}
CAPACITY_SHARE = 0.5          # the reference model may ask for this share of the thrust capacity as M a


def froude_ratio(vessel) -> float:
    """k = L/L_ref (1 for Cybership II)."""
    return vessel.hull.length / REFERENCE_LENGTH


def scaled(gains: BaseModel, k: float) -> BaseModel:
    """`gains` with every number scaled by k to the power of its unit (validated: a scaled value outside its
    field's range raises, naming it)."""
    if k == 1.0:
        return gains
    values = gains.model_dump()
    for name, field in type(gains).model_fields.items():
        extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
        unit = extra.get("unit")
        if unit is None or not isinstance(values[name], float):
            continue
        if unit not in UNIT_POWER:
            raise ValueError(f"{type(gains).__name__}.{name}: no Froude scaling known for unit {unit!r}")
        p = UNIT_POWER[unit]
        if p:
            values[name] = values[name] * k ** p
    return type(gains).model_validate(values)


def capped_reference(gains: BaseModel, M: np.ndarray, capacity: np.ndarray) -> BaseModel:
    """The reference model's acceleration limits no larger than CAPACITY_SHARE of the capacity over M."""
    a = CAPACITY_SHARE * np.asarray(capacity) / np.diag(M)
    return gains.model_copy(update={
        "a_max_x": min(gains.a_max_x, float(a[0])), "a_max_y": min(gains.a_max_y, float(a[1])),
        "rdot_max_deg": min(gains.rdot_max_deg, math.degrees(float(a[2])))})
