"""The robustness campaign (rfpt_sim/robustness.py, rfpt-robustness): sampler, classifier, torque balance, a small campaign."""
import json
import math

import numpy as np
import pytest

from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_sim import robustness as rb
from rfpt_sim.experiment import ExperimentConfig
from rfpt_sim.params import PLANT_PARAMS
from rfpt_sim.plant import GearMotorPlant
from rfpt_tools import robustness as cli

pytestmark = pytest.mark.unit


# ------------------------------------------------------------------------------------ sampler
def test_sample_is_seeded():
    a, b, c = rb.sample_plants(20, 7), rb.sample_plants(20, 7), rb.sample_plants(20, 8)
    assert [p.factors for p in a] == [p.factors for p in b]
    assert [p.factors for p in a] != [p.factors for p in c]
    # the nominal plant and the extremes do not depend on the seed
    n_fixed = 1 + 2 * len(rb.BOX)
    assert [p.factors for p in a[:n_fixed]] == [p.factors for p in c[:n_fixed]]


def test_sample_composition_and_box_bounds():
    plants = rb.sample_plants(50, 3)
    assert len(plants) == 1 + 2 * len(rb.BOX) + 50
    assert [p.index for p in plants] == list(range(len(plants)))
    assert plants[0].kind == 'nominal' and plants[0].changed() == {}
    extremes = [p for p in plants if p.kind == 'extreme']
    for name, (low, high, _) in rb.BOX.items():
        # each parameter alone, once at each end
        ends = sorted(p.factors[name] for p in extremes if p.changed().keys() == {name})
        assert ends == [low, high] or (low == 1.0 and ends == [high]), name
    for p in plants:
        for name, f in p.factors.items():
            low, high, _ = rb.BOX[name]
            assert low <= f <= high, (p.label(), name, f)
    assert len(rb.sample_plants(5, 3, extremes=False)) == 6


def test_box_covers_the_issue_ranges():
    assert rb.BOX['supply_voltage_v'][:2] == (0.8, 1.25)
    assert rb.BOX['backlash_rad'][:2] == (0.0, 2.5)
    for name, (low, high, scale) in rb.BOX.items():
        assert name in PLANT_PARAMS, name
        if name not in ('supply_voltage_v', 'backlash_rad'):
            assert (low, high, scale) == (0.5, 2.5, 'log'), name


def test_box_around_a_plant_leaves_out_zero_values():
    calibrated = PLANT_PARAMS.defaults()
    box = rb.box_for(calibrated)
    assert 'spring_friction_nm' not in box and len(box) == len(rb.BOX) - 1
    assert 'spring_friction_nm' in rb.box_for(dict(calibrated, spring_friction_nm=0.15))
    assert list(rb.box_for(calibrated, ['dead_zone_pwm', 'spring_friction_nm'])) == ['dead_zone_pwm']


@pytest.mark.parametrize('n', [1, 7, 40])
def test_latin_hypercube_stratifies_every_dimension(n):
    u = rb.latin_hypercube(n, 5, np.random.default_rng(11))
    assert u.shape == (n, 5) and (u >= 0.0).all() and (u < 1.0).all()
    for j in range(5):
        # exactly one point in each of the n strata [i/n, (i+1)/n)
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))


def test_lhs_factors_stratify_in_their_scale():
    n = 30
    plants = [p for p in rb.sample_plants(n, 5) if p.kind == 'lhs']
    for name, (low, high, scale) in rb.BOX.items():
        f = np.array([p.factors[name] for p in plants])
        u = np.log(f / low) / math.log(high / low) if scale == 'log' else (f - low) / (high - low)
        assert sorted(np.floor(u * n + 1e-12).astype(int)) == list(range(n)), name


def test_box_factor_maps_the_ends():
    assert rb.box_factor(0.0, 0.5, 2.5, 'log') == pytest.approx(0.5)
    assert rb.box_factor(1.0, 0.5, 2.5, 'log') == pytest.approx(2.5)
    assert rb.box_factor(0.5, 0.5, 2.5, 'log') == pytest.approx(math.sqrt(0.5 * 2.5))
    assert rb.box_factor(0.5, 0.0, 2.5, 'lin') == pytest.approx(1.25)


def test_plant_values_keep_a_physical_plant():
    base = PLANT_PARAMS.defaults()
    ones = dict.fromkeys(rb.BOX, 1.0)
    weird = rb.PlantSample(1, 'lhs', dict(ones, coulomb_friction_nm=2.5, static_friction_nm=0.5,
                                          torque_constant_nm_per_a=2.5, back_emf_v_s_per_rad=0.5))
    p = rb.plant_values(base, weird, spring=True)
    assert p['spring_enabled'] is True
    assert p['static_friction_nm'] == pytest.approx(p['coulomb_friction_nm'])
    assert p['torque_constant_nm_per_a'] == pytest.approx(rb.MAX_GEAR_EFFICIENCY * p['back_emf_v_s_per_rad'])
    nominal = rb.plant_values(base, rb.PlantSample(0, 'nominal', ones), spring=False)
    assert nominal == dict(base, spring_enabled=False)


def test_short_runs_keep_the_protocol_in_proportion():
    ctrl = CONTROLLER_PARAMS.defaults()
    c = rb.protocol_controller(ctrl, 20.0, {})
    assert (c['deformation_start_step'], c['multistep_start_step']) == (750, 6250)
    assert rb.protocol_controller(ctrl, 40.0, {}) == ctrl
    kept = rb.protocol_controller(ctrl, 20.0, {'multistep_start_step': 9000})
    assert kept['multistep_start_step'] == ctrl['multistep_start_step']


# ------------------------------------------------------------------------------ torque balance
def _full_pwm_moves(params: dict, q_rad: float, direction: int) -> bool:
    plant = GearMotorPlant(params)
    plant.rest_at(q_rad, direction)
    for _ in range(300):
        plant.step(direction * params['pwm_max'])
    return abs(plant.q_rad - q_rad) > 1e-4


@pytest.mark.parametrize('backlash', [0.0, 0.05])
def test_breakaway_margin_agrees_with_the_plants_own_integration(backlash):
    # a stiff spring (x2.5) over the trajectory's range, both directions: where the torque balance
    # says full PWM cannot break the shaft away, 0.3 s of full PWM does not move it, and vice versa
    params = PLANT_PARAMS.validate({'spring_enabled': True, 'spring_stiffness_n_per_m': 975.0 * 2.5,
                                    'backlash_rad': backlash})
    seen = set()
    for q in np.linspace(-4 * math.pi, 4 * math.pi, 13):
        for d in (1, -1):
            probe = GearMotorPlant(params)
            probe.rest_at(q, d)
            m = probe.breakaway_margin_nm(d)
            if abs(m) < 0.05:     # the output bearing (0.011 N*m) sits inside this band
                continue
            assert _full_pwm_moves(params, q, d) == (m > 0.0), (q, d, m)
            seen.add(m > 0.0)
    assert seen == {True, False}


def test_rest_at_settles_the_output_on_the_mesh():
    params = PLANT_PARAMS.validate({'spring_enabled': True})
    plant = GearMotorPlant(params)
    plant.rest_at(4 * math.pi, -1)
    tau = plant.static_load_torque_nm()
    d = plant.q_rad - plant.q_out_rad
    half = 0.5 * params['backlash_rad']
    # the mesh, closed on the side the spring pushes, carries the spring torque
    mesh = params['gear_stiffness_nm_per_rad'] * (d - math.copysign(half, tau))
    assert mesh == pytest.approx(tau, abs=1e-9)
    assert plant.omega_rad_s == 0.0 and plant.omega_out_rad_s == 0.0


# ---------------------------------------------------------------------------------- classifier
def _result(n=2000, e_max=0.01, sat_from=None, sign=1, still=True, **extra):
    t = np.arange(n) * 1e-3
    u = np.zeros(n)
    q = np.linspace(0.0, 1.0, n)
    if sat_from is not None:
        u[sat_from:] = sign * 255.0
        if still:
            q[sat_from:] = q[sat_from]
    series = {'t_s': t, 'command_pwm': u, 'q_meas_rad': q, 'q_true_rad': q.copy()}
    return dict({'e_max': e_max, 'mu_e': e_max / 10, 'sigma_e': e_max / 10, 'window_s': [1.0, 2.0],
                 'series': series}, **extra)


def _cfg(**plant):
    return ExperimentConfig(plant=PLANT_PARAMS.validate(plant), seconds=2.0)


def test_tracking_run_is_not_a_runaway():
    v = rb.classify(_result(), _cfg())
    assert (v['outcome'], v['runaway'], v['beyond_motor'], v['stall']) == ('tracks', False, None, None)
    assert v['supervised'] is False and v['saturation_share'] == 0.0 and v['degrades'] == []


def test_runaway_by_error_and_by_saturation():
    assert rb.classify(_result(e_max=0.21), _cfg())['runaway']
    assert not rb.classify(_result(e_max=0.19), _cfg())['runaway']
    # saturated (and moving) on 30 % of the window 1-2 s: a runaway although e_max is small
    v = rb.classify(_result(sat_from=1700, still=False), _cfg())
    assert v['saturation_share'] == pytest.approx(0.3) and v['runaway'] and v['stall'] is None
    assert not rb.classify(_result(sat_from=1900, still=False), _cfg())['runaway']   # 10 %


def test_stall_found_and_checked_against_the_torque_balance():
    # saturated and still from 1.2 s: the stall is confirmed 0.5 s later
    v = rb.classify(_result(e_max=0.5, sat_from=1200), _cfg())
    assert v['stall']['t_s'] == pytest.approx(1.2 + rb.STALL_TIME_S - 1e-3)
    assert v['stall']['direction'] == 1
    # nominal plant without spring: full PWM breaks away anywhere, so the controller lost it
    assert v['stall']['margin_nm'] > 0 and v['beyond_motor'] is None and v['runaway']
    # the same series on a plant whose motor cannot start (k_t x0.2): beyond the motor
    weak = rb.classify(_result(e_max=0.5, sat_from=1200), _cfg(torque_constant_nm_per_a=0.664 * 0.2))
    assert weak['stall']['margin_nm'] < 0 and weak['beyond_motor'] == 'stall' and weak['runaway']


def test_short_saturation_is_no_stall():
    assert rb.find_stall(_result(sat_from=1600)['series'], 255.0, 1e-3) is None   # 0.4 s
    assert rb.find_stall(_result(sat_from=1400, still=False)['series'], 255.0, 1e-3) is None


def test_demand_beyond_the_supply_is_beyond_the_motor():
    cfg = _cfg(back_emf_v_s_per_rad=1.1 * 2.5)
    assert rb.voltage_headroom(cfg.plant, cfg.controller) < 1.0
    assert rb.voltage_headroom(_cfg().plant, _cfg().controller) > 1.0
    assert rb.follower_lag_rad(cfg.plant, cfg.controller) > 5.0
    assert rb.follower_lag_rad(_cfg().plant, _cfg().controller) < 1e-4
    v = rb.classify(_result(e_max=3.0), cfg)
    assert v['beyond_motor'] == 'demand' and v['follower_lag_rad'] > 5.0
    assert rb.classify(_result(e_max=0.01), cfg)['beyond_motor'] is None   # not lost: nothing to explain


def test_a_little_short_of_voltage_is_the_controllers_loss():
    # the supply at 0.8x with the spring: the trajectory's peak asks more than the supply (headroom
    # 0.955), but an ideal follower lags it by only 46 mrad: a lost run is the controller's
    cfg = _cfg(supply_voltage_v=14.0 * 0.8, spring_enabled=True)
    assert rb.voltage_headroom(cfg.plant, cfg.controller) < 1.0
    assert rb.follower_lag_rad(cfg.plant, cfg.controller) < rb.RUNAWAY_E_MAX_RAD
    v = rb.classify(_result(e_max=3.0), cfg)
    assert v['runaway'] and v['beyond_motor'] is None


def test_full_voltage_speed():
    plant = GearMotorPlant(PLANT_PARAMS.validate({}))
    p = plant.params
    # no load: (V_s - R/k_t tau_c')/(k_e + R b/k_t)
    r_kt = p['resistance_ohm'] / p['torque_constant_nm_per_a']
    expect = (p['supply_voltage_v'] - r_kt * (p['coulomb_friction_nm'] + p['output_friction_nm'])) / (
        p['back_emf_v_s_per_rad'] + r_kt * p['viscous_friction_nm_s_per_rad'])
    assert plant.full_voltage_speed_rad_s(0.0, 1) == pytest.approx(expect)
    assert plant.full_voltage_speed_rad_s(0.0, -1) == pytest.approx(expect)
    # a load that holds it: 0
    stiff = GearMotorPlant(PLANT_PARAMS.validate({'spring_enabled': True, 'spring_stiffness_n_per_m': 9e4}))
    assert min(stiff.full_voltage_speed_rad_s(q, d) for q in np.linspace(-6, 6, 61) for d in (1, -1)) == 0.0


def test_a_supervisors_stall_stop_is_checked_at_its_time():
    # stopped by a supervisor 0.2 s into the stall (before find_stall's 0.5 s): the state at the stop counts
    stop = {'reason': 'stall', 't_s': 1.4}
    res = _result(e_max=0.5, sat_from=1200, safe_stop=stop)
    res['series']['command_pwm'][1400:] = 0.0
    weak = rb.classify(res, _cfg(torque_constant_nm_per_a=0.664 * 0.2))
    assert weak['outcome'] == 'safe_stop' and weak['beyond_motor'] == 'stall'
    assert weak['stall']['t_s'] == pytest.approx(1.4) and weak['stall']['direction'] == 1
    assert rb.classify(res, _cfg())['beyond_motor'] is None


def test_a_stop_of_any_class_on_a_still_shaft_is_checked_too():
    # a divergence stop 0.3 s into a stall: the shaft stood still before it, so its state counts
    stop = {'reason': 'divergence', 't_s': 1.5}
    res = _result(e_max=0.5, sat_from=1200, safe_stop=stop)
    res['series']['command_pwm'][1500:] = 0.0
    weak = rb.classify(res, _cfg(torque_constant_nm_per_a=0.664 * 0.2))
    assert weak['beyond_motor'] == 'stall' and weak['stall']['t_s'] == pytest.approx(1.5)
    # a stop of a moving shaft is not: nothing to check at rest
    moving = _result(e_max=0.5, sat_from=1200, still=False, safe_stop=stop)
    assert rb.classify(moving, _cfg(torque_constant_nm_per_a=0.664 * 0.2))['stall'] is None


def test_supervisor_fields_are_read_when_present():
    stop = {'kind': 'safe_stop', 'reason': 'stall', 'action': 'pwm_zero_latched', 't_s': 1.5, 'pwm_sign': -1}
    deg = [{'kind': 'degrade', 'reason': 'saturation', 'action': 'forecast_off', 't_s': 1.1}]
    v = rb.classify(_result(e_max=0.5, safe_stop=stop, degrades=deg, saturation_share=0.25), _cfg())
    assert v['outcome'] == 'safe_stop' and not v['runaway'] and v['supervised']
    assert v['safe_stop'] == {'reason': 'stall', 't_s': 1.5}
    assert v['degrades'] == [{'t_s': 1.1, 'reason': 'saturation', 'action': 'forecast_off'}]
    assert v['saturation_share'] == 0.25      # the run's own figure, not recomputed
    d = rb.classify(_result(safe_stop=None, degrades=deg), _cfg())
    assert d['outcome'] == 'degraded' and d['supervised']
    # other spellings of the time, missing fields
    assert rb.supervision_of({'safe_stop': {'reason': 'divergence', 'time_s': '2'}})[0] == \
        {'reason': 'divergence', 't_s': 2.0}
    assert rb.supervision_of({}) == (None, [], False)


def test_summary_counts_and_ratios():
    ones = dict.fromkeys(rb.BOX, 1.0)
    plants = [rb.PlantSample(0, 'nominal', ones), rb.PlantSample(1, 'lhs', dict(ones, inertia_kg_m2=2.0)),
              rb.PlantSample(2, 'lhs', dict(ones, inertia_kg_m2=0.6))]

    def row(i, spring, s, e, outcome='tracks', stop=None, beyond=None):
        return {'plant': i, 'kind': plants[i].kind, 'spring': spring, 'steps': s, 'e_max': e, 'mu_e': e / 10,
                'sigma_e': e, 'saturation_share': 0.0, 'outcome': outcome, 'runaway': outcome == 'runaway',
                'follower_lag_rad': None,
                'safe_stop': stop, 'degrades': [], 'supervised': stop is not None, 'stall': None, 'headroom': 2.0,
                'beyond_motor': beyond}
    rows = [row(0, sp, s, 0.01 if s == 1 else 0.006) for sp in (False, True) for s in (1, 3)]
    rows += [row(1, False, 1, 0.01), row(1, False, 3, 0.012), row(1, True, 1, 0.02),
             row(1, True, 3, 0.5, 'safe_stop', {'reason': 'divergence', 't_s': 3.0})]
    rows += [row(2, False, 1, 1.0, 'runaway', beyond='stall'), row(2, False, 3, 1.0, 'runaway', beyond='stall'),
             row(2, True, 1, 0.01), row(2, True, 3, 0.05, 'runaway')]
    s = rb.summarize(plants, rows)
    assert (s['plants'], s['runs'], s['runaways'], s['runaways_controller']) == (3, 12, 3, 1)
    assert s['runaways_beyond_motor'] == {'total': 2, 'stall': 2, 'demand': 0}
    assert s['safe_stops']['by_class'] == {'divergence': 1} and s['safe_stops']['total'] == 1
    # s = 1 keeps 5 pairs (not plant 2 spring off); s = 3 stops on one of them
    assert s['s1_kept'] == 5 and s['s3_no_stop_share'] == pytest.approx(4 / 5)
    assert s['s3_lost_where_s1_kept'] == {'total': 2, 'beyond_motor': 0}
    assert s['s3_over_s1_e_max']['max'] == pytest.approx(5.0)          # the s = 3 runaway counts
    assert s['s3_over_s1_e_max']['p50'] == pytest.approx(0.9)           # 0.6, 0.6, 1.2, 5.0
    assert s['s3_within_1p1_share'] == pytest.approx(2 / 5) and s['s3_over_1p5'] == 1
    # tracked within 3x the nominal s = 3 e_max (18 mrad): the nominal pairs and plant 1 spring off
    assert s['tracked_within_3x']['s3'] == pytest.approx(3 / 6)
    assert s['worst'][0]['outcome'] == 'runaway' and s['worst'][0]['beyond_motor'] is None
    text = rb.format_summary(dict(s, supervised=True))
    assert 'runaways                      3' in text and 'divergence 1' in text


def test_a_family_of_starts_is_judged_on_its_median_and_its_worst_outcome():
    """s = 3 against s = 1 on the medians of each side's starts; one stopped start stops the side."""
    ones = dict.fromkeys(rb.BOX, 1.0)
    plants = [rb.PlantSample(0, 'nominal', ones), rb.PlantSample(1, 'lhs', dict(ones, inertia_kg_m2=2.0))]

    def row(i, s, start, e, stop=None):
        return {'plant': i, 'kind': plants[i].kind, 'spring': True, 'steps': s, 'start': start, 'e_max': e,
                'mu_e': e / 10, 'sigma_e': e, 'saturation_share': 0.0, 'outcome': 'safe_stop' if stop else 'tracks',
                'runaway': False, 'follower_lag_rad': None, 'safe_stop': stop, 'degrades': [],
                'supervised': stop is not None, 'stall': None, 'headroom': 2.0, 'beyond_motor': None}
    # plant 0: one chaotic s = 3 start at 2x s = 1, the median at 0.6x; plant 1: one s = 3 start stopped
    rows = [row(0, 1, k, e) for k, e in enumerate((0.010, 0.011, 0.009))]
    rows += [row(0, 3, k, e) for k, e in enumerate((0.006, 0.020, 0.0062))]
    rows += [row(1, 1, k, 0.01) for k in range(3)]
    rows += [row(1, 3, 0, 0.008), row(1, 3, 1, 0.3, {'reason': 'divergence', 't_s': 4.0}), row(1, 3, 2, 0.008)]
    s = rb.summarize(plants, rows)
    assert s['runs'] == 12 and s['safe_stops']['total'] == 1 and s['s1_kept'] == 2
    assert s['s3_over_s1_e_max']['max'] == pytest.approx(0.0062 / 0.010)
    assert s['s3_no_stop_share'] == pytest.approx(0.5) and s['s3_over_1p5'] == 0
    merged = rb.merge_starts([r for r in rows if r['plant'] == 1 and r['steps'] == 3])
    assert merged['outcome'] == 'safe_stop' and merged['safe_stop']['reason'] == 'divergence'
    assert merged['e_max'] == pytest.approx(0.008) and merged['starts'] == 3


# -------------------------------------------------------------------------------- command line
def test_cli_rejects_bad_input_before_running(capsys, tmp_path):
    assert cli.main(['--plants', '-1']) == 2
    assert cli.main(['--starts', '0']) == 2
    assert cli.main(['--vary', 'no_such_parameter']) == 2
    assert cli.main(['--vary', 'spring_friction_nm']) == 2        # 0 on the calibrated plant
    assert cli.main(['--set', 'no_such=1']) == 2
    existing = tmp_path / 'x.csv'
    existing.write_text('keep')
    assert cli.main(['--csv', str(existing)]) == 2 and existing.read_text() == 'keep'
    err = capsys.readouterr().err
    assert err.count('rfpt-robustness: error:') == 6


@pytest.mark.sim
def test_cli_json_csv_and_figure(capsys, tmp_path):
    csv_path, fig = tmp_path / 'c.csv', tmp_path / 'c.png'
    rc = cli.main(['--plants', '1', '--no-extremes', '--seconds', '2', '--spring', 'on', '--json', '--quiet',
                   '--jobs', '1', '--starts', '2', '--csv', str(csv_path), '--figure', str(fig)])
    out = json.loads(capsys.readouterr().out)
    assert rc == (1 if out['runaways'] else 0)
    for key in ('plants', 'runaways', 'safe_stops', 'degrades', 's3_over_s1_e_max', 'worst'):
        assert key in out, key
    assert out['plants'] == 2 and out['runs'] == 8 and set(out['s3_over_s1_e_max']) == {'p50', 'p95', 'max'}
    assert out['starts'] == 2
    assert out['window_s'] == [1.25, 2.0] and out['multistep_start_s'] == pytest.approx(0.625)
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 9 and lines[0].startswith('plant,kind,spring,steps,start,outcome')
    assert sorted(line.split(',')[4] for line in lines[1:]) == ['0'] * 4 + ['1'] * 4
    assert fig.stat().st_size > 10_000


# ------------------------------------------------------------------------------ a small campaign
#: The small campaign of the sim lane: the nominal plant, four extremes that are known to be hard
#: (the stiff spring stalls at the reversal, the slow motor lacks the voltage, the sticky gearbox,
#: the wide dead zone) and seven Latin-hypercube plants of the whole box, spring on (where the loop
#: is lost), 12 s runs (the protocol in proportion: multi-stepping from 3.75 s, scored over
#: 7.5-12 s, a reversal at 10 s inside). 24 runs, about 20 CPU seconds.
SMALL_EXTREMES = (('spring_stiffness_n_per_m', 2.5), ('back_emf_v_s_per_rad', 2.5), ('static_friction_nm', 2.5),
                  ('dead_zone_pwm', 2.5))
SMALL_LHS, SMALL_SEED, SMALL_SECONDS = 7, 1, 12.0


def small_campaign_plants():
    box = rb.box_for(PLANT_PARAMS.defaults())
    plants = rb.sample_plants(SMALL_LHS, SMALL_SEED, box, extremes=False)
    ones = dict.fromkeys(box, 1.0)
    extremes = [rb.PlantSample(0, 'extreme', dict(ones, **{n: f})) for n, f in SMALL_EXTREMES]
    return [rb.PlantSample(i, p.kind, p.factors) for i, p in enumerate(plants[:1] + extremes + plants[1:])]


@pytest.fixture(scope='module')
def small_campaign():
    plants = small_campaign_plants()
    rows = rb.run_campaign(rb.campaign_jobs(ExperimentConfig(seconds=SMALL_SECONDS), plants, springs=(True,)))
    return plants, rows, rb.summarize(plants, rows, top=len(rows))


@pytest.mark.sim
def test_small_campaign(small_campaign):
    plants, rows, s = small_campaign
    assert len(plants) == 12 and s['runs'] == 24 and s['errors'] == 0, [r.get('error') for r in rows]
    by = {(r['plant'], r['spring'], r['steps']): r for r in rows}
    # the nominal plant tracks, and s = 3 beats s = 1 on it (measured 8.2 -> 4.9 mrad)
    n1, n3 = by[(0, True, 1)], by[(0, True, 3)]
    assert n1['outcome'] == n3['outcome'] == 'tracks' and n3['e_max'] < 0.8 * n1['e_max'], (n1, n3)
    # lost runs of plants beyond the motor are told apart from the controller's losses, whether they
    # ran away or were stopped: the slow motor lacks the voltage with either s; a stall the torque
    # balance confirms (measured with the supervisor: the stiff spring's s = 3 run is stopped for
    # divergence at the 10 s reversal, stalled 1.41 N*m short, where s = 1 degrades and tracks at
    # 54.6 mrad; plants #5 and #9 are stopped as stalls with either s)
    lost = [r for r in rows if r['runaway'] or r['safe_stop']]
    for s_ in (1, 3):
        slow = by[(2, True, s_)]
        assert slow in lost and slow['beyond_motor'] == 'demand', slow
    for r in lost:
        if r['stall'] is not None and r['stall']['margin_nm'] <= 0.0:
            assert r['beyond_motor'] == 'stall', r
    assert sum(r['beyond_motor'] == 'stall' for r in lost) >= 2
    # no run the controller loses on a plant the motor can move (measured with the supervisor: no
    # runaway; 11 of the 24 runs stopped, all beyond the motor: 5 stalled, 6 short of voltage); with a
    # supervisor no run runs away at all
    controller_lost = [(plants[r["plant"]].label(), r["steps"], r["e_max"], r["saturation_share"])
            for r in rows if r['runaway'] and not r['beyond_motor']]
    assert controller_lost == []
    if s['supervised']:
        assert s['runaways'] == 0, s['worst']


# -------------------------------------------------------------------- the plausible start-up plant
@pytest.mark.sim
def test_plausible_start_plant_still_reproduces_the_papers_s1_spring_row():
    # docs/PLANT.md "Is the stall credible?": mu_Ls 0.8 and the spring mechanism's 0.12 N*m keep the
    # calibration's acceptance ([0.8 x min, 1.2 x max] of the five hardware runs) on the row they change.
    # Measured (the paper's configuration, s = 1, 40 s, 5 starts, mrad): spring on e_max 6.71
    # (6.48-7.03), mu_e 0.769 (0.742-0.792), sigma_e 0.831 (0.788-0.857); spring off (not run here)
    # e_max 5.70 (5.21-5.96), mu_e 0.399 (0.395-0.401), sigma_e 0.451 (0.428-0.455)
    from rfpt_controller.indices import paper_summary
    from rfpt_sim.family import run_family
    from rfpt_sim.params import PLAUSIBLE_START_PLANT

    ctrl = CONTROLLER_PARAMS.validate({'steps': 1}, base=CONTROLLER_PARAMS.paper_values())
    plant = PLANT_PARAMS.validate(dict(PLAUSIBLE_START_PLANT, spring_enabled=True))
    fam = run_family(ExperimentConfig(controller=ctrl, plant=plant))
    paper = paper_summary(True, 1)
    for name in ('e_max', 'mu_e', 'sigma_e'):
        lo, hi = 0.8 * paper[name]['min'], 1.2 * paper[name]['max']
        assert lo <= fam.median(name) <= hi, (name, fam.describe(name), (lo, hi))
