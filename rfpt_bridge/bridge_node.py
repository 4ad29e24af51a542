"""ROS 2 serial bridge (``rfpt-bridge`` / ``ros2 run rfpt_testbench bridge``): Teensy ⇄ ROS topics.

Stands where the simulator node stands in the loop of docs/DESIGN.md §4: it publishes the measurement
and applies the controller's answer, but the plant is the real motor behind the Teensy (or the
emulated board of :mod:`rfpt_bridge.emulator` on a pseudo-terminal). Link protocol:
docs/PROTOCOL.md; bench how-to: docs/BENCH.md.

Topics (relative names, like the simulator's):

- ``joint_states`` (sensor_msgs/JointState, out, best effort depth 1): one per telemetry frame;
  ``name = [joint_name]``, ``position = [initial_position_rad + counts·2π/counts_per_rev]``,
  ``velocity = [edge_velocity·2π/counts_per_rev]`` (the board's encoder-edge velocity, counts/s,
  PROTOCOL §6.1; empty if the TLM lacks the ``EDGE_VELOCITY`` flag, i.e. the board cannot time
  edges: the controller then falls back to another model signal and says so on /diagnostics),
  ``effort = [pwm_applied]`` (the PWM the MCU drove during the interval that ended at the sample).
  ``header.stamp`` is **ROS time on the MCU's tick grid**: ``stamp_ns = t_ros0 + (t_us −
  t_us_first)·1000`` with ``t_us_first`` the first telemetry frame the bridge received, the 2³² µs
  wrap unwrapped, and ``t_ros0`` the node's ROS clock at that frame rounded down to a whole tick.
  So stamps line up with every other ROS stamp of the run (diagnostics, other bags), while their
  differences are MCU time (no host jitter; the controller counts its trajectory time from its
  first sample). Across a reconnect the stamps continue: the MCU clock difference is used if it
  agrees with the host clock within 1 s (same board still running), else the host-clock gap (board
  rebooted). Stamps never go backwards. The MCU time itself is in ``/diagnostics``
  (``mcu_t_us`` of the last frame, ``ros_time_base_ns`` = ``t_ros0``).
- ``rfpt/command`` (sensor_msgs/JointState, in, best effort depth 1): ``effort = [pwm]``,
  ``header.stamp`` = stamp of the joint state it answers. The bridge keeps a map stamp → telemetry
  seq (``stamp_map_size`` entries) and sends ``CMD(pwm, answers_seq)``. Refused and never sent
  (each counted): a command not naming ``joint_name`` (``wrong_joint``); non-finite or missing effort; ``|round(pwm)| > pwm_limit``; a stamp it never
  published (``unmatched``) or of an earlier session; an answer to telemetry older than
  ``command_stale_s`` (``stale``); an answer not newer than the last one sent (``superseded``);
  link down or telemetry stale. A refused command leaves the MCU holding its previous PWM; the MCU
  watchdog (100 ms without a CMD → PWM 0, FAULT latched) covers a controller that keeps failing.
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): link and MCU state, counters, latency.

Lifecycle (managed node, ``rclpy.lifecycle``; ``~/change_state``, ``~/get_state``, as ros2_control
hardware and most drivers): **configure** opens the port (reader thread: handshake, telemetry,
joint states; the board DISARMED), **activate** ARMs the board and waits up to ``arm_timeout_s`` for
telemetry showing ARMED (else the transition fails and the node stays inactive), **deactivate**
DISARMs, **cleanup** and **shutdown** DISARM and close the port, and the **error** transition
(an exception in any transition) DISARMs and closes the port. At start the node configures itself
(``configure_on_start``, default) or waits unconfigured for a manager (``rfpt-run --plant
serial|emulator`` drives configure → activate → deactivate); ``arm_on_start`` configures and
activates at start, the ARM going out right before the first valid command.

Services: ``~/arm`` (std_srvs/Trigger): inactive → activate; active → ARM again (clears a latched
FAULT); ``~/disarm``: active → deactivate, else STOP. Both wait up to ``arm_timeout_s`` for
telemetry showing the new state. The board is DISARMED after every (re)connection; only activation
(``arm_on_start``: first connection only) or ``~/arm`` arms it.

Threads: the serial reader thread (:class:`SerialLink`) owns the port — open, HELLO handshake,
reads, reconnect with exponential backoff after ``SerialException``/``OSError`` or
``telemetry_lost_s`` of silence — and publishes the joint states; the main thread takes commands
from a :class:`~rfpt_common.fast_loop.DirectSubscription` and writes CMD frames; the
executor thread serves services, parameters and the diagnostics timer. No blocking read outside
the reader thread.

Running it as a process: ``rfpt-bridge --ros-args -p port:=/dev/serial/by-id/... -p
arm_on_start:=true`` or :func:`start_bridge_process` (argv from :func:`bridge_command`).
"""
from __future__ import annotations

import json
import math
import os
import random
import select
import subprocess
import sys
import threading
import time
from collections import OrderedDict
from typing import Callable, Dict, List, Mapping, Optional, Sequence

import rclpy
import serial
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rfpt_common.contract import COMMAND, DIAGNOSTICS, JOINT_STATES, stamp_to_ns
from rfpt_common.fast_loop import DirectSubscription, run_loop_node
from rfpt_common.looptrace import LoopTrace
from rfpt_common.node_params import (ValidatedParams, declare_tables, diagnostic_status_name, handle_help,
                                         set_timer_period)
from rfpt_common.cdr import CdrError, decode_joint_state, encode_joint_state_fields

from rfpt_bridge import protocol as P
from rfpt_bridge.bridge_params import BRIDGE_PARAMS

__all__ = ['LatencyHistogram', 'SerialLink', 'LinkDown', 'bridge_command', 'start_bridge_process',
           'main']

_U32 = 1 << 32
_U16 = 1 << 16


def tlm_joint_state(tlm: P.Telemetry, q0_rad: float, rad_per_count: float) -> tuple:
    r"""Position, velocity and effort of the joint state of one TLM frame.

    .. math:: q = q_0 + n\,\frac{2\pi}{\mathrm{cpr}},\qquad
              \omega = v_{\mathrm{edge}}\,\frac{2\pi}{\mathrm{cpr}},\qquad u = \bar u

    Parameters
    ----------
    tlm : Telemetry
        The frame.
    q0_rad : float
        Position at power-up (``initial_position_rad``).
    rad_per_count : float
        2π/counts_per_rev.

    Returns
    -------
    tuple of three tuples
        ``(position,)``, ``(velocity,)`` or ``()`` if the board does not time encoder edges (no
        ``EDGE_VELOCITY`` flag, PROTOCOL §6.1), ``(pwm_applied,)``.
    """
    v_counts_s = tlm.edge_velocity_counts_s
    # ω = v·2π/counts_per_rev
    velocity = () if v_counts_s is None else (v_counts_s * rad_per_count,)
    return (q0_rad + tlm.encoder_counts * rad_per_count,), velocity, (float(tlm.pwm_applied),)


class LatencyHistogram:
    """Fixed-bin histogram of durations (bounded memory, exact to one bin).

    Parameters
    ----------
    bin_ns : int
        Bin width, ns.
    max_ns : int
        Upper end; longer samples land in the last bin (``max`` keeps the true value).
    """

    def __init__(self, bin_ns: int = 10_000, max_ns: int = 200_000_000) -> None:
        self.bin_ns = bin_ns
        self._bins = [0] * (max_ns // bin_ns + 1)
        self.count = 0
        self.max_ns = 0
        self.sum_ns = 0

    def add(self, ns: int) -> None:
        """Record one duration (negative values count as 0)."""
        if ns < 0:
            ns = 0
        i = ns // self.bin_ns
        bins = self._bins
        bins[i if i < len(bins) else -1] += 1
        self.count += 1
        self.sum_ns += ns
        if ns > self.max_ns:
            self.max_ns = ns

    def percentile_ns(self, q: float) -> float:
        """Upper edge of the bin holding the ``q``-th percentile (0 when empty)."""
        if self.count == 0:
            return 0.0
        target = q / 100.0 * self.count
        acc = 0
        for i, n in enumerate(self._bins):
            acc += n
            if acc >= target and n:
                return float(min((i + 1) * self.bin_ns, max(self.max_ns, self.bin_ns)))
        return float(self.max_ns)

    def summary_us(self) -> Dict[str, float]:
        """``count``, ``p50``, ``p99``, ``max``, ``mean`` in µs."""
        return {'count': self.count, 'p50': self.percentile_ns(50) / 1e3,
                'p99': self.percentile_ns(99) / 1e3, 'max': self.max_ns / 1e3,
                'mean': (self.sum_ns / self.count / 1e3) if self.count else 0.0}


class LinkDown(RuntimeError):
    """The connection must be torn down and reopened (reason in the message)."""


class SerialLink:
    """Host end of the serial link: reader thread, sessions, reconnects (no rclpy).

    Parameters
    ----------
    values : mapping
        Validated :data:`~rfpt_bridge.bridge_params.BRIDGE_PARAMS` values.
    on_telemetry : callable
        ``f(tlm: protocol.Telemetry, stamp_ns: int, arrival_ns: int)`` from the reader thread
        for each accepted TLM (``arrival_ns``: host monotonic clock).
    on_event : callable, optional
        ``f(text: str, level: str)`` for link events (connect, lost, MCU state changes).
    on_session : callable, optional
        ``f(session: int)`` from the reader thread when a session is established (the board is
        DISARMED then; a caller may :meth:`arm` without waiting).
    open_port : callable, optional
        ``open_port(path, baud, timeout_s, write_timeout_s) -> serial-like``; default pyserial.

    Attributes
    ----------
    counters : dict
        Link counters (see :meth:`snapshot`).
    """

    READ_TIMEOUT_S = 0.01

    def __init__(self, values: Mapping[str, object],
                 on_telemetry: Callable[[P.Telemetry, int, int], None],
                 on_event: Optional[Callable[[str, str], None]] = None,
                 open_port: Optional[Callable[..., object]] = None,
                 on_session: Optional[Callable[[int], None]] = None) -> None:
        self.v = dict(values)
        self.on_telemetry = on_telemetry
        self._on_event = on_event or (lambda text, level: None)
        self._open_port = open_port or self._open_pyserial
        self.on_session = on_session or (lambda session: None)
        self._rng = random.Random()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        # one lock numbers *and* writes a frame (re-entrant: _write takes it too), so the seq
        # order on the wire is the HostSession order even with three writing threads
        self._write_lock = threading.RLock()
        self._state_cv = threading.Condition()
        self._ser = None
        self._host: Optional[P.HostSession] = None
        self._io_error: Optional[BaseException] = None
        self.session_ready = False
        self.session = 0
        self.session_tlms = 0
        self._resyncing = True
        self.tracker = P.SequenceTracker()
        self.decoder = P.FrameDecoder(P.Direction.TO_HOST, P.HOST_VERSIONS)  # v2 boards too (PROTOCOL §9)
        self.counters: Dict[str, int] = {
            'connects': 0, 'reconnects': 0, 'open_failures': 0, 'serial_errors': 0,
            'handshake_failures': 0, 'telemetry_lost': 0, 'hellos_sent': 0, 'tlm_frames': 0,
            'tlm_gaps': 0, 'tlm_rejected': 0, 'resync_bytes': 0, 'write_timeouts': 0,
            'write_errors': 0, 'bytes_out': 0, 'arms_sent': 0, 'disarms_sent': 0, 'cmds_sent': 0,
            'cmd_lag_late': 0, 'stale_events': 0, 'callback_errors': 0,
            'internal_errors': 0, 'reader_stalls': 0, 'reader_max_gap_us': 0,
            'max_frames_per_read': 0}
        self.lag_hist: Dict[int, int] = {}
        self.mcu: Dict[str, int] = {'state': -1, 'fault_bits': 0, 'crc_errors': 0,
                                    'frame_errors': 0, 'seq_rejects': 0, 'rx_ok': 0,
                                    'pwm_applied': 0, 'last_cmd_seq': 0, 't_us': 0}
        self._mcu_base: Optional[Dict[str, int]] = None
        self.mcu_since_connect: Dict[str, int] = {'crc_errors': 0, 'frame_errors': 0,
                                                  'seq_rejects': 0}
        self.hello_ack: Optional[P.HelloAck] = None
        self.last_tlm_ns = 0
        self.stale = True
        self.connected_since_ns = 0
        # MCU time base (module docstring): unwrapped stamps, continuous across reconnects
        self._t_us_prev: Optional[int] = None
        self._stamp_prev_ns: Optional[int] = None
        self._prev_arrival_ns = 0
        self._new_session_tlm = True

    def on_event(self, text: str, level: str) -> None:
        """Report a link event to the owner; a failing handler never stops the reader."""
        try:
            self._on_event(text, level)
        except Exception as exc:
            print(f'rfpt-bridge: {level}: {text} (event handler failed: {exc})', flush=True)

    # ------------------------------------------------------------------ lifetime
    @staticmethod
    def _open_pyserial(path: str, baud: int, timeout_s: float, write_timeout_s: float):
        # exclusive: a second bridge on the same board fails instead of interleaving frames
        return serial.Serial(path, baud, timeout=timeout_s, write_timeout=write_timeout_s,
                             exclusive=True)

    def start(self) -> None:
        """Start the reader thread (again after :meth:`stop`)."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='bridge-serial-reader', daemon=True)
        self._thread.start()

    def stop(self, disarm: bool = True) -> None:
        """Send DISARM (if connected), stop the reader thread, close the port."""
        if disarm and self.session_ready:
            self.disarm(0.1)  # the reader still runs: wait for the TLM that confirms it
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close()

    # ------------------------------------------------------------------ writes (any thread)
    def _write(self, data: bytes) -> bool:
        ser = self._ser
        if ser is None:
            return False
        with self._write_lock:
            try:
                written = self._write_all(ser, data)
            except (serial.SerialException, OSError, TypeError, AttributeError,
                    ValueError) as exc:
                # TypeError/AttributeError/ValueError: pyserial racing a close by the reader
                self.counters['write_errors'] += 1
                self._io_error = exc
                return False
        self.counters['bytes_out'] += written
        if written < len(data):
            # the board does not take bytes (hung, USB stalled): abandon the rest; the MCU
            # drops the torn frame at the next 0x00 (counted there as a frame error)
            self.counters['write_timeouts'] += 1
            return False
        return True

    def _write_all(self, ser, data: bytes) -> int:
        """Write ``data`` within ``write_timeout_s``; return the bytes written.

        pyserial's own ``write_timeout`` raises a timeout *after* a complete write when the thread
        was descheduled for longer than the timeout, so it cannot tell "sent" from "not sent";
        this writes the non-blocking descriptor directly and waits only while it is full.
        """
        fileno = getattr(ser, 'fileno', None)
        if fileno is None:
            n = ser.write(data)
            return len(data) if n is None else int(n)
        fd = fileno()
        view = memoryview(data)
        done = 0
        deadline = time.monotonic() + self.v['write_timeout_s']
        while done < len(data):
            try:
                done += os.write(fd, view[done:])
                continue
            except BlockingIOError:
                pass
            except InterruptedError:
                continue
            left = deadline - time.monotonic()
            if left <= 0:
                break
            select.select([], [fd], [], left)
        return done

    def link_up(self) -> bool:
        """Session established and telemetry fresh."""
        return self.session_ready and not self.stale

    def send_cmd(self, pwm: int, answers_seq: int, session: int) -> bool:
        """Send a CMD frame answering TLM ``answers_seq`` of ``session``.

        Parameters
        ----------
        pwm : int
            Wire PWM (already validated by the caller).
        answers_seq : int
            seq of the answered TLM.
        session : int
            Session of that TLM; a CMD is only sent within the same session.

        Returns
        -------
        bool
            True if written.

        Raises
        ------
        ValueError
            For a PWM the codec refuses (non-finite, non-integral, outside i16).
        """
        host = self._host
        if host is None or not self.session_ready or session != host.session:
            return False
        with self._write_lock:  # seq order on the wire = seq order of HostSession
            ok = self._write(host.cmd(pwm, answers_seq))
        if ok:
            self.counters['cmds_sent'] += 1
        return ok

    def _wait_state(self, want: tuple, since_ns: int, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._state_cv:
            while True:
                if self.mcu['state'] in want and self.last_tlm_ns > since_ns:
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._state_cv.wait(left)

    def _send_control(self, make, want, timeout_s: float, counter: str) -> str:
        """Send a control frame, resending it until telemetry shows ``want`` or ``timeout_s``.

        ARM and DISARM are idempotent on the MCU (PROTOCOL §6), so a frame lost to a bit error is
        simply sent again (every 25 % of the timeout, at least 20 ms apart).
        """
        host = self._host
        if host is None or not self.session_ready:
            return 'link down: no session with the board'
        deadline = time.monotonic() + timeout_s
        retry_s = max(0.02, timeout_s / 4.0)
        while True:
            t = time.monotonic_ns()
            with self._write_lock:
                if not self._write(make(host)):
                    return 'write failed'
            self.counters[counter] += 1
            if timeout_s <= 0:
                return ''
            left = deadline - time.monotonic()
            if left <= 0:
                return 'timeout'
            if self._wait_state(want, t, min(retry_s, left)):
                return ''
            if time.monotonic() >= deadline:
                return 'timeout'
            if host is not self._host or not self.session_ready:
                return 'link lost while waiting'

    def arm(self, timeout_s: float = 0.0) -> str:
        """Send ARM; with ``timeout_s`` > 0 wait (resending) for telemetry showing ARMED.

        Returns
        -------
        str
            ``''`` on success, else the reason.
        """
        reason = self._send_control(P.HostSession.arm, (P.McuState.ARMED,), timeout_s, 'arms_sent')
        if reason == 'timeout':
            return (f'board not ARMED after {timeout_s * 1e3:.0f} ms (state '
                    f'{self.state_name()}, faults {self.fault_names()})')
        return reason

    def disarm(self, timeout_s: float = 0.0) -> str:
        """Send DISARM (STOP); with ``timeout_s`` > 0 wait (resending) for telemetry showing it.

        Returns
        -------
        str
            ``''`` on success, else the reason. A board in FAULT stays in FAULT (PWM 0): success.
        """
        reason = self._send_control(P.HostSession.disarm, (P.McuState.DISARMED, P.McuState.FAULT),
                                    timeout_s, 'disarms_sent')
        if reason == 'timeout':
            return f'board still {self.state_name()} after {timeout_s * 1e3:.0f} ms'
        return reason

    # ------------------------------------------------------------------ reader thread
    def _close(self) -> None:
        ser, self._ser = self._ser, None
        self.session_ready = False
        self.stale = True
        if ser is not None:
            try:
                ser.close()
            except Exception:  # closing a vanished port may fail in many ways; it is gone anyway
                pass

    def _run(self) -> None:
        backoff = self.v['reconnect_backoff_min_s']
        first = True
        while not self._stop.is_set():
            if not first:
                self.counters['reconnects'] += 1
            first = False
            healthy = False
            try:
                self._ser = self._open_port(self.v['port'], self.v['baud_rate'],
                                            self.READ_TIMEOUT_S, self.v['write_timeout_s'])
            except (serial.SerialException, OSError, ValueError) as exc:
                self.counters['open_failures'] += 1
                if self.counters['open_failures'] in (1, 10) or self.counters['open_failures'] % 100 == 0:
                    self.on_event(f"cannot open {self.v['port']}: {exc} (retrying with backoff)", 'warn')
            else:
                self._io_error = None  # a write error of the previous connection is history
                self.session_tlms = 0
                try:
                    self._serve()
                except LinkDown as exc:
                    self.on_event(f'link down: {exc}', 'warn')
                except (serial.SerialException, OSError) as exc:
                    self.counters['serial_errors'] += 1
                    self.on_event(f'serial error: {exc}; reopening', 'warn')
                except Exception as exc:  # a bug must not leave the board without a reader
                    self.counters['internal_errors'] += 1
                    self.on_event(f'internal error in the reader: {type(exc).__name__}: {exc}; '
                                  f'reopening', 'error')
                finally:
                    was_up = self.session_ready
                    self._close()
                    if was_up:
                        with self._state_cv:
                            self._state_cv.notify_all()
                # a connection that carried telemetry resets the backoff, however it ended
                healthy = self.session_tlms > 0
            if self._stop.is_set():
                break
            backoff = self.v['reconnect_backoff_min_s'] if healthy else min(
                backoff * 2.0, self.v['reconnect_backoff_max_s'])
            self._stop.wait(backoff)

    def _read(self, ser) -> bytes:
        """What the port has now, waiting up to ``READ_TIMEOUT_S`` for the first byte.

        One ``select`` and one ``read`` of the descriptor per wake-up (measured: pyserial's
        ``in_waiting`` + ``read(1)`` + ``read(n)`` took three wake-ups' worth of calls per frame).
        """
        err = self._io_error
        if err is not None:
            self._io_error = None
            raise serial.SerialException(f'write failed: {err}')
        fileno = getattr(ser, 'fileno', None)
        if fileno is None:
            n = ser.in_waiting
            return ser.read(n if n > 0 else 1)
        fd = fileno()
        if not select.select((fd,), (), (), self.READ_TIMEOUT_S)[0]:
            return b''
        try:
            data = os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b''
        if not data:  # readable but empty: the device went away (as pyserial reports it)
            raise serial.SerialException('device reports readiness to read but returned no data '
                                         '(device disconnected or multiple access on port?)')
        return data

    def _serve(self) -> None:
        """Handshake, then read until stop; raises :class:`LinkDown` or a serial error on failure."""
        ser = self._ser
        try:
            ser.reset_input_buffer()  # stale bytes of an earlier connection
        except (serial.SerialException, OSError, AttributeError):
            pass
        self.decoder._buf.clear()  # drop any partial frame of the previous connection
        self.decoder._overflow = False
        self._resyncing = True
        self._handshake(ser)
        self.counters['connects'] += 1
        self.connected_since_ns = time.monotonic_ns()
        self.last_tlm_ns = self.connected_since_ns
        stale_ns = int(self.v['telemetry_stale_s'] * 1e9)
        lost_ns = int(self.v['telemetry_lost_s'] * 1e9)
        c = self.counters
        prev = time.monotonic_ns()
        while not self._stop.is_set():
            data = self._read(ser)
            now = time.monotonic_ns()
            if data:
                if now - prev > self.READ_TIMEOUT_S * 2e9:
                    # data was waiting although the read should have returned: the reader thread
                    # did not run (host load, GIL) — the cause of late commands, made visible
                    c['reader_stalls'] += 1
                gap_us = (now - prev) // 1000
                if gap_us > c['reader_max_gap_us']:
                    c['reader_max_gap_us'] = gap_us
                frames = self._feed(data)
                if len(frames) > c['max_frames_per_read']:
                    c['max_frames_per_read'] = len(frames)
                for frame in frames:
                    self._handle(frame, now)
            prev = time.monotonic_ns()
            silent = now - self.last_tlm_ns
            if silent > stale_ns:
                if not self.stale:
                    self.stale = True
                    self.counters['stale_events'] += 1
                    self.on_event(f'no telemetry for {silent / 1e6:.0f} ms: link stale, commands '
                                  f'not forwarded', 'warn')
                if silent > lost_ns:
                    self.counters['telemetry_lost'] += 1
                    raise LinkDown(f'no telemetry for {silent / 1e6:.0f} ms; reopening the port')
            elif self.stale and self.session_tlms:
                self.stale = False
            stale_ns = int(self.v['telemetry_stale_s'] * 1e9)
            lost_ns = int(self.v['telemetry_lost_s'] * 1e9)

    def _feed(self, data: bytes) -> List[P.Frame]:
        """Decode received bytes; right after opening, skip to the first 0x00 first.

        The bytes before the first delimiter after an open are the tail of a frame that was in
        flight: dropped and counted as ``resync_bytes``, not as errors.
        """
        if self._resyncing:
            i = data.find(b'\x00')
            if i < 0:
                self.counters['resync_bytes'] += len(data)
                return []
            self.counters['resync_bytes'] += i + 1
            data = data[i + 1:]
            self._resyncing = False
        return self.decoder.feed(data)

    def _handshake(self, ser) -> None:
        """HELLO with a fresh session until the matching HELLO_ACK (PROTOCOL §5, §10).

        The HELLOs alternate between protocol versions 3 and 2 (PROTOCOL §9): a board answers only
        its own version, and the session goes on in the version that was answered.
        """
        prev = self.session
        session = prev
        while session == prev:
            session = self._rng.randrange(1, _U16)
        host = P.HostSession(session, self._rng.randrange(_U16))
        timeout_s = self.v['hello_timeout_s']
        for attempt in range(self.v['hello_retries']):
            host.version = P.HOST_VERSIONS[attempt % len(P.HOST_VERSIONS)]
            nonce = self._rng.randrange(_U32)
            with self._write_lock:
                ok = self._write(host.hello(nonce))
            if not ok:
                err = self._io_error
                if err is not None:
                    self._io_error = None
                    raise serial.SerialException(f'HELLO write failed: {err}')
                continue
            self.counters['hellos_sent'] += 1
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline and not self._stop.is_set():
                data = self._read(ser)
                if not data:
                    continue
                frames = self._feed(data)
                for i, frame in enumerate(frames):
                    if (isinstance(frame, P.HelloAck) and frame.session == session
                            and frame.nonce == nonce):
                        self._start_session(host, frame)
                        now = time.monotonic_ns()
                        for later in frames[i + 1:]:  # e.g. the TLM sent with the ACK
                            self._handle(later, now)
                        return
            if self._stop.is_set():
                raise LinkDown('stopping')
        self.counters['handshake_failures'] += 1
        raise LinkDown(f"no HELLO_ACK from {self.v['port']} after {self.v['hello_retries']} HELLOs")

    def _start_session(self, host: P.HostSession, ack: P.HelloAck) -> None:
        self._host = host
        self.session = host.session
        self.hello_ack = ack
        self.tracker.reset(host.session, ack.seq)
        self._mcu_base = None
        self._new_session_tlm = True
        self.session_tlms = 0
        self.session_ready = True
        old = ('' if host.version == P.PROTOCOL_VERSION else
               ' (no encoder-edge velocity in this version: joint_states carry none)')
        self.on_event(f'session 0x{host.session:04x} with {self.v["port"]}: protocol v{host.version}'
                      f'{old}, firmware {ack.fw_version >> 8}.{ack.fw_version & 0xFF}, '
                      f'watchdog {ack.watchdog_ms} ms, tick {ack.tick_period_us} us, '
                      f'pwm_max {ack.pwm_max}; board DISARMED until ARM',
                      'info')
        self.on_session(host.session)

    def _stamp(self, t_us: int, arrival_ns: int) -> int:
        prev = self._t_us_prev
        if prev is None:
            stamp = 0  # t_us_first
        elif self._new_session_tlm:
            # reconnect: MCU clock if it agrees with the host clock, else the host gap (reboot)
            d_mcu_ns = ((t_us - prev) % _U32) * 1000
            d_host_ns = arrival_ns - self._prev_arrival_ns
            tick_ns = 1000 * ((self.hello_ack.tick_period_us if self.hello_ack else 0) or 1000)
            if abs(d_mcu_ns - d_host_ns) < 1_000_000_000:
                step = d_mcu_ns
            else:  # host gap, on the tick grid so stamps stay whole ticks
                step = (d_host_ns + tick_ns // 2) // tick_ns * tick_ns
            stamp = self._stamp_prev_ns + max(step, tick_ns)
        else:
            d = (t_us - prev) % _U32
            if d >= _U32 // 2:  # the tracker rejects old frames; never step backwards anyway
                d = 0
            stamp = self._stamp_prev_ns + d * 1000
        self._new_session_tlm = False
        self._t_us_prev = t_us
        self._stamp_prev_ns = stamp
        self._prev_arrival_ns = arrival_ns
        return stamp

    def _handle(self, frame: P.Frame, now_ns: int) -> None:
        if not isinstance(frame, P.Telemetry):
            if isinstance(frame, P.HelloAck) and self.session_ready and frame.session == self.session:
                self.tracker.accept(frame)  # a repeated ACK still consumes its seq
            return
        if not self.session_ready:
            return
        lost_before = self.tracker.lost
        if not self.tracker.accept(frame):
            self.counters['tlm_rejected'] += 1
            return
        c = self.counters
        c['tlm_gaps'] += self.tracker.lost - lost_before
        c['tlm_frames'] += 1
        self.session_tlms += 1
        # publish first, book-keeping after: the joint state is on the loop's critical path
        stamp = self._stamp(frame.t_us, now_ns)
        try:
            self.on_telemetry(frame, stamp, now_ns)
        except Exception as exc:  # e.g. publishing after the ROS context shut down
            c['callback_errors'] += 1
            if c['callback_errors'] == 1:
                self.on_event(f'telemetry callback failed: {type(exc).__name__}: {exc}', 'warn')
        mcu = self.mcu
        old_state, old_faults = mcu['state'], mcu['fault_bits']
        if self._mcu_base is None:
            self._mcu_base = {k: getattr(frame, k) for k in ('crc_errors', 'frame_errors', 'seq_rejects')}
        for k in ('crc_errors', 'frame_errors', 'seq_rejects'):
            self.mcu_since_connect[k] = (getattr(frame, k) - self._mcu_base[k]) % _U16
        mcu.update(state=frame.state, fault_bits=frame.fault_bits, crc_errors=frame.crc_errors,
                   frame_errors=frame.frame_errors, seq_rejects=frame.seq_rejects,
                   rx_ok=frame.rx_ok, pwm_applied=frame.pwm_applied,
                   last_cmd_seq=frame.last_cmd_seq, t_us=frame.t_us)
        if frame.flags & P.TlmFlag.CMD_VALID:
            lag = (frame.seq - frame.applied_answers_seq) % _U16
            self.lag_hist[lag if lag < 16 else 16] = self.lag_hist.get(lag if lag < 16 else 16, 0) + 1
            if lag > 1:  # it acted only after the next tick (PROTOCOL §6)
                c['cmd_lag_late'] += 1
        with self._state_cv:
            self.last_tlm_ns = now_ns
            self._state_cv.notify_all()
        if frame.state != old_state or frame.fault_bits != old_faults:
            level = 'error' if frame.state == P.McuState.FAULT else 'info'
            self.on_event(f'MCU {self.state_name()} (faults: {self.fault_names()})', level)

    # ------------------------------------------------------------------ report
    def state_name(self) -> str:
        """MCU state as text (``'UNKNOWN'`` before the first telemetry)."""
        s = self.mcu['state']
        try:
            return P.McuState(s).name
        except ValueError:
            return 'UNKNOWN' if s < 0 else f'INVALID({s})'

    def fault_names(self) -> str:
        """Fault bits as ``'WATCHDOG|HOST_LINK_LOST'`` (``'none'`` when clear)."""
        bits = self.mcu['fault_bits']
        names = [f.name for f in P.Fault if bits & f]
        unknown = bits & ~int(sum(P.Fault))
        if unknown:
            names.append(f'0x{unknown:04x}')
        return '|'.join(names) if names else 'none'

    def snapshot(self) -> Dict[str, object]:
        """All link counters and state, flat (for diagnostics and the summary)."""
        d = self.decoder
        out: Dict[str, object] = dict(self.counters)
        out.update({'port': self.v['port'], 'session': f'0x{self.session:04x}',
                    'session_ready': self.session_ready, 'link_up': self.link_up(),
                    'host_crc_errors': d.crc_errors, 'host_frame_errors': d.frame_errors,
                    'host_frames_ok': d.frames_ok, 'host_bytes_in': d.bytes_in,
                    'host_frame_errors_by_kind': ' '.join(
                        f'{k}={getattr(d, k + "_errors")}' for k in
                        ('oversize', 'cobs', 'short', 'version', 'type', 'length')),
                    'host_seq_rejects': self.tracker.rejected,
                    'mcu_state': self.state_name(), 'mcu_fault_bits': f"0x{self.mcu['fault_bits']:04x}",
                    'mcu_faults': self.fault_names(), 'mcu_pwm_applied': self.mcu['pwm_applied'],
                    'mcu_crc_errors': self.mcu['crc_errors'],
                    'mcu_frame_errors': self.mcu['frame_errors'],
                    'mcu_seq_rejects': self.mcu['seq_rejects'], 'mcu_rx_ok': self.mcu['rx_ok'],
                    'mcu_crc_errors_since_connect': self.mcu_since_connect['crc_errors'],
                    'mcu_frame_errors_since_connect': self.mcu_since_connect['frame_errors'],
                    'mcu_seq_rejects_since_connect': self.mcu_since_connect['seq_rejects']})
        for k in range(17):
            if k in self.lag_hist:
                out[f'cmd_lag_{k if k < 16 else "16plus"}_ticks'] = self.lag_hist[k]
        return out


# ====================================================================== process helpers
def bridge_command(port: str, params: Optional[Mapping[str, object]] = None,
                   extra_args: Sequence[str] = ()) -> List[str]:
    """argv running the bridge in a child process with this interpreter.

    Parameters
    ----------
    port : str
        Serial port path (``/dev/serial/by-id/...`` or the emulator's link path).
    params : mapping, optional
        More bridge parameters (``BRIDGE_PARAMS`` names), validated here, passed as
        ``--ros-args -p name:=value``.
    extra_args : sequence of str
        Appended after the parameters (e.g. ``['-r', '__ns:=/bench']``; still inside
        ``--ros-args``).

    Returns
    -------
    list of str
        The command line.

    Raises
    ------
    ParamError
        If a parameter is invalid.
    """
    values = dict(params or {})
    values['port'] = port
    BRIDGE_PARAMS.validate(values)
    cmd = [sys.executable, '-m', 'rfpt_bridge.bridge_node', '--ros-args']
    for name, value in values.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, str):
            text = value if value else "''"
        else:
            text = repr(value) if isinstance(value, float) else str(value)
        cmd += ['-p', f'{name}:={text}']
    cmd += [str(a) for a in extra_args]
    return cmd


def start_bridge_process(port: str, params: Optional[Mapping[str, object]] = None,
                         extra_args: Sequence[str] = (), **popen_kwargs) -> subprocess.Popen:
    """Start ``rfpt-bridge`` as a child process (see :func:`bridge_command`).

    Returns
    -------
    subprocess.Popen
        The bridge; stop it with ``send_signal(SIGINT)`` or ``terminate()`` (it disarms the board,
        writes ``summary_file`` and exits).
    """
    return subprocess.Popen(bridge_command(port, params, extra_args), **popen_kwargs)




# ====================================================================== ROS node
class BridgeNode(LifecycleNode):
    """Managed ROS wrapper of :class:`SerialLink`: joint states out, commands in, services, diagnostics.

    Lifecycle transitions (module docstring): configure = open the port, activate = ARM,
    deactivate / cleanup / shutdown / error = DISARM (and close the port for the last three).
    """

    def __init__(self, **kwargs):
        super().__init__('bridge', **kwargs)
        values = declare_tables(self, (BRIDGE_PARAMS,))
        self.params = ValidatedParams(self, (BRIDGE_PARAMS,), values, immediate={
            'diagnostics_period_s': lambda period_s: set_timer_period(self.diag_timer, period_s)})
        self.values = values
        self.joint_name = values['joint_name']
        self.pwm_limit = values['pwm_limit']
        self.stale_ns = int(values['command_stale_s'] * 1e9)
        self.arm_timeout_s = values['arm_timeout_s']
        self.summary_file = values['summary_file']
        self.js_pub = self.create_publisher(JointState, JOINT_STATES.name, JOINT_STATES.pub_qos.profile)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, DIAGNOSTICS.pub_qos.profile)
        # loop topics as exact CDR (rfpt_common.cdr), like the controller and simulator nodes
        self.command_sub = DirectSubscription(self, JointState, COMMAND.name, COMMAND.sub_qos.profile, raw=True)
        self.create_service(Trigger, '~/arm', self.arm_callback)
        self.create_service(Trigger, '~/disarm', self.disarm_callback)
        self.diag_timer = self.create_timer(values['diagnostics_period_s'], self.diagnostics_callback)
        self._names = (self.joint_name,)
        self._rad_per_count = 2.0 * math.pi / values['counts_per_rev']
        self._q0 = values['initial_position_rad']
        self.ros_time_base_ns = None   # ROS time of MCU stamp 0 (set by the first telemetry frame)
        self.last_mcu_t_us = 0
        self._stamps: 'OrderedDict[int, tuple]' = OrderedDict()
        self._stamps_lock = threading.Lock()
        self._stamp_map_size = values['stamp_map_size']
        self.cmd_counts = {'received': 0, 'sent': 0, 'nonfinite': 0, 'out_of_range': 0,
                           'malformed': 0, 'wrong_joint': 0, 'unmatched': 0, 'old_session': 0,
                           'stale': 0, 'superseded': 0, 'link_down': 0, 'send_failed': 0}
        self.cmd_latency = LatencyHistogram()   # TLM read from the port -> CMD written
        self.publish_latency = LatencyHistogram(bin_ns=1000, max_ns=20_000_000)  # read -> published
        self._last_answered = None               # (session, seq) of the last CMD sent
        self._armed_once = False
        self._arm_on_start = values['arm_on_start']
        self._arm_with_first_command = False   # activation by arm_on_start: ARM with the first command
        self._link_running = False
        self._warned: Dict[str, float] = {}
        self._diag_lock = threading.Lock()
        self.duration_ns = int(round(values['duration_s'] * 1e9))
        self.start_timeout_s = values['start_timeout_s']
        self.done = threading.Event()
        self.failed = ''
        self.faults_seen = 0            # latching fault bits seen during the run
        # wall-clock loop trace (rfpt-run --trace, rfpt_common.looptrace.bridge_breakdown)
        self.trace = LoopTrace(values['loop_trace_file'],
                               {'tlm': ('stamp_ns', 't_us', 'read_ns', 'published_ns'),
                                'command': ('stamp_ns', 'received_ns', 'written_ns')})
        self._mono_to_wall_ns = time.time_ns() - time.monotonic_ns()
        self.link = SerialLink(values, self.telemetry_callback, self.link_event_callback,
                               on_session=self.session_callback)
        self.get_logger().info(f"bridge up: port {values['port']}, joint '{self.joint_name}', "
                               f"{values['counts_per_rev']} counts/rev, arm_on_start="
                               f"{self._arm_on_start}")
        # before the executor serves the lifecycle services: no transition can race these
        if self._arm_on_start or values['configure_on_start']:
            self.trigger_configure()
        if self._arm_on_start:
            self._arm_with_first_command = True
            self.trigger_activate()

    # ------------------------------------------------------------------ lifecycle
    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state (``'unconfigured'``, ``'inactive'``, ``'active'`` ...)."""
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the port: start the reader thread (handshake, telemetry, reconnects); board DISARMED."""
        self._start_link()
        self.get_logger().info(f"configured: serial link to {self.values['port']} started")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """ARM the board (and wait for telemetry showing it); FAILURE keeps the node inactive."""
        if self._arm_with_first_command:
            self._armed_once = False   # command_callback sends the ARM with the first valid command
            self.get_logger().info('activated: ARM goes out with the first valid command')
            return super().on_activate(state)
        reason = self.link.arm(self.arm_timeout_s)
        if reason:
            self.get_logger().error(f'activate: {reason}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('activated: board ARMED')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """DISARM the board (PWM 0 at once)."""
        self._arm_with_first_command = False
        reason = self.link.disarm(self.arm_timeout_s)
        self.get_logger().info(f'deactivated: {reason or self.link.state_name()}')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """DISARM and close the port."""
        self._stop_link()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """DISARM and close the port."""
        self._stop_link()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: DISARM, close the port, back to unconfigured."""
        self.get_logger().error(f'error in lifecycle state {state.label}: disarming, closing the port')
        self._stop_link()
        return TransitionCallbackReturn.SUCCESS

    def _LifecycleNodeMixin__change_state(self, transition_id: int) -> TransitionCallbackReturn:
        # rclpy 7.1.6 raises RCLError out of the ~/change_state service callback for a transition that
        # the current state does not have (e.g. deactivate while inactive), which ends the executor
        # thread; refuse it instead, as rclcpp does
        try:
            return LifecycleNodeMixin._LifecycleNodeMixin__change_state(self, transition_id)
        except _rclpy.RCLError as exc:
            self.get_logger().warning(f'lifecycle transition {transition_id} refused in state '
                                      f'{self.lifecycle_state()}: {exc}')
            return TransitionCallbackReturn.FAILURE

    def _start_link(self) -> None:
        if not self._link_running:
            self.link.start()
            self._link_running = True

    def _stop_link(self) -> None:
        self._arm_with_first_command = False
        if self._link_running:
            self.link.stop(disarm=True)
            self._link_running = False

    # ------------------------------------------------------------------ reader-thread callbacks
    def telemetry_callback(self, tlm: P.Telemetry, stamp_ns: int, arrival_ns: int) -> None:
        """Publish the joint state of one TLM frame and remember its stamp → seq."""
        ros_stamp_ns = self._ros_stamp_ns(stamp_ns)
        with self._stamps_lock:
            stamps = self._stamps
            stamps[ros_stamp_ns] = (tlm.seq, arrival_ns, tlm.session)
            while len(stamps) > self._stamp_map_size:
                stamps.popitem(last=False)
        self.faults_seen |= tlm.fault_bits & int(P.LATCHING_FAULTS)
        self.last_mcu_t_us = tlm.t_us
        if self.duration_ns and stamp_ns >= self.duration_ns:
            self.done.set()   # duration reached (MCU time): this and later frames are not published
            return
        sec, nsec = divmod(ros_stamp_ns, 1_000_000_000)
        data = encode_joint_state_fields(
            sec, nsec, '', self._names, *tlm_joint_state(tlm, self._q0, self._rad_per_count))
        try:
            self.js_pub.publish(data)
        except Exception:
            if rclpy.ok():
                raise
            return  # shutting down: the context is gone
        done_ns = time.monotonic_ns()
        self.publish_latency.add(done_ns - arrival_ns)
        if self.trace.enabled:
            off = self._mono_to_wall_ns
            self.trace.add('tlm', stamp_ns, tlm.t_us, arrival_ns + off, done_ns + off)

    def _ros_stamp_ns(self, mcu_stamp_ns: int) -> int:
        """MCU-relative stamp → ROS time: the ROS clock at the first frame (whole ticks) + MCU time."""
        if self.ros_time_base_ns is None:
            now_ns = self.get_clock().now().nanoseconds
            self.ros_time_base_ns = now_ns - now_ns % 1_000_000 - mcu_stamp_ns
        return self.ros_time_base_ns + mcu_stamp_ns

    def session_callback(self, session: int) -> None:
        """New session: forget the last answered seq (the board is DISARMED now)."""
        self._last_answered = None

    def link_event_callback(self, text: str, level: str) -> None:
        """Log link events; publish diagnostics at once on MCU state changes and link loss."""
        if not rclpy.ok():
            print(f'rfpt-bridge: {text}', flush=True)
            return
        log = self.get_logger()
        # one call site per severity: rclpy refuses a severity change at the same call site
        if level == 'error':
            log.error(text)
        elif level == 'warn':
            log.warning(text)
        else:
            log.info(text)
        if text.startswith('MCU') or text.startswith('link') or text.startswith('serial'):
            self.diagnostics_callback()

    # ------------------------------------------------------------------ commands (main thread)
    def _warn_throttled(self, key: str, text: str, period_s: float = 1.0) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) >= period_s:
            self._warned[key] = now
            self.get_logger().warning(text)

    def command_callback(self, msg) -> None:
        """Validate one command (a decoded JointState), match it to its telemetry frame, send it."""
        now = time.monotonic_ns()
        c = self.cmd_counts
        c['received'] += 1
        try:
            idx = list(msg.name).index(self.joint_name)
        except ValueError:  # another joint's command, or one naming no joint: not ours
            c['wrong_joint'] += 1
            return
        if len(msg.effort) <= idx:
            c['malformed'] += 1
            return
        x = float(msg.effort[idx])
        try:
            wire = P.pwm_to_wire(x, pwm_max=32767)
        except ValueError:
            c['nonfinite'] += 1
            self._warn_throttled('nonfinite', f'refused non-finite command {x!r}: not sent')
            return
        if abs(wire) > self.pwm_limit:
            c['out_of_range'] += 1
            self._warn_throttled('range', f'refused command {x!r}: |pwm| > pwm_limit '
                                          f'{self.pwm_limit}: not sent')
            return
        stamp = stamp_to_ns(msg.header.stamp)
        with self._stamps_lock:
            entry = self._stamps.get(stamp)
        if entry is None:
            c['unmatched'] += 1
            return
        seq, arrival_ns, session = entry
        link = self.link
        if session != link.session:
            c['old_session'] += 1
            return
        if now - arrival_ns > self.stale_ns:
            c['stale'] += 1
            return
        last = self._last_answered
        if last is not None and last[0] == session and not P.seq_newer(seq, last[1]):
            c['superseded'] += 1
            return
        if not link.link_up():
            c['link_down'] += 1
            return
        if self._arm_with_first_command and not self._armed_once:
            # arm_on_start's activation arms with the first valid command of the first session: the
            # controller is answering by then, so the watchdog cannot trip while DDS is still matching
            self._armed_once = True
            reason = link.arm(0.0)
            if reason:
                self.get_logger().warning(f'arm_on_start: ARM failed: {reason}')
            else:
                self.get_logger().info('arm_on_start: ARM sent with the first command')
        if link.send_cmd(wire, seq, session):
            done_ns = time.monotonic_ns()
            self.cmd_latency.add(done_ns - arrival_ns)
            if self.trace.enabled:
                off = self._mono_to_wall_ns
                self.trace.add('command', stamp, now + off, done_ns + off)
            self._last_answered = (session, seq)
            c['sent'] += 1
        else:
            c['send_failed'] += 1

    def _apply_changes(self, changes: dict) -> None:
        self.link.v.update(changes)
        if 'pwm_limit' in changes:
            self.pwm_limit = changes['pwm_limit']
        if 'command_stale_s' in changes:
            self.stale_ns = int(changes['command_stale_s'] * 1e9)
        if 'arm_timeout_s' in changes:
            self.arm_timeout_s = changes['arm_timeout_s']
        self.get_logger().info(f'applied parameter change: {changes}')

    def run(self) -> int:
        """Start the reader thread and forward commands from this thread until shutdown.

        Returns 1 if the bridge failed (:attr:`failed`), else 0.
        """
        take = self.command_sub.take
        t_start = time.monotonic()
        while rclpy.ok() and not self.done.is_set():
            if (self.start_timeout_s and not self.cmd_counts['sent']
                    and time.monotonic() - t_start > self.start_timeout_s):
                self.failed = (f'no command forwarded within start_timeout_s '
                               f'({self.start_timeout_s:g} s); link: {self.link.state_name()}, '
                               f'session ready: {self.link.session_ready}')
                self.get_logger().error(self.failed)
                return 1
            data = take(0.05)
            if data is not None:
                try:
                    msg = decode_joint_state(data)
                except CdrError:
                    self.cmd_counts['received'] += 1
                    self.cmd_counts['malformed'] += 1
                else:
                    self.command_callback(msg)
            if self.params.pending:
                self._apply_changes(self.params.take_pending())
        if self.done.is_set():
            self.get_logger().info(f'duration_s reached ({self.duration_ns / 1e9:g} s of MCU time)')
        return 1 if self.failed else 0

    # ------------------------------------------------------------------ services
    def arm_callback(self, request, response):
        """``~/arm``: inactive → activate; active: DISARMED/FAULT → ARMED (clears the fault bits)."""
        state = self.lifecycle_state()
        if state == 'inactive':
            self._arm_with_first_command = False
            ok = self.trigger_activate() == TransitionCallbackReturn.SUCCESS
            response.success = ok and self.lifecycle_state() == 'active'
            response.message = 'ARMED' if response.success else f'activate failed (board {self.link.state_name()})'
            return response
        if state != 'active':
            response.success = False
            response.message = f'lifecycle state {state}: configure the node first'
            self.get_logger().warning(f'~/arm: {response.message}')
            return response
        reason = self.link.arm(self.arm_timeout_s)
        response.success = not reason
        response.message = 'ARMED' if not reason else reason
        if reason:
            self.get_logger().warning(f'~/arm: {reason}')
        else:
            self.get_logger().info('~/arm: ARMED')
        return response

    def disarm_callback(self, request, response):
        """``~/disarm``: active → deactivate; else STOP (PWM 0 at once); waits for telemetry."""
        if self.lifecycle_state() == 'active':
            self.trigger_deactivate()
            response.success = self.link.state_name() != 'ARMED'
            response.message = self.link.state_name()
            self.get_logger().info(f'~/disarm: deactivated, {response.message}')
            return response
        reason = self.link.disarm(self.arm_timeout_s)
        response.success = not reason
        response.message = self.link.state_name() if not reason else reason
        self.get_logger().info(f'~/disarm: {response.message}')
        return response

    # ------------------------------------------------------------------ diagnostics
    def summary(self) -> dict:
        """Link counters, MCU state, command counters and latencies."""
        out = self.link.snapshot()
        out.update({f'cmd_{k}': v for k, v in self.cmd_counts.items()})
        out['failed'] = self.failed
        out['latched_faults_seen'] = '|'.join(f.name for f in P.Fault if self.faults_seen & f) or 'none'
        out['mcu_t_us'] = self.last_mcu_t_us
        out['ros_time_base_ns'] = self.ros_time_base_ns if self.ros_time_base_ns is not None else -1
        out['cmd_latency_us'] = self.cmd_latency.summary_us()
        out['publish_latency_us'] = self.publish_latency.summary_us()
        return out

    def diagnostics_callback(self) -> None:
        """Publish the link status on /diagnostics (timer, and the reader thread on events).

        Computing and publishing happen under one lock, so the messages leave in the order their
        contents were taken (a slow timer callback cannot publish an older state after an event).
        """
        with self._diag_lock:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        s = self.summary()
        link = self.link
        st = DiagnosticStatus(name=diagnostic_status_name(self, 'serial link'), hardware_id=str(self.values['port']))
        state = s['mcu_state']
        if not link.session_ready:
            st.level, st.message = DiagnosticStatus.ERROR, f"link down ({self.values['port']})"
        elif state == 'FAULT':
            st.level, st.message = DiagnosticStatus.ERROR, f"MCU FAULT: {s['mcu_faults']} (ARM clears)"
        elif link.stale:
            st.level, st.message = DiagnosticStatus.WARN, 'telemetry stale'
        elif state != 'ARMED':
            st.level, st.message = DiagnosticStatus.WARN, f'MCU {state}: call ~/arm'
        else:
            st.level, st.message = DiagnosticStatus.OK, 'ARMED, link up'
        flat = {k: v for k, v in s.items() if not isinstance(v, dict)}
        for name in ('cmd_latency_us', 'publish_latency_us'):
            for k, v in s[name].items():
                flat[f"{name[:-3]}_{k}{'_us' if k != 'count' else ''}"] = v
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in flat.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def shutdown(self) -> None:
        """DISARM the board, stop the link, write the summary file."""
        self._stop_link()
        self.trace.save()
        summary = self.summary()
        if self.summary_file:
            with open(self.summary_file, 'w', encoding='utf-8') as fh:
                json.dump(summary, fh)
        print(f'rfpt-bridge: summary {json.dumps(summary)}', flush=True)


def _disarm_at_exit(node: BridgeNode) -> None:
    try:
        node.shutdown()
    except Exception as exc:  # never skip the cleanup that follows
        print(f'rfpt-bridge: shutdown: {exc}', flush=True)


def main(args=None):
    """Entry point of ``bridge`` / ``rfpt-bridge``; SIGINT/SIGTERM disarm the board and exit."""
    if handle_help(args, 'rfpt-bridge', __doc__, (BRIDGE_PARAMS,)):
        return 0
    return run_loop_node(BridgeNode, 'rfpt-bridge', args, loop_subs=('command_sub',), on_exit=_disarm_at_exit,
                         sigterm_exits=True)


if __name__ == '__main__':
    raise SystemExit(main())
