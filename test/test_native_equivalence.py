"""The native core (librfpt_native.so) against the Python reference: same inputs, same outputs.

The controller and plant vectors (test/vectors/native_vectors.*, from recorded closed-loop runs with
faults written in, replayed open loop; rfpt_tools/native_vectors.py) are stepped by both engines;
every output and internal agrees to 1e-9 relative, step by step (on this machine they are identical
to the last bit: the core keeps the reference's operation order and is built with
-ffp-contract=off). Also: the generated headers are current, the C validator gives the spec's
verdicts, the binding refuses what the reference refuses, and a whole closed-loop run gives the same
digits with either engine.
"""
import math
import os
import random
import subprocess
import sys

import pytest

from helpers import apply_vector_event
from rfpt_common.paramspec import ParamError
from rfpt_controller.controller import RfptController
from rfpt_controller.native import NativeRfptController, make_controller
from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_sim.native import NativeGearMotorPlant, make_plant
from rfpt_sim.params import PLANT_PARAMS
from rfpt_sim.plant import GearMotorPlant
from rfpt_tools import native_headers, native_vectors

pytestmark = pytest.mark.unit

RTOL = 1e-9
VECTORS = native_vectors.load()
#: Counters and codes compared exactly, every step.
CTRL_EXACT = ('k', 'iterations', 'status', 'reject_reason', 'bad_samples', 'reanchors', 'gaps_filled',
              'model_fallbacks', 'enabled')


def close(a: float, b: float) -> bool:
    """a and b agree to RTOL relative (NaN agrees with NaN)."""
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True
    return abs(a - b) <= RTOL * max(abs(a), abs(b))


class Tally:
    """Worst relative difference and bit-identical steps over a run, for the failure message."""

    def __init__(self):
        self.steps = self.identical = 0
        self.worst = (0.0, None)

    def compare(self, k: int, label: str, a, b) -> None:
        assert close(a, b), f'step {k}: {label}: reference {a!r}, native {b!r}'
        if a != b and not (math.isnan(a) and math.isnan(b)):
            rel = abs(a - b) / max(abs(a), abs(b))
            if rel > self.worst[0]:
                self.worst = (rel, f'{label} at step {k}')

    def step_done(self, same: bool) -> None:
        self.steps += 1
        self.identical += same


def test_generated_headers_are_current():
    assert native_headers.main(['--check']) == 0, 'run python -m rfpt_tools.native_headers --write'


@pytest.mark.parametrize('case', VECTORS['controller'], ids=lambda c: c['name'])
def test_controller_vectors(case):
    ref, nat = RfptController(case['controller']), NativeRfptController(case['controller'])
    cols = [case['data'][c] for c in native_vectors.CONTROLLER_COLUMNS]
    events = {step: (kind, arg) for step, kind, arg in case['events']}
    tally, adapting, virtual = Tally(), 0, 0
    kinds_before_reset = []
    for k, row in enumerate(zip(*(c.tolist() for c in cols))):
        if k in events:
            if events[k][0] == 'reset':
                kinds_before_reset += [e.kind for e in ref.supervisor.events]
            apply_vector_event((ref, nat), *events[k])
        a, b = ref.step(*row), nat.step(*row)
        tally.compare(k, 'command', a, b)
        for name in CTRL_EXACT:
            assert getattr(ref, name) == getattr(nat, name), f'step {k}: {name}'
        va, vb = ref.internal_values(), nat.internal_values()
        for label, x, y in zip(ref.internal_labels(), va, vb):
            tally.compare(k, label, x, y)
        assert ref.rls.guard_resets == nat.rls.guard_resets
        tally.step_done(a == b and va == vb)
        adapting += ref.iterations >= 1 and ref.rls.updates > 0
        virtual += ref.iterations > 1
        assert (ref.supervisor.grade, len(ref.supervisor.events)) == \
            (nat.supervisor.grade, len(nat.supervisor.events)), f'step {k}: supervisor'
    assert nat.internal_labels() == ref.internal_labels()
    # the same supervisor events (reasons, times, messages, details) and margins
    assert [e.as_json() for e in nat.supervisor.events] == [e.as_json() for e in ref.supervisor.events]
    assert nat.supervisor.stats() == ref.supervisor.stats()
    assert (nat.rls.dead_zone_skips, nat.rls.projections) == (ref.rls.dead_zone_skips, ref.rls.projections)
    if 'supervised' in case['name']:
        # the project's thresholds on a faulted replay: a degrade, then a latched safe stop
        kinds = kinds_before_reset + [e.kind for e in ref.supervisor.events]
        assert 'degrade' in kinds and 'safe_stop' in kinds, kinds
        print(f"{case['name']}: {tally.steps} steps, {tally.identical} bit-identical, worst difference {tally.worst}")
        return
    # the vector exercised what it is for: adaptation throughout, the faults refused or absorbed
    assert not ref.supervisor.events
    assert adapting >= case['steps'] - 1000, adapting
    if ref.params['steps'] > 1:
        assert virtual >= case['steps'] - 2500, virtual
    if ref.params['rls_projection'] != 'none':
        assert ref.rls.dead_zone_skips > 100 and ref.rls.projections > 10
    if case['steps'] >= 10_000:
        assert case['steps'] >= 10_000 and ref.bad_samples >= 4 and ref.reanchors >= 2 and ref.gaps_filled > 100
        if ref.params['model_signal'] == 'edge_velocity':
            assert ref.model_fallbacks >= 50
    print(f"{case['name']}: {tally.steps} steps, {tally.identical} bit-identical, worst difference {tally.worst}")


def _plant_state(p) -> tuple:
    return (p.q_rad, p.omega_rad_s, p.q_out_rad, p.omega_out_rad_s, p.applied_pwm, p.voltage_v, p.current_a,
            p.measured_position_rad(), p.edge_velocity_rad_s(), p.edge_age_s(), p.t_s, p.last_edge_time_s)


PLANT_LABELS = ('q_rad', 'omega_rad_s', 'q_out_rad', 'omega_out_rad_s', 'applied_pwm', 'voltage_v', 'current_a',
                'measured_position_rad', 'edge_velocity_rad_s', 'edge_age_s', 't_s', 'last_edge_time_s')


def _compare_plants(k: int, ref, nat, tally: Tally) -> None:
    sa, sb = _plant_state(ref), _plant_state(nat)
    for label, x, y in zip(PLANT_LABELS, sa, sb):
        tally.compare(k, label, x, y)
    assert (ref.encoder_counts(), ref.stuck, ref.steps, ref.last_edge_direction) == \
        (nat.encoder_counts(), nat.stuck, nat.steps, nat.last_edge_direction), f'step {k}'
    assert [e[0] for e in ref.last_edges()] == [e[0] for e in nat.last_edges()], f'step {k}'
    tally.step_done(sa == sb)


@pytest.mark.parametrize('case', VECTORS['plant'], ids=lambda c: c['name'])
def test_plant_vectors(case):
    ref, nat = GearMotorPlant(case['plant']), NativeGearMotorPlant(case['plant'])
    tally = Tally()
    for k, pwm in enumerate(case['data']['pwm'].tolist()):
        ref.step(pwm)
        nat.step(pwm)
        _compare_plants(k, ref, nat, tally)
    assert tally.steps >= 10_000 and nat.pending_overflows == 0
    print(f"{case['name']}: {tally.steps} steps, {tally.identical} bit-identical, worst difference {tally.worst}")


def test_plant_switching_reset_retune_and_hidden_state():
    """What the emulator and the fit use beyond step(): step_switching, reset(q0, ω0), set_params,
    the output side placed in the play, apply_pwm of odd values."""
    params = {'spring_enabled': True, 'command_latency_jitter_s': 2e-4, 'command_latency_seed': 3}
    ref, nat = GearMotorPlant(params), NativeGearMotorPlant(params)
    rng, tally = random.Random(7), Tally()
    for k in range(6000):
        pwm = 180.0 * math.sin(k * 0.004) + rng.uniform(-60.0, 60.0)
        if k % 7 == 0:
            f = rng.uniform(-0.2, 1.2)
            ref.step_switching(pwm, -0.5 * pwm, f)
            nat.step_switching(pwm, -0.5 * pwm, f)
        else:
            ref.step(pwm)
            nat.step(pwm)
        if k == 2000:
            for p in (ref, nat):
                p.set_params({'command_latency_s': 7e-4, 'inertia_kg_m2': 0.03, 'spring_enabled': False})
        if k == 4000:
            for p in (ref, nat):
                p.reset(1.25, -0.4)
                p.q_out_rad = p.q_rad + 0.02
                p.omega_out_rad_s = p.omega_rad_s - 0.1
        _compare_plants(k, ref, nat, tally)
    for pwm in (math.nan, math.inf, -0.4, 0.5, -0.5, 254.5, -300.0, 1e9):
        assert ref.apply_pwm(pwm) == nat.apply_pwm(pwm) and math.copysign(1, ref.apply_pwm(pwm)) == \
            math.copysign(1, nat.apply_pwm(pwm)), pwm


def test_simulate_segment_fast_path_matches_the_loop():
    from rfpt_sim.fit_plant import simulate_segment
    import numpy as np

    pwm = np.array([120.0 * math.sin(k * 0.01) for k in range(2500)])
    hidden = {'q_out_rad': 0.01, 'omega_out_rad_s': -0.05}
    q_ref, h_ref = simulate_segment(GearMotorPlant({'spring_enabled': True}), 2.0, 0.3, pwm, hidden)
    q_nat, h_nat = simulate_segment(NativeGearMotorPlant({'spring_enabled': True}), 2.0, 0.3, pwm, hidden)
    assert np.array_equal(q_ref, q_nat) and h_ref == h_nat


def _edge_values(spec):
    """Values around a parameter's limits, each with the reference's verdict (None: not representable)."""
    vals = [spec.default]
    if spec.type is float:
        vals += [math.nan, math.inf]
    if spec.choices is not None:
        vals += list(spec.choices) + ([7.5] if spec.type is float else [])
    for lim in (spec.min, spec.max):
        if lim is not None and spec.choices is None:
            step = 1 if spec.type is int else max(abs(lim), 1.0) * 1e-12
            vals += [lim - step, lim, lim + step]
    return vals


def _c_verdict(lib, fn: str, table, values: dict) -> int:
    from rfpt_common import native
    from rfpt_common.cparams import to_c_value
    import ctypes

    struct = native.param_struct(lib, table, fn.replace('_validate', '_param_specs'))()
    for s in table.specs:
        v = values[s.name]
        setattr(struct, s.name, to_c_value(s, v) if not (s.type is float and isinstance(v, float)) else v)
    err = native.ParamErrorStruct()
    return getattr(lib, fn)(ctypes.byref(struct), ctypes.byref(err))


@pytest.mark.parametrize('table, fn', [(CONTROLLER_PARAMS, 'rfpt_ctrl_validate'), (PLANT_PARAMS, 'rfpt_plant_validate')],
                         ids=['controller', 'plant'])
def test_the_core_validates_as_the_spec(table, fn):
    from rfpt_common import native

    lib = native.load()
    checked = 0
    for spec in table.specs:
        for v in _edge_values(spec):
            if spec.type is int and isinstance(v, float) and not v.is_integer():
                continue
            values = dict(table.defaults(), **{spec.name: int(v) if spec.type is int else v})
            try:
                table.validate(values)
                ok = True
            except ParamError:
                ok = False
            assert (_c_verdict(lib, fn, table, values) == 0) == ok, (spec.name, v)
            checked += 1
    assert checked > 3 * len(table.specs)


@pytest.mark.parametrize('table, fn, values', [
    (CONTROLLER_PARAMS, 'rfpt_ctrl_validate', {'deformation_start_step': 100, 'multistep_start_step': 99}),
    (CONTROLLER_PARAMS, 'rfpt_ctrl_validate', {'filter_cutoff_hz': 500.0}),
    (PLANT_PARAMS, 'rfpt_plant_validate', {'dead_zone_pwm': 255.0}),
    (PLANT_PARAMS, 'rfpt_plant_validate', {'static_friction_nm': 0.1}),
    (PLANT_PARAMS, 'rfpt_plant_validate', {'output_inertia_kg_m2': 0.0}),
], ids=['schedule', 'nyquist', 'dead_zone', 'friction', 'output_side'])
def test_the_core_applies_the_cross_checks(table, fn, values):
    from rfpt_common import native

    full = dict(table.defaults(), **values)
    with pytest.raises(ParamError):
        table.validate(full)
    assert _c_verdict(native.load(), fn, table, full) == 6   # RFPT_PARAM_CROSS_CHECK


def test_labels_and_internals_for_every_shape():
    for over in ({'steps': 1}, {'steps': 2}, {'steps': 3}, {'steps': 10},
                 {'hammerstein_n': 1, 'hammerstein_na': 0, 'hammerstein_nb': 0},
                 {'hammerstein_n': 4, 'hammerstein_na': 8, 'hammerstein_nb': 8}):
        ref, nat = RfptController(over), NativeRfptController(over)
        assert nat.internal_labels() == ref.internal_labels(), over
        assert nat.internal_values() == ref.internal_values(), over


def test_binding_refuses_what_the_reference_refuses():
    nat = make_controller({'steps': 3})
    with pytest.raises(ParamError, match='hammerstein_n'):
        nat.set_params({'hammerstein_n': 3})
    with pytest.raises(ParamError, match='multistep_start_step'):
        nat.set_params({'multistep_start_step': 10})
    assert nat.params['multistep_start_step'] == 12500
    assert nat.set_params({'hammerstein_n': 2, 'lambda_per_s': 20.0})['lambda_per_s'] == 20.0
    with pytest.raises(ParamError, match='engine'):
        make_controller({}, engine='fortran')
    with pytest.raises(ParamError, match='substeps'):
        make_plant({'substeps': 0})
    assert isinstance(make_plant({}, 'python'), GearMotorPlant)
    nat.step(0.0, float('nan'), 0.0)
    assert nat.status == 'bad_measurement' and nat.reject_reason == 'non-finite or out of range'
    nat.reset(q0_rad=1.0)
    assert nat.k == 0 and nat.reject_reason == '' and nat.rls.trace_p == 100.0 * 11


def test_missing_library_is_one_clear_line(tmp_path):
    env = dict(os.environ, RFPT_NATIVE_LIB=str(tmp_path / 'nope.so'))
    proc = subprocess.run([sys.executable, '-m', 'rfpt_sim.experiment', '--seconds', '0.1'], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"rfpt-experiment: error: native engine: {tmp_path / 'nope.so'} not found; ./scripts/setup.sh builds it "
        "(cmake and a C++ compiler), or use --engine python"]


@pytest.mark.sim
def test_a_closed_loop_run_gives_the_same_digits_with_either_engine():
    """A closed loop amplifies any difference (chaotic at the reversals): equal series prove equal steps."""
    import numpy as np

    from rfpt_sim.experiment import ExperimentConfig, SERIES_COLUMNS, run_experiment

    runs = {}
    for engine in ('native', 'python'):
        cfg = ExperimentConfig(seconds=5.0, engine=engine)
        cfg.controller.update(deformation_start_step=300, multistep_start_step=1000)
        cfg.plant.update(spring_enabled=True, command_latency_s=5e-4, command_latency_jitter_s=2e-4)
        runs[engine] = run_experiment(cfg, keep_series=True)
    for c in SERIES_COLUMNS:
        assert np.array_equal(runs['native']['series'][c], runs['python']['series'][c]), c
    assert runs['native']['e_max'] == runs['python']['e_max']


@pytest.mark.parametrize('faults', [{'motor_reversed': True}, {'encoder_reversed': True}, {'encoder_ab_swapped': True},
                                    {'encoder_dead': True},
                                    {'motor_reversed': True, 'encoder_reversed': True, 'encoder_ab_swapped': True}],
                         ids=['motor', 'encoder', 'ab', 'dead', 'all'])
def test_wiring_faults_give_the_same_encoder_in_both_plants(faults):
    # the bench's wiring faults (docs/BENCH.md): what the board reads, bit for bit, over 3 s of a sine
    p = dict(PLANT_PARAMS.defaults(), spring_enabled=True, **faults)
    ref, nat = GearMotorPlant(p), NativeGearMotorPlant(p)
    for k in range(3000):
        u = 200.0 * math.sin(k * 0.003)
        ref.step(u)
        nat.step(u)
        got = [(x.measured_position_rad(), x.encoder_counts(), x.edge_velocity_rad_s(), x.edge_age_s(),
                tuple(x.last_edges())) for x in (ref, nat)]
        assert got[0] == got[1], (k, got)


@pytest.mark.parametrize('backlash_rad', [0.0, 0.02], ids=['rigid', 'backlash'])
def test_spring_mechanism_friction_is_the_same_in_both_plants(backlash_rad):
    # spring_friction_nm (the plausible start plant of docs/PLANT.md) on the rigid and the two-mass gear
    from rfpt_sim.params import PLAUSIBLE_START_PLANT

    p = dict(PLANT_PARAMS.defaults(), spring_enabled=True, backlash_rad=backlash_rad, **PLAUSIBLE_START_PLANT)
    ref, nat = GearMotorPlant(p), NativeGearMotorPlant(p)
    for k in range(4000):
        u = 230.0 * math.sin(k * 0.004)
        ref.step(u)
        nat.step(u)
        assert (ref.q_rad, ref.omega_rad_s) == (nat.q_rad, nat.omega_rad_s), k
    assert ref.breakaway_margin_nm(1) == nat.breakaway_margin_nm(1)
