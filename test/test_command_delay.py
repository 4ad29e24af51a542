"""Command latency: the plant model of it, its online estimate, and the delay-aware forecast."""
import numpy as np
import pytest

from rfpt_controller.controller import RfptController
from rfpt_controller.delay import CommandDelayEstimator
from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_common.paramspec import ParamError
from rfpt_sim.experiment import ExperimentConfig, run_experiment
from rfpt_sim.params import PLANT_PARAMS
from rfpt_sim.plant import GearMotorPlant

pytestmark = pytest.mark.sim



def test_estimator_recovers_the_fraction_of_a_mixed_echo():
    rng = np.random.default_rng(3)
    est = CommandDelayEstimator(forgetting=0.999)
    q = rng.uniform(-200, 200, size=3000)
    for k in range(2, q.size):
        # the interval that just ended ran on Q_{k-2} for 37 % of it, then on Q_{k-1}
        applied = 0.37 * q[k - 2] + 0.63 * q[k - 1]
        f = est.update(q[k - 2], q[k - 1], applied)
    assert f == pytest.approx(0.37, abs=0.005)


def test_estimator_reads_integer_rounding_as_no_delay():
    rng = np.random.default_rng(4)
    est = CommandDelayEstimator()
    q = rng.uniform(-255, 255, size=2000)
    for k in range(2, q.size):
        assert est.update(q[k - 2], q[k - 1], float(np.round(q[k - 1]))) == 0.0


def test_estimator_clips_ignores_non_finite_and_resets():
    est = CommandDelayEstimator(forgetting=0.99, initial=0.25)
    assert est.fraction == 0.25                       # not enough excitation yet
    for _ in range(50):
        est.update(0.0, 100.0, -50.0)                 # "more than a whole interval late"
    assert est.fraction == 1.0
    assert est.update(float('nan'), 1.0, 1.0) == 1.0  # ignored
    est.reset()
    assert est.fraction == 0.25
    with pytest.raises(ValueError):
        CommandDelayEstimator(forgetting=1.0)


def test_plant_latency_applies_the_command_late():
    p = dict(PLANT_PARAMS.defaults(), command_latency_s=1.3e-3)   # one period + 30 %
    plant = GearMotorPlant(p)
    cmds = [50.0, 100.0, 150.0, 200.0, 250.0]
    applied = []
    for c in cmds:
        plant.step(c)
        applied.append(plant.applied_pwm)
    # interval k runs on Q_{k-2} for 30 %, then on Q_{k-1}; nothing was commanded before the start
    expected = [0.0, 0.7 * 50, 0.3 * 50 + 0.7 * 100, 0.3 * 100 + 0.7 * 150, 0.3 * 150 + 0.7 * 200]
    assert applied == pytest.approx(expected)
    plant.reset()
    plant.step(80.0)
    assert plant.applied_pwm == 0.0                   # history cleared by reset


def test_zero_latency_plant_and_zero_estimate_reproduce_the_paper_loop():
    base = run_experiment(ExperimentConfig(seconds=14.0), keep_series=True)
    off = run_experiment(ExperimentConfig(seconds=14.0, controller=dict(
        ExperimentConfig().controller, command_delay_estimate=False)), keep_series=True)
    # the echo equals the command up to rounding: the estimate stays exactly 0, results bit-identical
    assert np.array_equal(base['series']['command_pwm'], off['series']['command_pwm'])


def _run(latency_s, paper=False, seconds=20.0, **ctrl):
    cfg = ExperimentConfig(seconds=seconds)
    if paper:   # config/paper.yaml: q̈^S for the model, one-step forecast, no delay estimate
        cfg.controller = CONTROLLER_PARAMS.validate(ctrl, base=CONTROLLER_PARAMS.paper_values())
    else:
        cfg.controller.update(ctrl)
    cfg.plant['command_latency_s'] = latency_s
    return run_experiment(cfg, keep_series=False)


def test_delay_aware_forecast_recovers_the_latency_loss_of_the_papers_forecast():
    lockstep = _run(0.0, paper=True)
    plain = _run(6e-4, paper=True)
    aware = _run(6e-4, paper=True, command_delay_estimate=True)
    # measured (20 s, s = 3, no spring, calibrated plant, mrad): lockstep 8.03 / 1.08, plain 9.96 / 1.57,
    # delay-aware 7.50 / 1.05 (e_max / mu_e)
    assert plain['e_max'] > 1.15 * lockstep['e_max']
    assert aware['e_max'] < 0.85 * plain['e_max']
    assert aware['e_max'] < 1.1 * lockstep['e_max']
    assert aware['mu_e'] < 0.75 * plain['mu_e']


def test_estimated_fraction_matches_the_plant_latency():
    ctrl = RfptController()
    plant = GearMotorPlant(dict(PLANT_PARAMS.defaults(), command_latency_s=4e-4))
    for k in range(6000):
        plant.step(ctrl.step(k * 1e-3, plant.measured_position_rad(), plant.applied_pwm))
    assert ctrl.delay.fraction == pytest.approx(0.4, abs=0.03)
    assert ctrl.internal_values()[ctrl.internal_labels().index('command_delay_fraction')] == ctrl.delay.fraction


def test_two_step_horizon_handles_a_whole_period_of_latency():
    # a plant that applies commands a whole period late (f = 1), edge-velocity model, full virtual steps
    one = _run(1e-3, forecast_horizon_steps=1, virtual_steps_scale_with_delay=False, virtual_step_gain=1.0)
    two = _run(1e-3, virtual_steps_scale_with_delay=False, virtual_step_gain=1.0)
    # measured (20 s, s = 3, no spring, full virtual steps, mrad): one-step 15.83 / 1.40, two-step 8.95 /
    # 0.63 (lockstep 3.78)
    assert two['e_max'] < 0.7 * one['e_max']
    assert two['mu_e'] < 0.6 * one['mu_e']


def test_virtual_steps_relaxed_by_the_delay_keep_s3_ahead_of_s1():
    # 0.6 ms latency, 40 s, no spring (mrad, docs/FORECAST.md): full virtual steps (r = 1, no relaxation)
    # 6.29 / 0.527 fall behind s = 1 5.70 / 0.419; r = 1 relaxed by 1 - f/2, 5.56 / 0.475; the defaults
    # (r = 0.5, 1 - f/2) 4.26 / 0.419. In lockstep the relaxation changes nothing
    s1 = _run(6e-4, seconds=40.0, steps=1)
    full = _run(6e-4, seconds=40.0, virtual_steps_scale_with_delay=False, virtual_step_gain=1.0)
    relaxed = _run(6e-4, seconds=40.0, virtual_step_gain=1.0)
    default = _run(6e-4, seconds=40.0)
    assert full['e_max'] > s1['e_max']
    assert relaxed['e_max'] < full['e_max'] and relaxed['mu_e'] < full['mu_e']
    assert default['e_max'] < 0.85 * s1['e_max'] and default['mu_e'] < 1.1 * s1['mu_e']
    assert _run(0.0)['e_max'] == _run(0.0, virtual_steps_scale_with_delay=False)['e_max']


def test_delay_parameters_are_validated_and_retunable():
    ctrl = RfptController({'command_delay_estimate': False, 'command_delay_fraction': 0.3})
    assert ctrl.delay.fraction == 0.3
    ctrl.set_params({'command_delay_fraction': 0.5})
    assert ctrl.delay.fraction == 0.5
    with pytest.raises(ParamError, match='command_delay_fraction'):
        ctrl.set_params({'command_delay_fraction': 1.5})
    with pytest.raises(ParamError, match='forecast_horizon_steps'):
        ctrl.set_params({'forecast_horizon_steps': 3})
    assert ctrl.delay.fraction == 0.5 and ctrl.params['forecast_horizon_steps'] == 2
    ctrl.set_params({'command_delay_estimate': True})   # estimating from the fixed value
    assert ctrl.delay.fraction == 0.5


class _Scripted:
    """Latency draws given in advance (N(0, 1) values), for an exact timeline."""

    def __init__(self, values):
        self.values = list(values)

    def gauss(self, mu, sigma):
        return self.values.pop(0)


def test_jittered_latency_applies_on_arrival_and_drops_overtaken_commands():
    p = dict(PLANT_PARAMS.defaults(), command_latency_s=1e-3, command_latency_jitter_s=1e-3)
    plant = GearMotorPlant(p)
    # latencies 1.5, 0.2, 0.3, 0.1 ms: command 0 lands at 1.5 ms, after command 1 (1.2 ms): dropped
    plant._rng = _Scripted([0.5, -0.8, -0.7, -0.9])
    applied = []
    for c in (100.0, 200.0, 150.0, 50.0):
        plant.step(c)
        applied.append(plant.applied_pwm)
    assert applied == pytest.approx([0.0, 0.8 * 200, 0.3 * 200 + 0.7 * 150, 0.1 * 150 + 0.9 * 50])


def test_jitter_is_seeded_and_tiny_jitter_is_the_constant_latency():
    def applied_series(**over):
        plant = GearMotorPlant(dict(PLANT_PARAMS.defaults(), command_latency_s=4e-4, **over))
        out = []
        for k in range(300):
            plant.step(100.0 * np.sin(k / 7.0))
            out.append(plant.applied_pwm)
        return out
    assert applied_series(command_latency_jitter_s=1e-12) == applied_series()
    a = applied_series(command_latency_jitter_s=2e-4, command_latency_seed=5)
    assert a == applied_series(command_latency_jitter_s=2e-4, command_latency_seed=5)
    assert a != applied_series(command_latency_jitter_s=2e-4, command_latency_seed=6)


def test_offline_jitter_model_orders_the_forecast_options():
    # N(0.6 ms, 0.2 ms) latency, seed 1, the paper's q̈^S model: the delay-aware one-step forecast
    # and the two-step forecast both beat the plain one in mu_e
    def run(**ctrl):
        cfg = ExperimentConfig(seconds=20.0, controller=CONTROLLER_PARAMS.validate(
            ctrl, base=CONTROLLER_PARAMS.paper_values()))
        cfg.plant.update(command_latency_s=6e-4, command_latency_jitter_s=2e-4)
        return run_experiment(cfg, keep_series=False)
    plain, aware = run(), run(command_delay_estimate=True)
    assert aware['mu_e'] < 0.8 * plain['mu_e']
    assert aware['e_max'] < plain['e_max']
