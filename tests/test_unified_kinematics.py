"""Kinematics (Fossen (2005) eqs. (90)-(95), (58)) and the assembled mass matrix (138)."""
import math
from pathlib import Path

import numpy as np
import pytest

from sim.hydro.data import HydroData
from sim.plant.kinematics import coriolis, jacobian, rotation, rotation_small, t_theta
from sim.plant.unified import forward_speed_model, l_star, zero_speed_model

NPZ = Path(__file__).resolve().parents[1] / "config" / "vessels"


@pytest.fixture(scope="module")
def supply():
    return HydroData.load(NPZ / "supply-hydro.npz")


@pytest.mark.parametrize("angles", [(0.3, -0.7, 2.1), (-1.2, 1.3, -3.0), (0.0, 0.0, 0.0), (2.5, 0.2, 0.9)])
def test_rotation_orthogonal_det_one(angles):
    R = rotation(*angles)
    assert np.abs(R @ R.T - np.eye(3)).max() < 1e-12
    assert abs(np.linalg.det(R) - 1.0) < 1e-12


def test_rotation_is_product_of_principal_rotations():
    # (90): R = R_z,ψ R_y,θ R_x,φ; a hand check at φ = θ = 0: the plane rotation of ψ.
    R = rotation(0.0, 0.0, math.pi / 2)
    assert np.allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # Pure pitch of 90° carries the body x-axis to −z (bow up, z down).
    assert np.allclose(rotation(0.0, math.pi / 2, 0.0) @ [1.0, 0.0, 0.0], [0.0, 0.0, -1.0], atol=1e-15)


def test_printed_91_is_not_orthogonal():
    # The printed (91) swaps φ and θ in entries (1,2), (1,3), (2,2), (2,3); it fails RRᵀ = I.
    f, t, p = 0.4, 0.3, 0.8
    cf, sf, ct, st, cp, sp = math.cos(f), math.sin(f), math.cos(t), math.sin(t), math.cos(p), math.sin(p)
    P = np.array([[cp * ct, -sp * ct + cp * sf * st, sp * st + cp * ct * sf],
                  [sp * ct, cp * ct + sp * sf * st, -cp * st + sp * ct * sf],
                  [-st, ct * sf, ct * cf]])
    assert np.abs(P @ P.T - np.eye(3)).max() > 1e-2
    assert np.abs(rotation(f, t, p) @ rotation(f, t, p).T - np.eye(3)).max() < 1e-12


def test_small_angle_rotation_first_order():
    eps = 1e-4
    a = np.array([0.3, -0.5, 0.7]) * eps
    assert np.abs(rotation(*a) - rotation_small(*a)).max() < 2 * eps ** 2


def test_t_theta_and_guard():
    # (93) at φ = 0: ψ̇ = r / cos θ; at θ = 0 T_Θ = I.
    assert np.allclose(t_theta(0.0, 0.0), np.eye(3))
    assert math.isclose(t_theta(0.0, math.radians(60))[2, 2], 2.0, rel_tol=1e-12)
    with pytest.raises(ValueError, match="theta"):
        t_theta(0.0, math.radians(89.5))


def test_scalar_kinematics_equals_jacobian():
    """The plant kernel's J(Θ)ν on scalars (sim/plant/unified.py `_rhs`, its η̇ rows) against J (94)."""
    from sim.plant.unified import _rhs
    eta = np.array([1.0, 2.0, 3.0, 0.2, -0.3, 1.1])
    nu = np.array([1.0, -0.5, 0.2, 0.03, -0.02, 0.05])
    x, out = np.concatenate([eta, nu]), np.empty(12)
    assert _rhs(x, np.zeros((6, 12)), np.zeros(6), np.eye(6), np.eye(6), False, out)
    assert np.allclose(out[:6], jacobian(eta) @ nu, atol=1e-14)


def test_l_star_identity():
    # (106): L* = L* J*, checked with the J* of (86) for r_w = [x_w, 0, z_w].
    J = np.eye(6)
    xw, zw = -3.0, 1.5
    J[0, 4], J[1, 3], J[1, 5], J[2, 4] = zw, -zw, xw, -xw
    assert np.array_equal(l_star() @ J, l_star())


def test_coriolis_skew():
    M = np.diag([2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    M[1, 5] = M[5, 1] = 0.5
    nu = np.array([1.0, 0.2, -0.3, 0.1, 0.05, -0.2])
    C = coriolis(M, nu)
    assert abs(nu @ C @ nu) < 1e-14
    assert np.allclose(C, -C.T)


def test_mass_matrix_symmetric_positive_definite(supply):
    for pm in (zero_speed_model(supply), forward_speed_model(supply, 0.0)):
        assert np.abs(pm.M - pm.M.T).max() <= 1e-12 * np.abs(pm.M).max()
        assert np.linalg.eigvalsh(pm.M).min() > 0.0
        assert np.abs(pm.M_RB - pm.M_RB.T).max() == 0.0


def test_rigid_body_mass_about_O(supply):
    # M_RB = [[mI, −mS(r_g)], [mS(r_g), I_o]]: the data's M_RB has m x_g at (2,6) with x_g the CG.
    m, xg, zg = supply.mass, supply.cg[0], supply.cg[2]
    assert math.isclose(supply.MRB[1, 5], m * xg, rel_tol=1e-4)
    assert math.isclose(supply.MRB[0, 4], m * zg, rel_tol=1e-4)
