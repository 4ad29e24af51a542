"""The board's own trips (docs/PROTOCOL.md §7.1) seen from the host and through the emulator: the bridge's
``board_*`` parameters as LIMITS, the host's check against the firmware's own verdict, each trip on the
emulated board (firmware core behind its HAL, real pseudo-terminal) at the tick its rule says, latched
whatever the host commands, and a board trip as the link and the bridge report it. No ROS.
"""
from __future__ import annotations

import math
import random

import pytest

from helpers import LinkRig, drive_board, wait_for  # noqa: E402

from rfpt_bridge import fw_core, protocol
from rfpt_bridge.board_limits import (EXIT_BOARD_FAULT, board_fault_events, first_board_fault, limits_from_params,
                                      limits_status)
from rfpt_bridge.bridge_params import BRIDGE_PARAMS
from rfpt_common.facts import ENCODER_COUNTS_PER_REV, TRAJECTORY_AMPLITUDE_RAD
from rfpt_common.paramspec import ParamError

pytestmark = pytest.mark.unit
needs_fw = pytest.mark.skipif(not fw_core.default_library_path().is_file(),
                              reason='librfpt_fw.so not built (./scripts/build-firmware-host.sh)')
CPR = ENCODER_COUNTS_PER_REV
FAULT = int(protocol.McuState.FAULT)


# ---------------------------------------------------------------------- the limits of a session
def test_bridge_defaults_become_limits_the_board_accepts():
    fields = limits_from_params(BRIDGE_PARAMS.defaults())
    # travel window: the trajectory's range ±A about 0 and a revolution, counted from q0 = A
    a = TRAJECTORY_AMPLITUDE_RAD
    lo = math.ceil((-(a + 2 * math.pi) - a) * CPR / (2 * math.pi) - 1e-9)
    hi = math.floor((a + 2 * math.pi - a) * CPR / (2 * math.pi) + 1e-9)
    assert fields == {'sat_pwm': 255, 'sat_time_ms': 1000, 'max_speed_cps': math.ceil(20.0 * CPR / (2 * math.pi)),
                      'travel_min_counts': lo, 'travel_max_counts': hi, 'flags': int(protocol.LimitsFlag.TRAVEL)}
    assert (lo, hi) == (-5 * CPR, CPR)
    assert limits_status(fields) is protocol.LimitsStatus.ACCEPTED
    off = limits_from_params(BRIDGE_PARAMS.validate({'board_travel_limit': False}))
    assert off['flags'] == 0 and off['travel_min_counts'] == off['travel_max_counts'] == 0


@pytest.mark.parametrize('values,name', [
    ({'board_travel_min_rad': 1.0, 'board_travel_max_rad': 0.5}, 'board_travel_max_rad'),
    ({'board_travel_min_rad': 13.0, 'board_travel_max_rad': 20.0}, 'board_travel_min_rad'),   # q0 = 4π outside
    ({'board_travel_min_rad': 12.5663, 'board_travel_max_rad': 12.5664}, 'board_travel_max_rad'),  # < 2 counts
    ({'board_max_speed_rad_s': 1e5, 'counts_per_rev': 1_000_000}, 'board_max_speed_rad_s'),
])
def test_limits_the_board_would_refuse_are_refused_on_the_host_by_name(values, name):
    with pytest.raises(ParamError) as err:
        BRIDGE_PARAMS.validate(values)
    assert err.value.name == name, str(err.value)


def _limits_ack(fw, host, fields):
    fw.feed_rx(host.limits(**fields))
    fw.tick(0)
    acks = [f for f in protocol.FrameDecoder(protocol.Direction.TO_HOST).feed(fw.take_tx())
            if isinstance(f, protocol.LimitsAck)]
    assert len(acks) == 1
    return acks[0]


@needs_fw
def test_the_hosts_check_is_the_boards_verdict():
    """Seeded fields around every boundary: :func:`limits_status` gives the status the firmware answers,
    and the board keeps the limits in force when it refuses."""
    rng = random.Random(7)
    picks = {'sat_pwm': (0, 1, 254, 255, 256, 0xFFFF), 'sat_time_ms': (0, 1, 1000, 0xFFFF),
             'max_speed_cps': (0, 1, 26688, (1 << 31) - 1, 1 << 31, 0xFFFFFFFF),
             'travel_min_counts': (-(1 << 31), -41920, 0, 1, 8384), 'travel_max_counts': (-1, 0, 1, 8384, (1 << 31) - 1),
             'flags': (0, 1, 2, 3, 0xFF)}
    seen = set()
    with fw_core.FirmwareCore() as fw:
        host = protocol.HostSession(0x5151)
        fw.feed_rx(host.hello(1))
        fw.tick(0)
        fw.take_tx()
        in_force = fw.limits()
        for _ in range(400):
            fields = {k: rng.choice(v) for k, v in picks.items()}
            ack = _limits_ack(fw, host, fields)
            want = limits_status(fields)
            assert ack.limits_status is want, fields
            if want is protocol.LimitsStatus.ACCEPTED:
                in_force = fields
            assert ack.limits() == in_force == fw.limits()
            seen.add(want)
    assert seen == set(protocol.LimitsStatus) - {protocol.LimitsStatus.ARMED}


# ---------------------------------------------------------------------- each trip on the emulated board
def _drive(pwm, limits, n=400, plant=None):
    board = {}
    tlms, _, _ = drive_board([400] * n, [pwm] * n, plant_params=plant or {}, limits=limits, board=board)
    assert board['limits_ack'].limits_status is protocol.LimitsStatus.ACCEPTED
    first = next((i for i, t in enumerate(tlms) if t.state == FAULT), None)
    return tlms, first, board['summary']


def _loose(**fields):
    out = {'sat_pwm': 255, 'sat_time_ms': 60000, 'max_speed_cps': 1_000_000, 'travel_min_counts': 0,
           'travel_max_counts': 0, 'flags': 0}
    out.update(fields)
    return out


def _latched(tlms, first, name, summary):
    """After the trip: FAULT with that bit, PWM 0 while the host goes on commanding; one trip recorded."""
    bit = int(protocol.Fault[name])
    assert all(t.state == FAULT and t.fault_bits & bit and t.pwm_applied == 0 for t in tlms[first + 1:])
    (trip,) = summary['trips']
    assert trip['faults'] == name and trip['t_us'] == tlms[first].t_us and trip['pwm_cut'] != 0
    assert summary['fw_pwm'] == 0 and summary['fw_state'] == 'FAULT'


@needs_fw
def test_pwm_saturated_trips_at_its_time_and_not_below_its_pwm():
    # a CMD 0.4 ms into each interval: the stretch starts 0.6 ms before the first saturated TLM; the trip
    # is the first tick >= sat_time after it
    tlms, first, summary = _drive(200, _loose(sat_pwm=200, sat_time_ms=50), plant={'spring_enabled': True})
    start = next(i for i, t in enumerate(tlms) if t.pwm_applied != 0)
    assert tlms[first].t_us - tlms[start].t_us == 50_000   # 49.4 ms of saturation: the tick after 50 ms
    assert tlms[first].fault_bits & protocol.Fault.PWM_SATURATED
    _latched(tlms, first, 'PWM_SATURATED', summary)
    below, none, summary = _drive(199, _loose(sat_pwm=200, sat_time_ms=50), plant={'spring_enabled': True})
    assert none is None and summary['trips'] == [] and below[-1].pwm_applied == 199


@needs_fw
def test_overspeed_trips_on_the_third_tick_in_a_row_above_the_limit():
    max_cps = 3000  # 2.2 rad/s: the free motor passes it within tens of ms at PWM 255
    tlms, first, summary = _drive(255, _loose(max_speed_cps=max_cps))
    dn = [b.encoder_counts - a.encoder_counts for a, b in zip(tlms, tlms[1:])]
    over = [d * 1_000_000 > max_cps * 1000 for d in dn]   # |Δn|/Δt > v_max, Δt 1 ms, all positive here
    k = next(i for i in range(2, len(over)) if over[i - 2] and over[i - 1] and over[i])
    assert first == k + 1            # dn[k] is the step into TLM k + 1
    _latched(tlms, first, 'OVERSPEED', summary)


@needs_fw
@pytest.mark.parametrize('plant,pwm', [({}, 255), ({'motor_reversed': True}, 255), ({}, -255),
                                       ({'encoder_reversed': True}, 255)])
def test_travel_limit_trips_at_the_first_count_outside_either_way(plant, pwm):
    tlms, first, summary = _drive(pwm, _loose(travel_min_counts=-300, travel_max_counts=200, flags=1), plant=plant)
    outside = next(i for i, t in enumerate(tlms) if not -300 <= t.encoder_counts <= 200)
    assert first == outside
    _latched(tlms, first, 'TRAVEL_LIMIT', summary)


@needs_fw
def test_the_board_defaults_hold_without_a_limits_frame():
    """A board that got no LIMITS (the bridge before version 4) uses its own: |PWM| 255 for 2 s."""
    board = {}
    tlms, _, _ = drive_board([400] * 2100, [255] * 2100, plant_params={'spring_enabled': True}, board=board)
    first = next(i for i, t in enumerate(tlms) if t.state == FAULT)
    assert tlms[first].t_us - tlms[0].t_us == 2_000_000
    trip = board['summary']['trips'][0]
    assert trip['faults'] == 'PWM_SATURATED'
    # the emulator's own measure: at 255 from the CMD's arrival 0.6 ms before that frame's tick
    assert trip['saturated_us'] == 2_000_600 and trip['pwm_cut'] == 255


# ---------------------------------------------------------------------- the host's view of a trip
@needs_fw
def test_the_link_sets_the_limits_and_reports_a_trip_once(tmp_path):
    """The session's LIMITS (from board_* parameters) are in force on the board; a saturated host trips
    PWM_SATURATED after board_saturation_time_s of board time; the link reports it once, as an event."""
    params = {'board_saturation_time_s': 0.05, 'board_travel_limit': False}
    with LinkRig(tmp_path, **params) as rig:
        wait_for(lambda: rig.link.session_ready, 15.0, 'a session')
        assert rig.link.limits == limits_from_params(rig.link.v) == rig.emu.fw.limits()
        assert rig.link.counters['limits_sent'] >= 1 and rig.link.counters['limits_refused'] == 0
        rig.answer_pwm = 255
        assert rig.link.arm(2.0) == ''
        wait_for(lambda: rig.board_faults, 15.0, 'the board trip')
        n = len(rig.tlms)
        wait_for(lambda: len(rig.tlms) >= n + 20, 15.0, 'telemetry after the trip')   # still commanding 255
        rig.answer_pwm = None
        trips, seen = list(rig.emu.trips), list(rig.tlms)
    (bits, tlm, stamp), = rig.board_faults
    # a host stall > 100 ms can trip the watchdog first on a loaded machine: either latches PWM 0
    assert bits in (protocol.Fault.PWM_SATURATED, protocol.Fault.WATCHDOG), bits
    # the trip's frame echoes the interval before it (saturated); every later one PWM 0
    assert trips and trips[0]['t_us'] == tlm.t_us and tlm.state == FAULT
    later = [t for t, _, _ in seen if t.t_us > tlm.t_us]
    assert later and all(t.pwm_applied == 0 and t.state == FAULT for t in later)
    (ev,) = board_fault_events(bits, stamp * 1e-9, tlm, rig.link.limits, 2 * math.pi / CPR, 0.0)
    assert ev.kind == 'board_fault' and ev.action == 'pwm_zero_latched' and ev.reason == trips[0]['faults'].lower()
    if bits == protocol.Fault.PWM_SATURATED:
        assert '|PWM| >= 255 for 0.05 s' in ev.message and 'latched until ARM' in ev.message
    summary = {'board_faults': [ev.as_json()]}
    assert first_board_fault(summary)['fault'] == trips[0]['faults'] and first_board_fault({}) is None
    assert EXIT_BOARD_FAULT == 3


@needs_fw
def test_a_silenced_host_leaves_the_board_to_trip_by_itself_within_the_watchdog_time(tmp_path):
    """The host stops answering while the PWM is saturated: the board cuts the output and latches FAULT on
    its own clock one watchdog time (100 ms) after the host's last bytes, and stays there."""
    with LinkRig(tmp_path, plant_params={'spring_enabled': True, 'motor_reversed': True},
                 board_travel_limit=False) as rig:
        wait_for(lambda: rig.link.session_ready, 15.0, 'a session')
        rig.answer_pwm = 255
        assert rig.link.arm(2.0) == ''
        wait_for(lambda: sum(t.pwm_applied == 255 for t, _, _ in rig.tlms[-30:]) >= 20 or rig.emu.trips, 15.0,
                 'saturated output')
        rig.answer_pwm = None   # the host goes silent
        wait_for(lambda: rig.emu.trips, 5.0, 'the board trip')
        trip = rig.emu.trips[0]
    assert trip['faults'] == 'WATCHDOG' and trip['pwm_cut'] == 255
    # the watchdog's rule on the board clock: the first tick >= 100 ms after the last accepted CMD
    assert 100_000 <= trip['since_host_bytes_us'] < 101_000


def test_rfpt_run_names_a_board_fault_and_exits_3(capsys):
    """``rfpt-run``'s verdict on a run the board stopped: exit 3 and the board's line on stderr; indices
    not scored when the stop came before the scoring window."""
    from rfpt_tools.run import _stop_code, format_result

    message = ('board fault PWM_SATURATED at t=1.234 s: |PWM| >= 255 for 1 s; PWM 0 at the board, latched '
               'until ARM (position 15.1 rad)')
    res = {'window_s': [3.125, 5.0], 'mode': 'realtime', 'steps': 3, 'spring': False, 'samples': 0,
           'e_max': None, 'mu_e': None, 'sigma_e': None, 'steps_run': 1484, 'wall_s': 9.5, 'realtime_factor': 0.5,
           'plant': 'emulator', 'board_fault': {'fault': 'PWM_SATURATED', 'message': message}}
    text = format_result(res)
    assert 'not scored (the run stopped before the window)' in text and f'board fault: {message}' in text
    assert _stop_code(res) == EXIT_BOARD_FAULT
    assert capsys.readouterr().err == f'rfpt-run: error: {message}\n'
    assert _stop_code(dict(res, board_fault=None)) == 0 and capsys.readouterr().err == ''


def test_a_run_whose_samples_end_before_the_window_is_not_scored_and_says_so(capsys):
    """Realtime internals that stop before the scoring window (a starved controller, no board trip):
    rfpt-run reports the run unscored with a warning naming the last sample, instead of a traceback."""
    from types import SimpleNamespace

    from rfpt_sim.experiment import ExperimentConfig
    from rfpt_tools.run import RunOptions, _score

    cfg = ExperimentConfig(seconds=1.5)
    bench = SimpleNamespace(cfg=cfg, opts=RunOptions(mode='realtime', plant='emulator'), n=1500,
                            env={'ROS_DOMAIN_ID': '7'})
    stamps = [10 ** 18 + k * 1_000_000 for k in range(800)]            # 0.0-0.8 s; the window is 0.94-1.5 s
    collector = SimpleNamespace(stamps=stamps, errors=[1e-3] * 800, commands=[0.0] * 800,
                                last_value=lambda _label: None)
    out = _score(bench, collector, [])
    assert (out['e_max'], out['samples']) == (None, 0)
    err = capsys.readouterr().err
    assert 'no controller sample inside the scoring window 0.9375:1.5 s (the last one received at 0.799 s)' in err
