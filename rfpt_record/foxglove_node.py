"""``rfpt-foxglove``: a bench's topics and its controller's and simulator's parameters, live in Foxglove.

A thin rclpy node around :class:`rfpt_record.live_view.LiveView` (the server, no rclpy):

* **Receive thread**: one wait set over a raw subscription per bench topic (hidden from the
  executor, as the recorder's: :mod:`rfpt_record.recorder_node`); each wake-up drains every
  subscription with ``take_message(raw=True)`` and hands the bytes to :meth:`LiveView.accept`,
  which only queues them. The readers are best effort (a slow or absent viewer costs the loop's
  writers no acknowledgement or retransmission), except ``rfpt/events``: reliable and transient
  local, as its writers, so an event published before the viewer started is shown too.
* **Parameters**: :class:`RosParameterAccess` gets and sets the parameters of ``/controller`` and
  ``/sim`` (under the bench's namespace) through their ROS parameter services, so a value set from
  Foxglove is validated by the node itself (a refused one keeps its old value, the node's reason
  goes back to the client), logged by the node and announced on ``/parameter_events`` like any ROS
  parameter change. Changes made over ROS (``ros2 param set``) reach subscribed clients from
  ``/parameter_events``.

The process runs at the lowest CPU priority (``SCHED_IDLE``,
:func:`rfpt_common.realtime.yield_cpu_to_the_loop`): on a busy host the loop's nodes get the CPU
first, and what the viewer cannot take in time is lost to the viewer only.

Usage: ``rfpt-foxglove [--foxglove [HOST:]PORT] [--namespace NS]``, or ``rfpt-run --foxglove
[HOST:]PORT`` (started beside the run). The server binds 127.0.0.1:8765 unless told otherwise and
says where in its one start line. docs/FOXGLOVE.md: connecting, the layout.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any, Sequence

import rclpy
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.utilities import remove_ros_args

from rfpt_common.cliutil import error_exit
from rfpt_common.contract import BENCH_TOPICS, RECORD_LOOP_SUB_QOS, RELIABLE, TRANSIENT_LOCAL, QosSpec
from rfpt_common.node_params import bench_ros_args, normalize_namespace
from rfpt_common.realtime import yield_cpu_to_the_loop
from rfpt_common.rclpy_gaps import detach_from_executor, take, wait_set
from rfpt_record.live_view import (DEFAULT_HOST, DEFAULT_MAX_QUEUE_MESSAGES, DEFAULT_PORT, PARAM_SEPARATOR, LiveView,
                                   parse_address, start_line)
from rfpt_record.recorder_params import bench_name, import_message_type

#: The nodes whose parameters the server exposes (relative: under the bench's namespace).
PARAMETER_NODES = ('controller', 'sim')
#: How long a parameter service call may take before the client is told it failed [s] (a node's
#: first list_parameters on a loaded 2-core host took more than 2 s).
SERVICE_TIMEOUT_S = 5.0
#: The receive thread's sleep after draining (one wake-up serves several messages) [s].
RECEIVE_BATCH_S = 0.002


def viewer_qos(topic) -> QosSpec:
    """The viewer's reader of a bench topic: best effort and deep, or reliable transient local where
    the writers keep their history for late readers (``rfpt/events``)."""
    if topic.pub_qos.durability == TRANSIENT_LOCAL:
        return QosSpec(RELIABLE, topic.pub_qos.depth, TRANSIENT_LOCAL)
    return RECORD_LOOP_SUB_QOS


class RosParameterAccess:
    """Parameters of the bench's nodes through their ROS parameter services (the view's
    :class:`~rfpt_record.live_view.ParameterAccess`).

    Names are ``<node>.<parameter>`` with the node's fully qualified name (``/controller.k_c``,
    ``/b1/controller.k_c`` under ``/b1``), as foxglove_bridge names them. Called from the server's
    threads; the replies come through the node's executor (spun by another thread).
    """

    def __init__(self, node: Node, node_names: Sequence[str]):
        ns = node.get_namespace().rstrip('/')
        self.nodes = {}
        # clients created now, before the loop runs (the recorder's reason: clients created mid-run
        # coincided with lost best-effort samples)
        for name in node_names:
            fq = f'{ns}/{name}'
            self.nodes[fq] = {srv: node.create_client(kind, f'{fq}/{srv}') for srv, kind in (
                ('list_parameters', ListParameters), ('get_parameters', GetParameters),
                ('set_parameters', SetParameters))}
        self._names: dict = {}

    @staticmethod
    def _call(client, request):
        """A service call, waited for here (not on the executor thread).

        Raises
        ------
        LookupError
            The node's service is not there (the node is not up).
        TimeoutError
            No reply within :data:`SERVICE_TIMEOUT_S`.
        """
        if not client.service_is_ready():
            raise LookupError(f'{client.srv_name} is not available (is the node up?)')
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(SERVICE_TIMEOUT_S):
            client.remove_pending_request(future)
            raise TimeoutError(f'{client.srv_name}: no reply within {SERVICE_TIMEOUT_S:g} s')
        return future.result()

    def split(self, name: str) -> tuple[str, str]:
        """``'/controller.k_c'`` → ``('/controller', 'k_c')``.

        Raises
        ------
        KeyError
            Not a parameter of one of the exposed nodes.
        """
        node, sep, param = name.partition(PARAM_SEPARATOR)
        if not sep or node not in self.nodes or not param:
            raise KeyError(f'{name!r} is not a parameter of {" or ".join(self.nodes)} (NODE.PARAMETER)')
        return node, param

    def _node_names(self, node: str) -> list[str]:
        if node not in self._names:
            reply = self._call(self.nodes[node]['list_parameters'], ListParameters.Request())
            self._names[node] = sorted(reply.result.names)
        return self._names[node]

    def get(self, names: Sequence[str] | None) -> list[tuple[str, Any]]:
        """``(name, value)`` of ``names`` (None: every parameter of every node that is up)."""
        wanted: dict = {}
        if names is None:
            for node in self.nodes:
                try:
                    wanted[node] = self._node_names(node)
                except LookupError:   # a node that is not up (the sim before the loop starts)
                    continue
        else:
            for name in names:
                try:
                    node, param = self.split(name)
                except KeyError:
                    continue
                wanted.setdefault(node, []).append(param)
        out = []
        for node, params in wanted.items():
            reply = self._call(self.nodes[node]['get_parameters'], GetParameters.Request(names=params))
            for param, value in zip(params, reply.values):
                if value.type != 0:   # PARAMETER_NOT_SET: no such parameter
                    out.append((f'{node}{PARAM_SEPARATOR}{param}', parameter_value_to_python(value)))
        return out

    def set(self, changes: Sequence[tuple[str, Any]]) -> list[tuple[str, bool, str]]:
        """Set each ``(name, value)`` through the node's ``set_parameters`` service (its own validation)."""
        out = []
        for name, value in changes:
            try:
                node, param = self.split(name)
                msg = Parameter(param, value=value).to_parameter_msg()
                reply = self._call(self.nodes[node]['set_parameters'], SetParameters.Request(parameters=[msg]))
                result = reply.results[0]
                out.append((name, bool(result.successful), result.reason))
            except (KeyError, LookupError, TimeoutError, TypeError, ValueError) as exc:
                out.append((name, False, str(exc).strip('"\'')))
        return out


class FoxgloveNode(Node):
    """Serves the bench's topics and parameters to Foxglove clients (see the module docstring).

    Parameters
    ----------
    host, port : str, int
        Where the server listens (port 0: any free port).
    max_queue_messages : int
        Bound of the server's queue (:class:`~rfpt_record.live_view.LiveView`).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ...).

    Raises
    ------
    RuntimeError
        The address cannot be bound.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 max_queue_messages: int = DEFAULT_MAX_QUEUE_MESSAGES, **kwargs):
        kwargs.setdefault('start_parameter_services', False)
        super().__init__('foxglove', **kwargs)
        namespace = self.get_namespace()
        self.access = RosParameterAccess(self, PARAMETER_NODES)
        resolved = [(t, self.resolve_topic_name(t.name)) for t in BENCH_TOPICS]
        self.view = LiveView([(bench_name(name, namespace), t.type_name) for t, name in resolved], host, port,
                             self.access, max_queue_messages, self.get_logger().info)
        self._subs = []
        for t, name in resolved:
            msg_type = import_message_type(t.type_name)
            sub = self.create_subscription(msg_type, name, lambda _msg: None, viewer_qos(t).profile, raw=True)
            detach_from_executor(self, sub)   # served by the receive thread
            self._subs.append((sub, msg_type))
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_parameter_event, 100)
        self.port = self.view.start()
        self._stop = threading.Event()
        self._receiver = threading.Thread(target=self._receive_loop, name='foxglove-receive', daemon=True)
        self._receiver.start()

    def _receive_loop(self) -> None:
        """Wait on every subscription; drain each into the view's queue (the raw bytes, nothing more)."""
        ctx = self.context
        entries = [(index, sub.handle, msg_type) for index, (sub, msg_type) in enumerate(self._subs)]
        ws = wait_set(len(entries), ctx)
        accept, wall, sleep, stop = self.view.accept, time.time_ns, time.sleep, self._stop
        try:
            while not stop.is_set() and ctx.ok():
                ws.clear_entities()
                for _, handle, _ in entries:
                    ws.add_subscription(handle)
                ws.wait(100_000_000)
                for index, handle, msg_type in entries:
                    while True:
                        got = take(handle, msg_type, True)
                        if got is None:
                            break
                        accept(index, got[0], got[1].get('received_timestamp') or wall())
                sleep(RECEIVE_BATCH_S)
        except Exception as exc:  # the context shut down under us (SIGINT): stop quietly
            if ctx.ok() and not stop.is_set():
                self.get_logger().error(f'receive loop stopped: {type(exc).__name__}: {exc}')

    def _on_parameter_event(self, event) -> None:
        """A parameter of an exposed node changed (from anywhere): tell the subscribed clients."""
        if event.node not in self.access.nodes:
            return
        self.view.publish_parameters(
            (f'{event.node}{PARAM_SEPARATOR}{p.name}', parameter_value_to_python(p.value))
            for p in list(event.new_parameters) + list(event.changed_parameters))

    def close(self) -> dict:
        """Stop receiving and serving; the counts (:meth:`LiveView.counts`)."""
        self._stop.set()
        self._receiver.join(timeout=2.0)
        self.view.close()
        return self.view.counts()


def format_counts(counts: dict, refusals: int) -> str:
    """The exit summary: per topic received, forwarded, dropped (queue full), unwatched (no client)."""
    topics = {k: v for k, v in counts.items() if isinstance(v, dict)}
    total = {k: sum(c[k] for c in topics.values()) for k in ('received', 'forwarded', 'dropped')}
    lines = [f"rfpt-foxglove: {total['forwarded']} of {total['received']} messages forwarded, "
             f"{total['dropped']} dropped (queue full), {refusals} parameter sets refused"]
    for topic, c in topics.items():
        lines.append(f"  {topic:<18} received {c['received']:>7}  forwarded {c['forwarded']:>7}  "
                     f"dropped {c['dropped']:>5}  unwatched {c['unwatched']:>7}")
    return '\n'.join(lines)


def build_arg_parser() -> argparse.ArgumentParser:
    """Options of ``rfpt-foxglove``."""
    ap = argparse.ArgumentParser(prog='rfpt-foxglove', description=__doc__.splitlines()[0])
    ap.add_argument('--foxglove', default=f'{DEFAULT_HOST}:{DEFAULT_PORT}', metavar='[HOST:]PORT',
                    help=f'where the WebSocket server listens (default {DEFAULT_HOST}:{DEFAULT_PORT}, localhost '
                         'only; 0.0.0.0:PORT serves every interface)')
    ap.add_argument('--namespace', default='', metavar='NS', help="the bench's namespace (as rfpt-run --namespace)")
    ap.add_argument('--max-queue', type=int, default=DEFAULT_MAX_QUEUE_MESSAGES, metavar='N',
                    help='messages waiting to be forwarded; beyond this they are dropped and counted')
    return ap


def main(args=None) -> int:
    """Entry point of ``rfpt-foxglove``: 0 on SIGINT/SIGTERM, 1 the address cannot be bound, 2 bad arguments."""
    argv = list(sys.argv[1:] if args is None else args)
    ns = build_arg_parser().parse_args(remove_ros_args(['rfpt-foxglove'] + argv)[1:])
    try:
        host, port = parse_address(ns.foxglove)
        namespace = normalize_namespace(ns.namespace)
        if ns.max_queue < 1:
            raise ValueError(f'--max-queue must be at least 1, got {ns.max_queue}')
    except ValueError as exc:
        return error_exit('rfpt-foxglove', exc)
    bench_args = bench_ros_args(namespace)
    rclpy.init(args=['rfpt-foxglove'] + argv + (['--ros-args'] + bench_args if bench_args else []))
    node = None
    try:
        node = FoxgloveNode(host, port, ns.max_queue)
        # up and serving: from now on a busy host gives the loop the CPU first (every thread: DDS's,
        # the server's, the receive thread; client threads inherit it)
        yield_cpu_to_the_loop()
        print(start_line(host, node.port, namespace, len(BENCH_TOPICS)), flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except RuntimeError as exc:
        print(f'rfpt-foxglove: error: {exc}', file=sys.stderr, flush=True)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            print(format_counts(node.close(), node.view.refusals), flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
