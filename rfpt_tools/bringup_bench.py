"""The benches ``rfpt-bringup`` drives: the simulated plant, and a board over the serial link (no rclpy).

Both run a phase the same way (:meth:`SimBench.run`, :meth:`SerialBench.run`): a driver fed one
encoder count per tick (rfpt_tools/bringup_phases.py, rfpt_tools/wiring.py) under a
:class:`~rfpt_tools.bringup_phases.PhaseGuard`, and a :class:`Recording` of what happened (the
count and the PWM applied during the interval that ended at each sample: the columns
``rfpt-fit-plant`` reads from ``/joint_states``). Whatever ends a phase (done, a stop of the guard, a
board trip, an exception, Ctrl-C), the bench is left at PWM 0.

Over the serial link each phase is one session of the link the bridge uses
(:class:`rfpt_bridge.serial_link.SerialLink`) whose LIMITS carry the phase's bounds to the board's
own trips (docs/PROTOCOL.md §7.1): PWM_SATURATED at one above the ceiling within 5 ms, TRAVEL_LIMIT
at the phase's window, and the board's watchdog (PWM 0 without commands) for a host that dies.
:meth:`SerialBench.link_check` is the link phase: versions, limits in force, telemetry period and
command lag.
"""
from __future__ import annotations

import math
import statistics
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping, Optional

from rfpt_tools.bringup_phases import PhaseGuard, PhaseLimits

__all__ = ['Recording', 'PhaseStopped', 'SimBench', 'SerialBench']


@dataclass
class Recording:
    """One phase as sampled: ``counts[k]`` and ``applied_pwm[k]`` (the PWM of the interval ending at k)."""

    name: str
    dt_s: float
    counts: list = field(default_factory=list)
    applied_pwm: list = field(default_factory=list)
    stop: str = ''
    fault: str = ''

    def add(self, counts: int, pwm: float) -> None:
        """One sample."""
        self.counts.append(int(counts))
        self.applied_pwm.append(float(pwm))

    @property
    def seconds(self) -> float:
        """Bench time of the phase [s]."""
        return len(self.counts) * self.dt_s


class PhaseStopped(RuntimeError):
    """A phase was ended by its guard or a board trip (the reason in the message)."""


class SimBench:
    """The simulated plant (:func:`rfpt_sim.native.make_plant`), one plant step per tick.

    Parameters
    ----------
    plant_params : mapping
        The plant (the hidden one, for a test).
    engine : str
        ``'native'`` or ``'python'``.
    tick_hook : callable, optional
        ``f(phase_name, tick)`` each tick (a test raises KeyboardInterrupt from it).
    """

    kind = 'sim'

    def __init__(self, plant_params: Mapping[str, object], engine: str = 'native',
                 tick_hook: Optional[Callable[[str, int], None]] = None):
        from rfpt_sim.native import make_plant

        self.plant = make_plant(dict(plant_params), engine)
        p = self.plant.params
        self.dt_s = p['dt_s']
        self.rad_per_count = 2.0 * math.pi / p['encoder_counts_per_rev']
        self.q0_rad = p['initial_position_rad']
        self.counts = self.plant.encoder_counts()
        self.last_pwm = 0.0
        self.tick_hook = tick_hook
        self.recorded: list = []   # every phase's Recording, in order

    def run(self, name: str, driver, limits: PhaseLimits) -> Recording:
        """Drive ``driver`` under ``limits`` until it is done or stopped; the bench ends at PWM 0."""
        rec = Recording(name, self.dt_s)
        self.recorded.append(rec)
        guard = PhaseGuard(limits, self.counts, self.rad_per_count, self.dt_s)
        plant, pwm = self.plant, 0.0
        try:
            while not driver.done:
                plant.step(pwm)
                self.last_pwm = plant.applied_pwm
                self.counts = plant.encoder_counts()
                rec.add(self.counts, plant.applied_pwm)
                if self.tick_hook is not None:
                    self.tick_hook(name, guard.k)
                if guard.update(self.counts):
                    rec.stop = guard.stop
                    break
                pwm = guard.clip(driver.update(self.counts))
        finally:
            plant.step(0.0)   # PWM 0 whatever ended the phase
            self.last_pwm = plant.applied_pwm
            self.counts = plant.encoder_counts()
        return rec

    def close(self) -> None:
        """Nothing held."""


class SerialBench:
    """A board (real, or the emulated one) over the serial link, one session per phase.

    Parameters
    ----------
    bridge_values : mapping
        :data:`rfpt_bridge.bridge_params.BRIDGE_PARAMS` values (``port``, ``counts_per_rev``,
        ``initial_position_rad`` ...); each phase's ``board_*`` limits replace those given.
    on_event : callable, optional
        ``f(text, level)`` for the link's events.
    """

    kind = 'serial'

    def __init__(self, bridge_values: Mapping[str, object], on_event=None):
        from rfpt_bridge.bridge_params import BRIDGE_PARAMS

        self.base = BRIDGE_PARAMS.validate(dict(bridge_values))
        self.dt_s = 1e-3
        self.rad_per_count = 2.0 * math.pi / self.base['counts_per_rev']
        self.q0_rad = self.base['initial_position_rad']
        self.counts = None       # known after the first session
        self.last_pwm = 0.0
        self.on_event = on_event
        self.link_info: dict = {}
        self.recorded: list = []   # every phase's Recording, in order

    def _values(self, limits: Optional[PhaseLimits]) -> dict:
        """The session's parameters: the phase's bounds as the board's trip limits."""
        from rfpt_bridge.bridge_params import BRIDGE_PARAMS

        v = dict(self.base)
        if limits is not None:
            ceil = int(math.floor(limits.pwm_ceiling))
            v.update(pwm_limit=ceil, board_saturation_pwm=min(ceil + 1, 255), board_saturation_time_s=0.005)
            if self.counts is not None:
                q = self.q0_rad + self.counts * self.rad_per_count
                v.update(board_travel_limit=True, board_travel_min_rad=q - limits.travel_rad - 2 * self.rad_per_count,
                         board_travel_max_rad=q + limits.travel_rad + 2 * self.rad_per_count)
        return BRIDGE_PARAMS.validate(v)

    def _open(self, limits, on_tlm, on_fault, timeout_s: float = 5.0):
        from rfpt_bridge.serial_link import SerialLink

        link = SerialLink(self._values(limits), on_tlm, self.on_event, on_board_fault=on_fault)
        link.start()
        end = time.monotonic() + timeout_s
        while not link.session_ready:
            if time.monotonic() > end:
                link.stop(disarm=True)
                raise RuntimeError(f"no session with {self.base['port']} within {timeout_s:g} s (is the board "
                                   'connected and flashed with the rfpt firmware?)')
            time.sleep(0.005)
        return link

    def run(self, name: str, driver, limits: PhaseLimits) -> Recording:
        """Drive ``driver`` under ``limits`` in one armed session; DISARM (PWM 0) at the end, whatever happened."""
        from rfpt_bridge import protocol

        rec = Recording(name, self.dt_s)
        self.recorded.append(rec)
        state = {'guard': None}
        finished = threading.Event()

        def on_tlm(tlm, _stamp_ns, _arrival_ns):
            if finished.is_set() or tlm.state != protocol.McuState.ARMED:
                return
            self._tick(tlm, rec, state, limits, driver, link, finished)

        def on_fault(bits, _tlm, _stamp_ns):
            rec.fault = '|'.join(protocol.Fault(b).name for b in protocol.Fault if bits & b)
            finished.set()

        link = self._open(limits, on_tlm, on_fault)
        try:
            reason = link.arm(2.0)
            if reason:
                raise RuntimeError(f'{name}: the board would not ARM: {reason}')
            if not finished.wait(limits.time_s + 5.0):
                rec.stop = rec.stop or f'no end within {limits.time_s + 5.0:g} s of wall-clock time'
        finally:
            finished.set()
            link.stop(disarm=True)
            self.last_pwm = 0.0
        return rec

    def _tick(self, tlm, rec: Recording, state: dict, limits, driver, link, finished) -> None:
        """One telemetry frame of an armed phase: record, guard, the driver's next PWM."""
        if state['guard'] is None:
            state['guard'] = PhaseGuard(limits, tlm.encoder_counts, self.rad_per_count, self.dt_s)
        guard = state['guard']
        self.counts = tlm.encoder_counts
        self.last_pwm = float(tlm.pwm_applied)
        rec.add(tlm.encoder_counts, tlm.pwm_applied)
        if guard.update(tlm.encoder_counts):
            rec.stop = guard.stop
            link.send_cmd(0, tlm.seq, tlm.session)
            finished.set()
            return
        pwm = guard.clip(driver.update(tlm.encoder_counts))
        link.send_cmd(int(round(pwm)), tlm.seq, tlm.session)
        if driver.done:
            finished.set()

    def link_check(self, limits: PhaseLimits, seconds: float = 0.5) -> dict:
        """The link phase: a session, the board's versions and limits, then ``seconds`` armed at PWM 0
        answering every frame; returns the measurements (:func:`rfpt_tools.bringup.link_verdict` judges)."""
        from rfpt_bridge import framing, protocol

        arrivals, counts = [], []
        done = threading.Event()

        def on_tlm(tlm, _stamp_ns, arrival_ns):
            if done.is_set():
                return
            counts.append(tlm.encoder_counts)
            if tlm.state == protocol.McuState.ARMED:
                arrivals.append(arrival_ns)
                link.send_cmd(0, tlm.seq, tlm.session)
                if len(arrivals) * self.dt_s >= seconds:
                    done.set()

        link = self._open(limits, on_tlm, None)
        try:
            ack, version = link.hello_ack, link._host.version
            reason = link.arm(2.0)
            if reason:
                raise RuntimeError(f'the board would not ARM: {reason}')
            done.wait(seconds + 5.0)
        finally:
            done.set()
            link.stop(disarm=True)
        if counts:
            self.counts = counts[-1]
        gaps_ms = [(b - a) * 1e-6 for a, b in zip(arrivals, arrivals[1:])]
        lags = dict(link.lag_hist)
        late = sum(n for k, n in lags.items() if k > 1)
        self.link_info = {
            'port': self.base['port'], 'protocol_version': version, 'host_protocol_version': framing.PROTOCOL_VERSION,
            'firmware_version': f'{ack.fw_version >> 8}.{ack.fw_version & 0xFF}', 'watchdog_ms': ack.watchdog_ms,
            'tick_period_us': ack.tick_period_us, 'pwm_max': ack.pwm_max, 'board_limits': link.limits_text(),
            'limits_in_force': link.limits is not None, 'frames': len(arrivals),
            'period_mean_ms': statistics.fmean(gaps_ms) if gaps_ms else math.nan,
            'period_max_ms': max(gaps_ms) if gaps_ms else math.nan,
            'cmd_lag_ticks': {str(k): n for k, n in sorted(lags.items())},
            'cmds_late_fraction': late / max(sum(lags.values()), 1)}
        return self.link_info

    def close(self) -> None:
        """Nothing held between phases (each phase closes its session)."""
