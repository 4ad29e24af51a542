"""rfpt-bringup (rfpt_tools/bringup.py): each phase on the simulated plant, each wiring fault named with no
later phase run, Ctrl-C in each phase leaving PWM 0, the fit on hidden plants, and the whole command
through the emulated board (firmware core on a real pseudo-terminal, the bridge's serial link). No ROS.
"""
from __future__ import annotations

import json
import math

import pytest

from rfpt_bridge import fw_core
from rfpt_tools import bringup, bringup_family
from rfpt_tools.bringup_bench import SimBench
from rfpt_tools.bringup_phases import PhaseGuard, PhaseLimits, Schedule, friction_program

pytestmark = pytest.mark.sim
needs_fw = pytest.mark.skipif(not fw_core.default_library_path().is_file(),
                              reason='librfpt_fw.so not built (./scripts/build-firmware-host.sh)')


@pytest.mark.unit
def test_the_guard_stops_at_the_travel_window_and_the_time_limit_and_clips_the_pwm():
    lim = PhaseLimits(pwm_ceiling=100.0, travel_rad=0.01, time_s=0.005)
    guard = PhaseGuard(lim, 0, 2 * math.pi / 8384, 1e-3)
    assert guard.update(10) == '' and guard.clip(150.0) == 100.0 and guard.clip(float('nan')) == 0.0
    assert 'travel window' in guard.update(20)
    guard = PhaseGuard(lim, 0, 2 * math.pi / 8384, 1e-3)
    assert [guard.update(0) for _ in range(6)][-1].startswith('time limit')
    with pytest.raises(ValueError):
        PhaseLimits(pwm_ceiling=255.0, travel_rad=1.0, time_s=1.0)
    sched = Schedule([5.0, 6.0])
    assert [sched.update(0) for _ in range(3)] == [5.0, 6.0, 0.0] and sched.done


@pytest.mark.parametrize('fault,verdict', [('motor_reversed', 'reversed'), ('encoder_reversed', 'reversed'),
                                           ('encoder_ab_swapped', 'reversed'), ('encoder_dead', 'no_motion')])
def test_a_wiring_fault_is_named_and_no_later_phase_runs(capsys, fault, verdict):
    assert bringup.main(['--set', f'{fault}=true', '--json']) == 1
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert [p['phase'] for p in out['phases']] == ['wiring'] and out['phases'][0]['verdict'] == verdict
    assert not out['passed'] and 'phase wiring failed' in cap.err and '[2/3]' not in cap.err


def test_the_breakaway_phase_finds_the_models_breakaway_pwm():
    bench = SimBench({})
    p = bench.plant.params
    res = bringup.run_breakaway(bench, [])
    # at rest the drive k_t V(u)/R meets the static friction: u_b = u_dz + τ_s R (u_max - u_dz) / (k_t V_s)
    u_b = p['dead_zone_pwm'] + p['static_friction_nm'] * p['resistance_ohm'] * (p['pwm_max'] - p['dead_zone_pwm']) / (
        p['torque_constant_nm_per_a'] * p['supply_voltage_v'])
    assert res['passed'], res
    up, down = res['breakaway_pwm']
    # measured +91/-90 against 87.5: the output bearing's friction and the load-dependent gear friction at
    # rest (μ_Ls times the mesh torque) that this rigid balance leaves out add ~3 PWM
    assert abs(up - u_b) <= 6.0 and abs(-down - u_b) <= 6.0, (res['breakaway_pwm'], u_b)
    assert bench.last_pwm == 0.0


def test_the_friction_program_is_bounded():
    sched = friction_program(90.0, 230.0)
    assert max(abs(u) for u in sched.pwm) <= 230.0 and sched.duration_s < bringup.PHASE_LIMITS['friction'].time_s


@pytest.mark.parametrize('name', ['wiring', 'breakaway', 'friction'])
def test_ctrl_c_in_each_phase_leaves_pwm_0_and_names_the_phase(name):
    def hook(phase, tick):
        if phase == name and tick == 300:
            raise KeyboardInterrupt

    bench = SimBench({}, tick_hook=hook)
    bench.phase = ''
    with pytest.raises(KeyboardInterrupt):
        bringup.run_phases(bench, {}, 'native')
    assert bench.phase == name and bench.last_pwm == 0.0


#: Bounds of |relative error| over the family of hidden plants of test_the_fit_recovers_hidden_plants
#: (rfpt_tools.bringup_family.hidden_plant, seeds 0-1). Measured worst |error| over these seeds
#: (python -m rfpt_tools.bringup_family --plants 2 --seed 0 --rerun): inertia 0.6 %, Coulomb 12.3 %,
#: static friction 2.7 %, dead zone 5.8 %, backlash 8.0 %; over seeds 0-9 the backlash misses ±25 %
#: on 5 of 10 plants (docs/BRINGUP.md), hence its wider bound here.
THRESHOLDS = {'inertia_kg_m2': 0.05, 'coulomb_friction_nm': 0.15, 'static_friction_nm': 0.10,
              'dead_zone_pwm': 0.10, 'backlash_rad': 0.30}
#: Bound of |e_max(fitted) / e_max(hidden) - 1| of the re-run (measured 8.9 % and 0.8 %, seeds 0-1).
RERUN_THRESHOLD = 0.15


def test_the_fit_recovers_hidden_plants():
    res = bringup_family.run_family(2, seed=0, plant='sim', rerun=True)
    assert all(r['passed'] for r in res['plants']), res['plants']
    s = res['summary']
    for name, bound in THRESHOLDS.items():
        assert s[name]['worst_abs_error'] < bound, (name, s[name])
    # every interval of these two plants holds the true value (measured: 10 of 10)
    assert all(s[name]['covered'] == 2 for name in THRESHOLDS), s
    assert s['rerun_e_max']['worst_abs_error'] < RERUN_THRESHOLD, s['rerun_e_max']


@pytest.mark.unit
def test_the_family_check_scores_against_the_truth(capsys):
    hidden = bringup_family.hidden_plant(7)
    assert hidden == bringup_family.hidden_plant(7) and hidden != bringup_family.hidden_plant(8)
    table = [{'parameter': n, 'value': 1.12 * v, 'interval': [0.9 * v, 1.2 * v]} for n, v in hidden.items()]
    score = bringup_family.score_plant(hidden, [{'phase': 'friction', 'passed': True, 'table': table, 'plant': {}}])
    p = score['params']
    assert p['coulomb_friction_nm']['within'] and not p['dead_zone_pwm']['within']
    assert all(v['covered'] and abs(v['error'] - 0.12) < 1e-12 for v in p.values())
    assert bringup_family.main(['--plants', '0']) == 2 and '--plants' in capsys.readouterr().err


@pytest.mark.unit
def test_bad_input_exits_2(capsys):
    assert bringup.main(['--plant', 'serial']) == 2 and '--port' in capsys.readouterr().err
    assert bringup.main(['--set', 'bogus=1']) == 2 and "'bogus'" in capsys.readouterr().err
    assert bringup.main(['--plant', 'serial', '--port', '/dev/null', '--set', 'dead_zone_pwm=30']) == 2
    assert bringup.main(['--twins', '-1']) == 2 and '--twins' in capsys.readouterr().err


@needs_fw
@pytest.mark.unit
def test_the_whole_command_through_the_emulated_board(tmp_path, capsys):
    from rfpt_common.paramspec import load_ros_params_yaml

    out = tmp_path / 'fitted.yaml'
    # a host stall > 100 ms trips the board's watchdog, and a loaded host answers more than 5 % of the
    # ticks late (15.7 % with a second test suite running beside this one): that run fails its phase,
    # rightly; it is run again
    for _ in range(3):
        rc = bringup.main(['--plant', 'emulator', '--json', '--quiet', '--out', str(out), '--overwrite',
                           '--twins', '0'])
        res = json.loads(capsys.readouterr().out)
        reason = res['phases'][-1]['reason']
        if rc == 0 or not ('WATCHDOG' in reason or 'acted a tick late' in reason):
            break
    assert rc == 0, res
    assert [p['phase'] for p in res['phases']] == ['link', 'wiring', 'breakaway', 'friction']
    assert res['phases'][0]['link']['protocol_version'] == res['phases'][0]['link']['host_protocol_version']
    bench_s = sum(p['seconds'] for p in res['phases'])
    assert bench_s < 180.0, bench_s
    values = load_ros_params_yaml(str(out), ['sim'])
    assert abs(values['inertia_kg_m2'] / 0.0225 - 1.0) < 0.1, values


def test_the_report_has_a_figure_of_each_phase_and_the_recording_reads_back(tmp_path, capsys):
    from rosbags.highlevel import AnyReader

    from rfpt_tools.fit_plant import load_bag

    report, mcap = tmp_path / ('bringup' + '.md'), tmp_path / 'bringup.mcap'
    assert bringup.main(['--quiet', '--twins', '0', '--report', str(report), '--record', str(mcap)]) == 0
    text = report.read_text()
    for name in ('wiring', 'breakaway', 'friction'):
        png = tmp_path / f'bringup_{name}.png'
        assert png.is_file() and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert f'](bringup_{name}.png)' in text
    assert 'regenerate with `rfpt-bringup --quiet --twins 0 --report' in text and 'backlash_rad' in text
    with AnyReader([mcap]) as reader:   # an independent reader
        counts = {c.topic: c.msgcount for c in reader.connections}
    run = load_bag(str(mcap))          # the columns rfpt-fit-plant reads
    assert counts['/joint_states'] == run.t_s.size > 20000 and 0.0 < run.applied_pwm.max() <= 230.0
    capsys.readouterr()
    assert bringup.main(['--quiet', '--report', str(report)]) == 2 and 'exists' in capsys.readouterr().err
