"""The rejected-|q̈| path of ``RfptController.step``: what a sample refused for its acceleration moves."""
import copy
import math

import numpy as np
import pytest

from rfpt_controller.controller import STATUS_BAD_MEASUREMENT, STATUS_OK, RfptController
from rfpt_controller.params import CONTROLLER_PARAMS

pytestmark = pytest.mark.unit

DT = 1e-3
AMP = CONTROLLER_PARAMS['trajectory_amplitude_rad'].default


def _q(k):
    return AMP * math.cos(2 * math.pi * 0.1 * k * DT)


def _warm(ctrl, n=300):
    for k in range(n):
        ctrl.step(k * DT, _q(k), 10.0 * math.sin(k / 7.0), velocity_rad_s=-0.8 * math.sin(k * DT))
    return n


def _state(ctrl):
    """What the acceleration check must leave alone (and what it may move, separately)."""
    return {'estimator': ctrl.estimator.snapshot(), 'theta': ctrl.rls.theta.copy(), 'P': ctrl.rls.P.copy(),
            'e_int': ctrl.kinematic.e_int_rad_s, 'd_prev': ctrl.d_prev, 'k': ctrl.k,
            'psi': ctrl.regressor.psi.copy(), 'y_model': ctrl.y_model}


def test_a_sample_refused_for_its_acceleration_leaves_the_loop_state_untouched():
    ctrl = RfptController({'max_abs_acceleration_rad_s2': 400.0})
    k = _warm(ctrl)
    before = _state(ctrl)
    # a jump inside the speed limit (30 rad/s x 1 ms) whose filtered acceleration is far above 400 rad/s^2
    out = ctrl.step(k * DT, _q(k) + 0.025, 0.0, velocity_rad_s=0.0)
    assert out == 0.0 and ctrl.command_pwm == 0.0
    assert ctrl.status == STATUS_BAD_MEASUREMENT and ctrl.reject_reason == 'acceleration beyond the bound'
    after = _state(ctrl)
    for name, value in before.items():
        assert np.array_equal(np.asarray(after[name]), np.asarray(value)), name
    # the next sane sample is accepted and the loop goes on from where it was
    out = ctrl.step((k + 1) * DT, _q(k + 1), 0.0, velocity_rad_s=-0.8 * math.sin((k + 1) * DT))
    assert ctrl.status == STATUS_OK and math.isfinite(out) and ctrl.k == before['k'] + 1


def test_the_refused_sample_costs_the_same_as_a_lost_one():
    """The loop state after a sample refused for its acceleration equals that after one refused as
    non-finite (the earliest check). What differs, by design (RfptController.step): the sample's
    time is taken (the next sample is not a gap) and the delay estimator has seen its echo."""
    refused = RfptController({'max_abs_acceleration_rad_s2': 400.0})
    k = _warm(refused)
    lost = copy.deepcopy(refused)
    refused.step(k * DT, _q(k) + 0.025, 0.0, velocity_rad_s=0.0)
    lost.step(k * DT, math.nan, 0.0)       # refused earlier, as non-finite
    assert refused.status == lost.status == STATUS_BAD_MEASUREMENT
    for name, value in _state(lost).items():
        assert np.array_equal(np.asarray(_state(refused)[name]), np.asarray(value)), name
