"""The offline experiment: the paper's claims on the nominal plant, robustness, the CLI."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rfpt_controller.indices import default_window, tracking_indices
from rfpt_sim.experiment import ExperimentConfig, main, run_experiment
from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_sim.params import PLANT_PARAMS


def run(steps, spring, seconds=40.0, **plant):
    cfg = ExperimentConfig(controller=CONTROLLER_PARAMS.validate({'steps': steps}),
                           plant=PLANT_PARAMS.validate(dict(plant, spring_enabled=spring)), seconds=seconds)
    return run_experiment(cfg, keep_series=False)


@pytest.fixture(scope='module')
def spring_runs():
    return {s: run(s, True) for s in (1, 3)}


def test_multistep_beats_single_step_with_spring(spring_runs):
    s1, s3 = spring_runs[1], spring_runs[3]
    assert s3['e_max'] <= 0.012 and s3['mu_e'] <= 0.002
    assert s1['e_max'] >= s3['e_max'] / 0.75


def test_multistep_not_worse_without_spring():
    assert run(3, False)['e_max'] <= run(1, False)['e_max']


def test_runs_are_deterministic(spring_runs):
    again = run(3, True)
    assert again['e_max'] == spring_runs[3]['e_max'] and again['mu_e'] == spring_runs[3]['mu_e']


# Plant variation: inertia over the brief's plausible 0.017-0.05 kg·m²; dead zone ±50 %; friction
# ±30 %; spring stiffness ±33 %. The paper's tuning must stay stable (bounded, small error) on all.
@pytest.mark.parametrize('variant', [
    {'inertia_kg_m2': 0.017}, {'inertia_kg_m2': 0.05}, {'dead_zone_pwm': 10.0}, {'dead_zone_pwm': 30.0},
    {'coulomb_friction_nm': 0.16, 'static_friction_nm': 0.27},
    {'coulomb_friction_nm': 0.3, 'static_friction_nm': 0.5},
    {'spring_stiffness_n_per_m': 200.0}, {'spring_stiffness_n_per_m': 400.0},
])
def test_paper_tuning_stable_under_plant_variation(variant):
    res = run(3, True, seconds=20.0, **variant)
    assert res['e_max'] < 0.03, variant
    assert res['mu_e'] < 0.005, variant


def test_indices_formula():
    t = np.arange(10) * 1.0
    e = np.array([0, 0, -3, 4, 0, 0, 0, 0, 0, 0], dtype=float)
    r = tracking_indices(t, e, (2.0, 4.0))
    assert r == {'e_max': 4.0, 'mu_e': 3.5, 'sigma_e': 0.5, 'samples': 2}
    assert default_window(40.0) == (25.0, 40.0) and default_window(20.0) == (12.5, 20.0)


def test_cli_json(capsys):
    assert main(['--seconds', '4', '--steps', '1', '--spring', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert {'e_max', 'mu_e', 'sigma_e', 'wall_s', 'steps_run'} <= set(out)
    assert out['window_s'] == [2.5, 4.0] and out['steps_run'] == 4000 and out['spring'] is True


def test_cli_out_series(tmp_path):
    path = tmp_path / 'series.csv'
    assert main(['--seconds', '2', '--out', str(path)]) == 0
    data = np.genfromtxt(path, delimiter=',', names=True)
    assert data.shape == (2000,) and 'q_N_rad' in data.dtype.names


@pytest.mark.parametrize('argv, needle', [
    (['--set', 'lambda_per_s=-3'], "parameter 'lambda_per_s'"),
    (['--set', 'no_such_param=1'], "parameter 'no_such_param'"),
    (['--set', 'steps=abc'], "parameter 'steps'"),
    (['--steps', '0'], "'steps': 0 is outside int in [1, 10]"),
    (['--window', '30:20'], "parameter 'window'"),
    (['--seconds', '10', '--window', '5:20'], 'after the run'),
])
def test_cli_bad_values_exit_2_with_reason(argv, needle, capsys):
    assert main(argv + ['--seconds', '1'] if '--seconds' not in argv else argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count('\n') == 1


def test_cli_params_file(tmp_path, capsys):
    f = tmp_path / 'p.yaml'
    f.write_text('controller:\n  ros__parameters:\n    steps: 1\nsim:\n  ros__parameters:\n'
                 '    spring_enabled: true\n')
    assert main(['--seconds', '2', '--params-file', str(f), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['steps'] == 1 and out['spring'] is True


def test_table_console_script():
    proc = subprocess.run([sys.executable, '-m', 'rfpt_sim.experiment', '--table', '--seconds', '3'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'paper e_max' in proc.stdout and proc.stdout.count('\n') >= 7
