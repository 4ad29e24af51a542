"""ROS 2 simulator node: the plant (rfpt_sim.plant) behind ``joint_states`` / ``rfpt/command``.

Modes (docs/DESIGN.md §4):

- ``lockstep``: publishes ``/clock``; publishes the joint state of step k, steps the plant only when
  the command answering it (same stamp) arrived, then publishes step k+1. Deterministic: the same
  indices as the offline runner. A joint state whose command is lost is re-published after
  ``lockstep_retry_s``.
- ``realtime``: a dedicated thread steps the plant at 1 kHz on absolute wall-clock deadlines and
  holds the latest command (zero-order hold); no fresh command for ``command_timeout_s`` → PWM 0.
  Counts deadline misses (a tick more than one period late), late and missing commands, latency
  from command stamps.

The joint state's effort is the PWM actually applied during the interval that just ended.

Commands are taken only from the authorized controller (``authorized_controller``): any other
writer's are dropped and reported as an intruder (:mod:`rfpt_common.topic_guard`); two writers with
the authorized name stop the run with PWM 0 (``COMMANDER_AMBIGUOUS``).
"""
from __future__ import annotations

import json
import math
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rfpt_common.realtime import reduce_timer_slack
from rfpt_common.stats import percentile_summary
from rfpt_common.contract import CLOCK, COMMAND, DIAGNOSTICS, JOINT_STATES, stamp_to_ns
from rfpt_common.fast_loop import DirectSubscription, run_loop_node
from rfpt_common.looptrace import LoopTrace
from rfpt_common.cdr import CdrError, decode_joint_state, encode_clock, encode_joint_state_fields
from rfpt_common.node_params import (ValidatedParams, declare_tables, diagnostic_status_name, handle_help,
                                     hold_cpu_dma_latency)
from rfpt_common.topic_guard import COMMANDER, TopicGuard

from rfpt_sim.params import PLANT_PARAMS, SIM_NODE_PARAMS
from rfpt_sim.native import make_plant


def ns_to_time(ns: int) -> Time:
    """Integer nanoseconds → builtin_interfaces/Time."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def latency_summary(lat_ns: list) -> dict:
    """p50/p99/max/mean of latencies in µs (empty → zeros)."""
    return percentile_summary(lat_ns, scale=1e-3, empty=0.0)


class SimNode(Node):
    """Thin ROS wrapper around the plant (:func:`rfpt_sim.native.make_plant`: the compiled plant or the
    reference :class:`~rfpt_sim.plant.GearMotorPlant`, by the ``engine`` parameter)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        values = declare_tables(self, (PLANT_PARAMS, SIM_NODE_PARAMS))
        self.params = ValidatedParams(self, (PLANT_PARAMS, SIM_NODE_PARAMS), values)
        self.plant = make_plant({k: values[k] for k in PLANT_PARAMS.names()}, values['engine'])
        self.mode = values['mode']
        self.dt_ns = int(round(values['dt_s'] * 1e9))
        self.n_steps = int(round(values['duration_s'] / values['dt_s'])) if values['duration_s'] > 0 else -1
        self.timeout_ns = int(values['command_timeout_s'] * 1e9)
        self.retry_s = values['lockstep_retry_s']
        self.clock_period_ns = int(round(values['lockstep_clock_period_s'] * 1e9))
        self._next_clock_ns = 0   # lockstep: the stamp from which /clock is published next
        self.start_timeout_s = values['start_timeout_s']
        self.wait_for_subscribers = values['wait_for_subscribers']
        self.summary_file = values['summary_file']
        # for the run: the 1 kHz thread wakes from idle CPUs (docs/TIMING.md)
        self.cpu_latency = hold_cpu_dma_latency(self, values['cpu_dma_latency_us'])
        self._wall_offset_ns = 0  # realtime: wall time of a tick = its stamp + this
        self.trace = LoopTrace(values['loop_trace_file'], {'tick': ('stamp_ns', 'due_ns', 'published_ns'),
                                                           'command': ('stamp_ns', 'arrival_ns')})
        self.js_pub = self.create_publisher(JointState, JOINT_STATES.name, JOINT_STATES.pub_qos.profile)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, DIAGNOSTICS.pub_qos.profile)
        self.clock_pub = self.create_publisher(Clock, CLOCK.name, CLOCK.pub_qos.profile) if self.mode == 'lockstep' else None
        self.command_sub = DirectSubscription(self, JointState, COMMAND.name, COMMAND.sub_qos.profile, raw=True)
        self._names = (values['joint_name'],)
        self.k = 0                       # index of the joint state last published
        self.done = threading.Event()
        self.failed = ''
        self.interrupted = False
        self._rt_thread = None
        self._finish_lock = threading.Lock()
        self.stats = {'commands_received': 0, 'steps': 0, 'deadline_misses': 0, 'late_commands': 0, 'missing_commands': 0,
                      'command_timeouts': 0, 'retries': 0, 'unmatched_commands': 0, 'bad_commands': 0,
                      'wrong_joint': 0, 'stamp_jumps': 0}
        self.latencies_ns: list[int] = []
        self._lock = threading.Lock()
        self._cmd_pwm = 0.0
        self._cmd_stamp_ns = -1
        self._cmd_arrival_ns = 0
        self._cmd_arrival_mono_ns = 0
        self._first_stamp_ns = None   # realtime: stamps of the ticks published so far span
        self._newest_stamp_ns = -1    # [first, newest]; a command answers one of them or is refused
        self._t_start = time.monotonic()
        self._last_pub = 0.0
        self._pub_wall_ns = 0
        self.create_timer(1.0, self.diagnostics_callback)
        self._stamp_ns = 0
        if self.mode == 'realtime' and (values['command_latency_s'] or values['command_latency_jitter_s']):
            self.get_logger().warning('command_latency_s / command_latency_jitter_s model latency in lockstep '
                                      'and offline runs; in realtime the latency is the real one (ignored)')
        self.commander_fault = ''
        # commands only from the authorized controller (rfpt_common.commander); last: it may report at once
        self.commander = TopicGuard(self, COMMANDER, values['authorized_controller'],
                                    on_ambiguous=self._commander_ambiguous,
                                    run_time_s=lambda: self.k * self.dt_ns * 1e-9)
        self.get_logger().info(f"plant up: mode={self.mode}, spring={'on' if values['spring_enabled'] else 'off'}"
                               f", duration={values['duration_s']} s, commands from {self.commander.authorized_text}")

    # ------------------------------------------------------------------ shared
    def _publish_state(self, stamp_ns: int) -> None:
        plant = self.plant
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        self.trace.add('tick', stamp_ns, stamp_ns + self._wall_offset_ns, time.time_ns())
        if self._first_stamp_ns is None:
            self._first_stamp_ns = stamp_ns
        if stamp_ns > self._newest_stamp_ns:
            self._newest_stamp_ns = stamp_ns
        # velocity: encoder-edge timing (what the controller's edge_velocity model signal learns from)
        self.js_pub.publish(encode_joint_state_fields(sec, nsec, '', self._names, [plant.measured_position_rad()],
                                                      [plant.edge_velocity_rad_s()], [plant.applied_pwm]))
        self._last_pub = time.monotonic()
        self._pub_wall_ns = time.time_ns()
        if self.clock_pub is not None and stamp_ns >= self._next_clock_ns:
            # lockstep: /clock every lockstep_clock_period_s of simulated time (each one wakes the
            # executor of every node on sim time)
            self.clock_pub.publish(encode_clock(stamp_ns))
            self._next_clock_ns = stamp_ns + self.clock_period_ns

    def _apply_pending(self) -> None:
        """Accepted parameter changes take effect at a step boundary."""
        changes = self.params.take_pending()
        if not changes:
            return
        plant_changes = {k: v for k, v in changes.items() if k in PLANT_PARAMS}
        if plant_changes:
            self.plant.set_params(plant_changes)
        if 'command_timeout_s' in changes:
            self.timeout_ns = int(changes['command_timeout_s'] * 1e9)
        if 'lockstep_retry_s' in changes:
            self.retry_s = changes['lockstep_retry_s']
        if 'lockstep_clock_period_s' in changes:
            self.clock_period_ns = int(round(changes['lockstep_clock_period_s'] * 1e9))
            self._next_clock_ns = min(self._next_clock_ns, self._stamp_ns + self.clock_period_ns)
        self.get_logger().info(f'applied parameter change at step {self.k}: {changes}')

    def _finish(self, reason: str = '') -> None:
        with self._finish_lock:   # the 1 kHz thread and a signal's way out may both get here
            if self.done.is_set():
                return
            self.failed = reason
            summary = self.summary()
            self.trace.save()
            if self.summary_file:
                with open(self.summary_file, 'w', encoding='utf-8') as fh:
                    json.dump(summary, fh)
            self.diagnostics_callback()
            self.get_logger().info(f'sim finished: {json.dumps(summary)}')
            self.cpu_latency.release()
            self.done.set()

    def summary(self) -> dict:
        """Counters and latency statistics of the run so far."""
        out = dict(self.stats)
        out['mode'] = self.mode
        out['latency_us'] = latency_summary(self.latencies_ns)
        out['miss_ratio'] = out['deadline_misses'] / max(out['steps'], 1)
        out['failed'] = self.failed
        out['interrupted'] = self.interrupted
        out['cpu_dma_latency'] = self.cpu_latency.summary()
        out['commander'] = self.commander.summary()
        out['intruder_commands'] = out['commander']['intruder_messages']
        out['unverified_commands'] = out['commander']['unverified_messages']
        return out

    def _commander_ambiguous(self, publishers) -> None:
        """Two publishers carry the controller's name: PWM 0 from the next tick, the run ends failed."""
        self.commander_fault = (f'COMMANDER_AMBIGUOUS: {len(publishers)} publishers named as the authorized '
                                'controller; stopped with PWM 0')
        self._finish(self.commander_fault)

    # ------------------------------------------------------------------ lockstep
    def command_callback(self, msg: JointState) -> None:
        """A command arrived: lockstep steps on it; realtime stores it for the next tick.

        A command must name ``joint_name`` (else ``wrong_joint``) and answer a joint state this node
        published: lockstep the current one, realtime one between the first and the newest tick
        (a stamp outside is counted in ``stamp_jumps`` and never held). Realtime holds the command
        answering the newest tick; its age is judged on this node's own clock.
        """
        now_ns = time.time_ns()
        stamp_ns = stamp_to_ns(msg.header.stamp)
        self.stats['commands_received'] += 1
        self.trace.add('command', stamp_ns, now_ns)
        try:
            idx = msg.name.index(self._names[0])
        except ValueError:
            self.stats['wrong_joint'] += 1
            return
        pwm = float(msg.effort[idx]) if len(msg.effort) > idx else math.nan
        if not math.isfinite(pwm):
            self.stats['bad_commands'] += 1
            pwm = 0.0  # never forwarded to the H-bridge: treated as 0
        if self.mode != 'lockstep':
            first = self._first_stamp_ns
            if first is None or not first <= stamp_ns <= self._newest_stamp_ns:
                self.stats['stamp_jumps'] += 1
                return
            with self._lock:
                if stamp_ns > self._cmd_stamp_ns or self._cmd_stamp_ns < 0:
                    self._cmd_pwm, self._cmd_stamp_ns, self._cmd_arrival_ns = pwm, stamp_ns, now_ns
                    self._cmd_arrival_mono_ns = time.monotonic_ns()
            return
        if self.done.is_set() or stamp_ns != self._stamp_ns:
            self.stats['unmatched_commands'] += 1
            return
        self._apply_pending()
        # lockstep latency: publication of the joint state to arrival of its command
        self.latencies_ns.append(now_ns - self._pub_wall_ns)
        self.plant.step(pwm)
        self.stats['steps'] += 1
        self.k += 1
        if self.n_steps >= 0 and self.k >= self.n_steps:
            self._finish()
            return
        self._stamp_ns = self.k * self.dt_ns
        self._publish_state(self._stamp_ns)

    def run(self) -> None:
        """The node's loop (call from the main thread while an executor serves the rest).

        Lockstep: publish step 0, then step on each matching command. Realtime: start the 1 kHz
        plant thread and take commands as they come.
        """
        deadline = time.monotonic() + self.start_timeout_s
        while (self.js_pub.get_subscription_count() < self.wait_for_subscribers and rclpy.ok()
               and time.monotonic() < deadline):
            time.sleep(0.01)
        if self.wait_for_subscribers:
            time.sleep(0.2)  # matched on our side; give the readers' side of the match a moment
        self._t_start = time.monotonic()
        if self.mode == 'realtime':
            self._rt_thread = threading.Thread(target=self.realtime_loop, name='sim-1kHz', daemon=True)
            self._rt_thread.start()
        else:
            self._publish_state(0)
        take = self.command_sub.take_admitted
        admit = self.commander.admit
        wait_s = min(self.retry_s, 0.05)
        while rclpy.ok() and not self.done.is_set():
            # a command from any publisher but the authorized controller is dropped here (counted by
            # the guard) and never reaches the plant
            data = take(wait_s, admit)
            if data is not None:
                try:
                    msg = decode_joint_state(data)
                except CdrError:
                    self.stats['bad_commands'] += 1
                    continue
                self.command_callback(msg)
            elif self.mode == 'lockstep':
                self.lockstep_retry_callback()
        self.done.wait(1.0)
        self._join_realtime()
        return 1 if self.failed else 0

    def _join_realtime(self) -> None:
        """Wait for the 1 kHz thread to leave its tick (it publishes: the node must outlive it)."""
        if self._rt_thread is not None and self._rt_thread is not threading.current_thread():
            self._rt_thread.join(timeout=2.0)

    def lockstep_retry_callback(self) -> None:
        """Re-publish the current joint state if its command has not come (lost best-effort sample)."""
        if self.done.is_set():
            return
        idle = time.monotonic() - self._last_pub
        if self.k == 0 and time.monotonic() - self._t_start > self.start_timeout_s:
            self.get_logger().error('no controller answered: giving up')
            self._finish('no controller answered within start_timeout_s')
            return
        if idle >= self.retry_s:
            self.stats['retries'] += 1
            self._publish_state(self._stamp_ns)

    # ------------------------------------------------------------------ realtime
    def realtime_loop(self) -> None:
        """1 kHz plant thread on absolute deadlines (no drift).

        At tick k the interval [t_{k-1}, t_k] is integrated with the commands as they were applied
        on the wall clock: the held command until the newest one arrived, then the newest one
        (:meth:`GearMotorPlant.step_switching`), as an MCU applies a command on arrival. No fresh
        command for ``command_timeout_s`` → PWM 0. Then the joint state of t_k is published.
        """
        reduce_timer_slack()
        dt_ns = self.dt_ns
        plant = self.plant
        mono = time.monotonic_ns
        # Start handshake: tick 0 (the initial state) is published, re-published every
        # lockstep_retry_s, until its command is back; the 1 kHz clock starts then: without it the
        # first DDS write and delivery of a new writer can take a fifth of a second, and runs began
        # with a burst of late ticks and PWM 0 (docs/BENCHMARKS.md, "Measurements behind choices in
        # the code"). Stamps stay on the δt grid from tick 0: wall = stamp + offset.
        self.k = 0
        stamp0_ns = time.time_ns()
        if not self._start_handshake(stamp0_ns):
            return
        start_mono = mono()
        offset_ns = self._wall_offset_ns = time.time_ns() - stamp0_ns
        self.get_logger().info(f'loop closed {offset_ns / 1e6:.1f} ms after the first joint state; '
                               '1 kHz clock started')
        k = 1
        held = 0.0
        held_stamp = -1
        sleep = time.sleep
        stats = self.stats
        while not self.done.is_set() and rclpy.ok():
            deadline = start_mono + k * dt_ns
            wait = deadline - mono()
            if wait > 0:
                sleep(wait * 1e-9)
            if mono() - deadline > dt_ns:
                stats['deadline_misses'] += 1
            stamp_ns = stamp0_ns + k * dt_ns
            prev_wall_ns = stamp_ns - dt_ns + offset_ns   # wall time of tick k-1
            with self._lock:
                pwm, cstamp, arrival = self._cmd_pwm, self._cmd_stamp_ns, self._cmd_arrival_ns
                arrival_mono = self._cmd_arrival_mono_ns
            if cstamp != held_stamp and cstamp >= 0:
                # a new command: it acted from its arrival (clipped to this interval)
                if k > 1:  # tick 0's command closed the handshake: no latency sample
                    self.latencies_ns.append(arrival - (cstamp + offset_ns))
                frac = (arrival - prev_wall_ns) / dt_ns
                before = held
                held, held_stamp = pwm, cstamp
                if cstamp != stamp_ns - dt_ns:
                    stats['late_commands'] += 1
            else:
                frac, before = 0.0, held
                stats['missing_commands'] += 1
            # timeout: the held command answers a tick older than the timeout, or arrived longer
            # ago than that on this node's monotonic clock (both clocks are this node's own)
            if held_stamp < 0 or stamp_ns - held_stamp > self.timeout_ns or mono() - arrival_mono > self.timeout_ns:
                if held_stamp >= 0 or k * dt_ns > self.timeout_ns:
                    stats['command_timeouts'] += 1
                held = before = 0.0
            self._apply_pending()
            plant.step_switching(before, held, frac)
            stats['steps'] += 1
            if self.n_steps >= 0 and k >= self.n_steps:
                self._finish()
                return
            self.k = k
            self._publish_state(stamp_ns)
            k += 1

    def _start_handshake(self, stamp0_ns: int) -> bool:
        """Publish tick 0 until its command arrives; False if none came within start_timeout_s."""
        mono = time.monotonic_ns
        retry_ns = int(self.retry_s * 1e9)
        give_up = mono() + int(self.start_timeout_s * 1e9)
        last_pub = None
        while not self.done.is_set() and rclpy.ok():
            with self._lock:
                if self._cmd_stamp_ns == stamp0_ns:
                    return True
            now = mono()
            if now > give_up:
                self.get_logger().error('no controller answered: giving up')
                self._finish('no controller answered within start_timeout_s')
                return False
            if last_pub is None or now - last_pub >= retry_ns:
                if last_pub is not None:
                    self.stats['retries'] += 1
                self._publish_state(stamp0_ns)
                last_pub = mono()
            time.sleep(5e-4)
        return False

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_callback(self) -> None:
        """Publish counters on /diagnostics."""
        s = self.summary()
        st = DiagnosticStatus(name=diagnostic_status_name(self, 'plant'), hardware_id='rfpt_sim')
        st.level = DiagnosticStatus.ERROR if self.failed else (
            DiagnosticStatus.WARN if s['command_timeouts'] else DiagnosticStatus.OK)
        st.message = self.failed or f'{self.mode}: step {self.k}'
        flat = {k: v for k, v in s.items() if not isinstance(v, dict)}
        flat.update({f'latency_{k}_us': v for k, v in s['latency_us'].items()})
        flat['cpu_dma_latency'] = self.cpu_latency.describe()
        flat['applied_pwm'] = self.plant.applied_pwm
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v)) for k, v in flat.items()]
        arr = DiagnosticArray(status=[st])
        if self.clock_pub is not None:  # lockstep: this node is the clock; stamp on the time it publishes
            arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(self._stamp_ns, 1_000_000_000)
        else:
            arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)


def main(args=None):
    """Entry point of ``sim`` / ``rfpt-sim``; exits when ``duration_s`` has been simulated."""
    if handle_help(args, 'rfpt-sim', __doc__, (PLANT_PARAMS, SIM_NODE_PARAMS)):
        return 0
    return run_loop_node(SimNode, 'rfpt-sim', args, loop_subs=('command_sub',), on_exit=_on_exit,
                         sigterm_exits=True)


def _on_exit(node: SimNode) -> None:
    """SIGINT/SIGTERM before the end: the summary (marked ``interrupted``) is still written."""
    if not node.done.is_set():
        node.interrupted = True
        node._finish()
    node._join_realtime()


if __name__ == '__main__':
    raise SystemExit(main())
