"""Tests of drake_gait.impedance: eq. (11) with the integral term, (12b) with M^d = M_o."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from scipy.spatial.transform import Rotation

from drake_gait.impedance import (
    ImpedanceGains,
    impedance_wrench,
    integrate_error,
    pose_error,
    velocity_error,
)
from drake_gait.scenario import ImpedanceConfig, preset_scenario

MASS = 0.5
G = 9.81
ZERO_V = SpatialVelocity(w=np.zeros(3), v=np.zeros(3))
PAPER = dc.replace(preset_scenario("paper").controller.impedance,
                   integral_limit=[3.0, 3.0, 3.0, 0.05, 0.05, 0.05],
                   error_limit=[0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
"""The paper preset's gains, §6.2's, with the limits these tests were written for."""


def test_the_paper_presets_gains_are_the_papers():
    gains = ImpedanceGains(preset_scenario("paper").controller.impedance)
    np.testing.assert_allclose(gains.K, [50, 50, 50, 10, 10, 2.5])
    np.testing.assert_allclose(gains.B, [5, 5, 5, 0.1, 0.1, 0.025])
    np.testing.assert_allclose(gains.I, [50, 50, 50, 1, 1, 0.25])
    with pytest.raises(ValueError):
        gains.K[0] = 1.0
    with pytest.raises(ValueError):
        ImpedanceGains(dc.replace(PAPER, K=[1.0] * 5))


def test_pose_error_pure_translation():
    X_WOd = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.1, 0.2, 0.3])
    X_WO = RigidTransform(X_WOd.rotation(), [0.11, 0.18, 0.305])
    np.testing.assert_allclose(pose_error(X_WO, X_WOd), [0.01, -0.02, 0.005, 0, 0, 0], atol=1e-12)


def test_pose_error_pure_yaw():
    X_WOd = RigidTransform([0.0, 0.0, 0.05])
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(0.1), [0.0, 0.0, 0.05])
    np.testing.assert_allclose(pose_error(X_WO, X_WOd), [0, 0, 0, 0, 0, 0.1], atol=1e-12)
    # A yaw about a rotated desired pose is still a world-z rotation vector.
    R_WOd = RotationMatrix(RollPitchYaw(0.4, 0.2, -0.7))
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(-0.1).multiply(R_WOd), [0, 0, 0])
    np.testing.assert_allclose(
        pose_error(X_WO, RigidTransform(R_WOd, [0, 0, 0])), [0, 0, 0, 0, 0, -0.1], atol=1e-12
    )


def test_pose_error_composite_rotation_is_axis_angle_of_R_Rd_transpose():
    R_WO = RotationMatrix(RollPitchYaw(0.3, -0.5, 2.0))
    R_WOd = RotationMatrix(RollPitchYaw(-0.1, 0.2, 0.4))
    e = pose_error(RigidTransform(R_WO, [1, 2, 3]), RigidTransform(R_WOd, [1, 2, 3]))
    # Independent log map of R Rdᵀ: angle from the trace, axis from the skew part.
    R = R_WO.matrix() @ R_WOd.matrix().T
    angle = np.arccos((np.trace(R) - 1) / 2)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    axis /= 2 * np.sin(angle)
    np.testing.assert_allclose(e[:3], 0, atol=1e-12)
    np.testing.assert_allclose(e[3:], angle * axis, atol=1e-10)
    # Exponentiating it reproduces R Rdᵀ, the world-frame error, not the body-frame Rdᵀ R.
    np.testing.assert_allclose(Rotation.from_rotvec(e[3:]).as_matrix(), R, atol=1e-10)
    body_frame = Rotation.from_matrix(R_WOd.matrix().T @ R_WO.matrix()).as_rotvec()
    assert np.linalg.norm(e[3:] - body_frame) > 0.1
    # Not an Euler-angle difference either.
    rpy_diff = RollPitchYaw(R_WO).vector() - RollPitchYaw(R_WOd).vector()
    assert np.linalg.norm(e[3:] - rpy_diff) > 0.1


def test_zero_error_gives_gravity_plus_feedforward():
    gains = ImpedanceGains(PAPER)
    X = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.0, 0.0, 0.06])
    V = SpatialVelocity(w=[0.0, 0.0, 0.2], v=[0.0, 0.0, 0.01])
    a_des = np.array([0.1, -0.2, 0.3])
    e = pose_error(X, X)
    e_dot = velocity_error([0.0, 0.0, 0.01, 0.0, 0.0, 0.2], V)
    integral = integrate_error(np.zeros(6), e, 0.001, gains)
    F = impedance_wrench(e, e_dot, integral, a_des, MASS, gains)
    np.testing.assert_allclose(F, [0.05, -0.1, MASS * (G + 0.3), 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(integral, 0)


def test_feedforward_uses_believed_mass_and_given_gravity():
    F = impedance_wrench(
        np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(3), 0.8, ImpedanceGains(PAPER), 9.0
    )
    np.testing.assert_allclose(F, [0, 0, 7.2, 0, 0, 0])


def test_stiffness_term_restores():
    gains = ImpedanceGains(PAPER)
    e = np.array([0.002, 0, -0.001, 0, 0, 0.1])
    F = impedance_wrench(e, np.zeros(6), np.zeros(6), np.zeros(3), MASS, gains)
    np.testing.assert_allclose(F - [0, 0, MASS * G, 0, 0, 0], -gains.K * e)
    assert F[0] < 0 and F[5] < 0


def test_damping_term_opposes_velocity_error():
    gains = ImpedanceGains(PAPER)
    X = RigidTransform([0.0, 0.0, 0.06])
    V = [0.1, 0.0, 0.0, 0.0, 0.0, 0.5]  # [v; ω]
    V_d = SpatialVelocity(w=[0.0, 0.0, 0.2], v=[0.0, 0.0, 0.0])
    e = pose_error(X, X)
    integral = integrate_error(np.zeros(6), e, 0.0, gains)
    F = impedance_wrench(e, velocity_error(V, V_d), integral, np.zeros(3), MASS, gains)
    # Moving faster than desired along +x and spinning faster about +z: both are braked.
    np.testing.assert_allclose(F[0], -gains.B[0] * 0.1)
    np.testing.assert_allclose(F[5], -gains.B[5] * 0.3)
    assert F[0] < 0 and F[5] < 0
    np.testing.assert_allclose(F[[1, 3, 4]], 0)


def test_integral_grows_as_e_dt_over_ticks():
    gains = ImpedanceGains(PAPER)
    X_d = RigidTransform([0.0, 0.0, 0.06])
    X = RigidTransform(RotationMatrix.MakeZRotation(0.01), [0.001, 0.0, 0.058])
    e = pose_error(X, X_d)
    e_dot = velocity_error(np.zeros(6), ZERO_V)
    dt = 0.001
    static = impedance_wrench(e, np.zeros(6), np.zeros(6), np.zeros(3), MASS, gains)
    integral = np.zeros(6)
    for k in range(1, 11):
        integral = integrate_error(integral, e, dt, gains)
        F = impedance_wrench(e, e_dot, integral, np.zeros(3), MASS, gains)
        np.testing.assert_allclose(integral, k * dt * e, rtol=1e-12)
        np.testing.assert_allclose(F, static - gains.I * k * dt * e, rtol=1e-12, atol=1e-15)
    # Below the object's desired height: the integral pushes it up.
    assert F[2] > static[2]


def test_windup_clamp_holds():
    gains = ImpedanceGains(PAPER)
    X_d = RigidTransform([0.0, 0.0, 0.06])
    # 5 cm low and 0.5 rad off in yaw for 10 s: far more than the clamp allows.
    X = RigidTransform(RotationMatrix.MakeZRotation(-0.5), [0.0, 0.0, 0.01])
    e = pose_error(X, X_d)
    integral = np.zeros(6)
    for _ in range(10000):
        integral = integrate_error(integral, e, 0.001, gains)
    integral_wrench = gains.I * integral
    assert np.all(np.abs(integral_wrench) <= gains.integral_limit + 1e-12)
    np.testing.assert_allclose(integral_wrench[2], -gains.integral_limit[2])
    np.testing.assert_allclose(integral_wrench[5], -gains.integral_limit[5])
    # Unwinding starts at once when the error changes sign (no stored excess).
    X_high = RigidTransform([0.0, 0.0, 0.07])
    integral = integrate_error(integral, pose_error(X_high, X_d), 0.001, gains)
    assert gains.I[2] * integral[2] > -gains.integral_limit[2]


def test_integrate_error_zero_gain_rows_stay_zero():
    gains = ImpedanceGains(dc.replace(PAPER, I=[50.0, 50.0, 50.0, 0.0, 0.0, 0.25]))
    out = integrate_error(np.zeros(6), np.ones(6), 1.0, gains)
    np.testing.assert_allclose(out, [0.06, 0.06, 0.06, 0.0, 0.0, 0.2])


def test_gains_are_the_configs():
    config = ImpedanceConfig(
        K=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        B=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        I=[7.0, 8.0, 9.0, 1.0, 0.0, 0.5],
        integral_limit=[1.0, 1.0, 2.0, 0.01, 0.02, 0.03],
        error_limit=[0.02, 0.02, 0.03, 0.04, 0.04, 0.01],
    )
    gains = ImpedanceGains(config)
    for name in ("K", "B", "I", "integral_limit", "error_limit"):
        np.testing.assert_array_equal(getattr(gains, name), getattr(config, name))
    # The scenario's gains depart from §6.2 where ImpedanceConfig.K, B, I document it: the force
    # rows (a damping ratio B / (2 sqrt(K M^d)) of 0.87 for a 0.5 kg object) and yaw's K^d and
    # B^d, twice the paper's, and yaw's I^d, ten times; roll and pitch are the paper's.
    defaults, paper = ImpedanceGains(ImpedanceConfig()), ImpedanceGains(PAPER)
    for name, factor in (("K", 2.0), ("B", 2.0), ("I", 10.0)):
        np.testing.assert_array_equal(getattr(defaults, name)[3:5], getattr(paper, name)[3:5])
        assert getattr(defaults, name)[5] == factor * getattr(paper, name)[5]
    np.testing.assert_allclose(defaults.B[:3] / (2.0 * np.sqrt(defaults.K[:3] * MASS)), 0.87,
                               atol=0.005)


def test_velocity_error_is_translational_first():
    V = [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]  # [v; ω], as the TwistEstimator gives it
    V_d = SpatialVelocity(w=[0.0, 0.0, 0.2], v=[0.5, 0.0, 0.0])
    np.testing.assert_allclose(velocity_error(V, V_d), [0.5, 2.0, 3.0, 0.1, 0.2, 0.1])


def test_saturate_error_clamps_each_component():
    from drake_gait.impedance import saturate_error

    gains = ImpedanceGains(PAPER)
    e = np.array([0.002, -0.05, 0.02, 0.0, 0.5, -0.08])
    np.testing.assert_allclose(saturate_error(e, gains, e[5]),
                               [0.002, -0.01, 0.01, 0.0, 0.1, -0.08])


@pytest.mark.parametrize("yaw", [0.3, 1.0, 2.6, 3.1, -0.3, -2.6])
def test_saturate_error_takes_a_large_yaw_in_on_so3_keeping_the_tilt(yaw):
    """A lagging turn must not turn the tilt error: the log map of R_tilt Rz(ψ) reports the tilt
    turned by ψ/2 about z; saturated, the error is that of R_tilt Rz(±limit), whatever ψ."""
    from drake_gait.impedance import saturate_error

    gains = ImpedanceGains(PAPER)
    tilt = Rotation.from_rotvec([0.01, -0.02, 0.0])  # about a horizontal axis: no twist
    R_err = tilt * Rotation.from_euler("z", yaw)  # the swing after the twist, in W
    e = pose_error(RigidTransform(RotationMatrix(R_err.as_matrix()), [0.02, 0, 0]),
                   RigidTransform())
    expected = (tilt * Rotation.from_euler("z", np.copysign(0.1, yaw))).as_rotvec()
    np.testing.assert_allclose(saturate_error(e, gains, yaw), [0.01, 0, 0, *expected], atol=1e-12)
    if abs(yaw) > 2:  # what the componentwise clamp alone gave: the tilt turned by ~75°
        assert np.linalg.norm(np.clip(e[3:5], -0.1, 0.1) - expected[:2]) > 0.015


def test_saturate_error_is_continuous_where_the_yaw_reaches_its_limit():
    from drake_gait.impedance import saturate_error

    gains = ImpedanceGains(PAPER)
    tilt = Rotation.from_rotvec([0.03, 0.02, 0.0])
    e = [pose_error(RigidTransform(RotationMatrix((tilt * Rotation.from_euler("z", yaw))
                                                  .as_matrix()), [0, 0, 0]), RigidTransform())
         for yaw in (0.1 - 1e-7, 0.1 + 1e-7)]
    np.testing.assert_allclose(saturate_error(e[0], gains, 0.1 - 1e-7),
                               saturate_error(e[1], gains, 0.1 + 1e-7), atol=1e-6)


def test_yaw_error_is_the_twist_about_z_unwrapped_from_the_last_tick():
    from drake_gait.impedance import yaw_error

    tilt = Rotation.from_rotvec([0.02, -0.01, 0.0])
    for lag in (0.3, 2.0, 3.0, 3.5, 5.0, 7.0):  # the object behind its command by `lag`
        rotvec = (tilt * Rotation.from_euler("z", -lag)).as_rotvec()
        assert yaw_error(rotvec, previous=-lag + 0.05) == pytest.approx(-lag, abs=1e-12)
    # From scratch the nearest twist wins: a lag of 3.5 rad looks like a lead of 2π - 3.5.
    rotvec = Rotation.from_euler("z", -3.5).as_rotvec()
    assert yaw_error(rotvec, previous=0.0) == pytest.approx(2 * np.pi - 3.5, abs=1e-12)
    assert yaw_error(np.zeros(3), previous=0.0) == 0.0
