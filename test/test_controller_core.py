"""Unit tests of the controller core: eq 4, eq 9, eqs 30-33, schedule, bad input."""
import math

import numpy as np
import pytest

from rfpt_controller.controller import RfptController
from rfpt_controller.deformation import deform
from rfpt_controller.estimator import BackwardDifferenceEstimator, tustin_lowpass_coefficients
from rfpt_controller.kinematic import KinematicBlock
from rfpt_common.paramspec import ParamError
from rfpt_controller.trajectory import CosineTrajectory

pytestmark = pytest.mark.unit



def test_filter_coefficients_match_paper():
    # paper section 4: a = 0.04500317, b = 0.90999367 for fc = 15 Hz (Tustin, dt = 1 ms)
    a, b = tustin_lowpass_coefficients(15.0, 1e-3)
    assert a == pytest.approx(0.04500317, abs=5e-9)
    assert b == pytest.approx(0.90999367, abs=5e-9)
    assert 2 * a / (1 - b) == pytest.approx(1.0)  # unit DC gain


def test_kinematic_block_hand_computed():
    # Λ = 15: K_i = 3375, K_p = 675, K_d = 45. One step with e = 0.01, ė = -0.2, q̈N = 1.5, dt = 1 ms:
    # e_int = 1e-5; q̈Des = 1.5 + 3375e-5 + 6.75 - 9 = -0.71625
    kb = KinematicBlock(15.0, 1e-3)
    assert kb.update(0.01, -0.2, 1.5) == pytest.approx(-0.71625, rel=1e-12)
    # second step, same error: e_int = 2e-5 → q̈Des = 1.5 + 0.0675 + 6.75 - 9
    assert kb.update(0.01, -0.2, 1.5) == pytest.approx(-0.6825, rel=1e-12)
    kb.reset()
    assert kb.e_int_rad_s == 0.0


def test_kinematic_block_uses_corrected_eq4_not_erratum():
    # the erratum 3Λ²ė + 3Λė would give no proportional action on e alone
    kb = KinematicBlock(10.0, 1e-3)
    assert kb.update(0.1, 0.0, 0.0) == pytest.approx(1000 * 1e-4 + 300 * 0.1)


def test_deformation_hand_computed():
    # K_c = 1e6, B_c = -1, A_c = 5e-7; D_prev = 10, response 4, desired 2:
    # (1e6 + 10)(1 - tanh(5e-7 * 2)) - 1e6 = 10 - (1e6 + 10) * tanh(1e-6)
    d = deform(2.0, 10.0, 4.0, 1e6, -1.0, 5e-7)
    assert d == pytest.approx(10 - (1e6 + 10) * math.tanh(1e-6), abs=1e-9)  # K_c cancels: ~1e-10 abs
    assert d == pytest.approx(9.0, abs=1e-4)  # ≈ D_prev + 0.5 (desired - response)
    # fixed point: response equal to desired leaves the deformed value unchanged
    assert deform(3.0, 7.0, 3.0, 1e6, -1.0, 5e-7) == pytest.approx(7.0, abs=1e-9)
    # saturation: far too large a response drives towards -K_c
    assert deform(0.0, 0.0, 1e9, 1e6, -1.0, 5e-7) == pytest.approx(-1e6, rel=1e-6)


def test_deformation_contracts_on_linear_response():
    # response y = c·D with c = 0.65 (the plant's rad/s² per PWM): |G'| = |1 - 0.5 c| < 1
    c, want, d = 0.65, 5.0, 0.0
    for _ in range(200):
        d = deform(want, d, c * d, 1e6, -1.0, 5e-7)
    assert c * d == pytest.approx(want, rel=1e-6)


@pytest.mark.parametrize('poly', [(1.0, 0.0, 0.0, 0.0), (0.2, -0.5, 3.0, 0.0), (0.1, 0.3, -2.0, 0.7)])
def test_estimator_exact_on_cubics(poly):
    # eqs 30-31 are exact for quadratics (velocity) and cubics (acceleration) once the history is
    # filled; the low-pass filter (unit DC gain) then converges to the exact value for constant q̈
    c0, c1, c2, c3 = poly
    dt = 1e-3
    est = BackwardDifferenceEstimator(dt, *tustin_lowpass_coefficients(15.0, dt))
    q = lambda t: c0 + c1 * t + c2 * t * t + c3 * t ** 3
    est.reset(q(-3 * dt))
    est._q3, est._q2, est._q1 = q(-3 * dt), q(-2 * dt), q(-dt)
    for k in range(0, 2000):
        t = k * dt
        est.update(q(t))
        assert est.qdd_raw_rad_s2 == pytest.approx(2 * c2 + 6 * c3 * t, abs=1e-5)
        if c3 == 0.0:
            assert est.qd_raw_rad_s == pytest.approx(c1 + 2 * c2 * t, abs=1e-9)
    if c3 == 0.0:
        assert est.qdd_rad_s2 == pytest.approx(2 * c2, abs=1e-6)


def test_trajectory_derivatives():
    tr = CosineTrajectory(4 * math.pi, 0.1)
    w = 2 * math.pi * 0.1
    q, qd, qdd = tr.sample(1.3)
    assert q == pytest.approx(4 * math.pi * math.cos(w * 1.3))
    h = 1e-5
    assert qd == pytest.approx((tr.sample(1.3 + h)[0] - tr.sample(1.3 - h)[0]) / (2 * h), rel=1e-6)
    assert qdd == pytest.approx((tr.sample(1.3 + h)[1] - tr.sample(1.3 - h)[1]) / (2 * h), rel=1e-6)
    # the trajectory needs ~91 % of the 83 rpm no-load speed (docs/DESIGN.md §3)
    assert 4 * math.pi * w == pytest.approx(0.91 * 83 * 2 * math.pi / 60, rel=0.01)


def test_schedule_plain_then_single_then_multi():
    ctrl = RfptController({'deformation_start_step': 5, 'multistep_start_step': 10, 'steps': 3})
    iters = []
    for k in range(15):
        ctrl.step(k * 1e-3, 4 * math.pi, 0.0)
        iters.append(ctrl.iterations)
    assert iters == [0] * 5 + [1] * 5 + [3] * 5


def test_before_deformation_command_is_desired_acceleration():
    ctrl = RfptController({'a_m': 2.0, 'b_m': 1.0})
    pwm = ctrl.step(0.0, 4 * math.pi - 0.01, 0.0)
    assert pwm == pytest.approx(2.0 * ctrl.qdd_des + 1.0)


def test_saturation_and_antiwindup():
    ctrl = RfptController({'deformation_start_step': 0, 'pwm_limit': 100.0})
    for k in range(50):  # huge error: command saturates, D_prev stays at the limit
        pwm = ctrl.step(k * 1e-3, 0.0, 0.0)
    assert pwm == 100.0 and ctrl.d_prev == 100.0


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, 1e12])
def test_bad_measurement_gives_zero_and_recovers(bad):
    ctrl = RfptController()
    for k in range(20):
        ctrl.step(k * 1e-3, 4 * math.pi, 0.0)
    state = (ctrl.k, ctrl.kinematic.e_int_rad_s, ctrl.rls.theta.copy())
    assert ctrl.step(0.02, bad, 0.0) == 0.0
    assert ctrl.status == 'bad_measurement'
    assert ctrl.step(0.02, 4 * math.pi, bad) == 0.0  # bad applied-PWM report too
    assert (ctrl.k, ctrl.kinematic.e_int_rad_s) == state[:2]
    np.testing.assert_array_equal(ctrl.rls.theta, state[2])
    pwm = ctrl.step(0.02, 4 * math.pi, 0.0)
    assert ctrl.status == 'ok' and math.isfinite(pwm)


def test_runtime_retune_validated_and_read_only_refused():
    ctrl = RfptController()
    ctrl.set_params({'lambda_per_s': 20.0})
    assert ctrl.kinematic.lambda_per_s == 20.0
    with pytest.raises(ParamError, match='lambda_per_s'):
        ctrl.set_params({'lambda_per_s': -1.0})
    assert ctrl.params['lambda_per_s'] == 20.0
    with pytest.raises(ParamError, match='read-only'):
        ctrl.set_params({'hammerstein_na': 4})
    with pytest.raises(ParamError, match='multistep_start_step'):
        ctrl.set_params({'multistep_start_step': 10, 'deformation_start_step': 20})
    assert ctrl.params['multistep_start_step'] == 12500


def test_internals_labels_match_values():
    ctrl = RfptController()
    ctrl.step(0.0, 4 * math.pi, 0.0)
    assert len(ctrl.internal_labels()) == len(ctrl.internal_values())
    assert len(set(ctrl.internal_labels())) == len(ctrl.internal_labels())
