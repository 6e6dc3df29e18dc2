"""The full mass matrix from CRBA's upper triangle: M·q̈ is the inertial part of RNEA's torque."""

import numpy as np
import pinocchio as pin
import pytest

import znw_pin.mass_matrix as mm
from znw_pin import load_arm
from znw_pin.mass_matrix import mass_matrix


@pytest.mark.parametrize("arm_name", ["two_link_ibm7535", "rp_set1", "ur5", "panda"])
def test_mass_matrix_times_acceleration_is_rnea_without_velocity_and_gravity(arm_name, monkeypatch):
    arm = load_arm(arm_name, gravity=9.81)
    model, data = arm.model, arm.new_data()
    rng = np.random.default_rng(3)
    crba = pin.crba

    def upper_only(model, data, q):
        # the C++ routine's contract: only the upper triangle is computed, the rest is left as it was
        return np.triu(crba(model, data, q)) + np.tril(np.full((model.nv, model.nv), np.nan), -1)

    monkeypatch.setattr(mm.pin, "crba", upper_only)
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        a = rng.normal(size=model.nv)
        M = mass_matrix(model, data, q)
        zero = np.zeros(model.nv)
        inertial = pin.rnea(model, data, q, zero, a) - pin.rnea(model, data, q, zero, zero)
        np.testing.assert_allclose(M @ a, inertial, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(M, M.T)
