"""Live view of a bench in Foxglove: a WebSocket server with one channel per bench topic (no rclpy).

The server is the Foxglove SDK's (``foxglove-sdk``), behind a front door on the user's address
(:mod:`rfpt_record.ws_front`) that serves both names of the protocol: ``foxglove.sdk.v1``, the one
the SDK speaks, and ``foxglove.websocket.v1``, the older name of the same protocol that older
Foxglove apps and ws-protocol clients offer (the SDK alone refuses those at the handshake). Each
testbench topic (:data:`rfpt_common.contract.BENCH_TOPICS`) is one channel named as recordings name
it (its bench name, ``/joint_states`` for ``/b1/joint_states``), with the ROS 2 schema the MCAP
recorder writes (encoding ``ros2msg``, text from :func:`rfpt_common.msgdefs.full_definition`) and
message encoding ``cdr``: a client decodes the live messages as it decodes the bags, and one layout
serves both (config/foxglove/rfpt_layout.json, docs/FOXGLOVE.md).

Data path
---------
* :meth:`LiveView.accept` (the ROS receive thread of :mod:`rfpt_record.foxglove_node`): the raw CDR
  bytes rmw handed over go into a bounded queue, nothing else. Full queue: the sample is dropped and
  counted (``dropped``); no client subscribed to its channel: not queued (``unwatched``).
* The forwarding thread turns the raw bytes into exact CDR (:func:`rfpt_record.exact_cdr.converter`,
  the recorder's canonicaliser) and logs them to the channel with the reception time as ``log_time``.
  The SDK sends each client its messages from a per-client backlog of :data:`CLIENT_BACKLOG_MESSAGES`:
  a client that stops reading loses its oldest messages there (the SDK drops them; other clients and
  the bench do not notice).
* Parameters (``Capability.Parameters``): a client's get and set go to a :class:`ParameterAccess`
  (the node's: the ROS parameter services of ``/controller`` and ``/sim``), so a value set from
  Foxglove passes the node's own validation; a refused one keeps its old value, and the node's reason
  goes to the clients as a status message (``<name>: refused: <reason>``).

A client that sends garbage or disconnects is the SDK's to handle: nothing of it reaches the queue.
"""
from __future__ import annotations

import collections
import ipaddress
import threading
import time
from typing import Any, Callable, Iterable, Protocol, Sequence

import foxglove
from foxglove.websocket import Capability, ServerListener

from rfpt_common import cdr, msgdefs
from rfpt_record.exact_cdr import converter
from rfpt_record.ws_front import SubprotocolFront

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
#: The WebSocket subprotocol name the SDK speaks.
SUBPROTOCOL = 'foxglove.sdk.v1'
#: The older name of the same protocol (the ws-protocol specification's), served by the front door.
LEGACY_SUBPROTOCOL = 'foxglove.websocket.v1'
#: Samples waiting for the forwarding thread; beyond this they are dropped and counted.
DEFAULT_MAX_QUEUE_MESSAGES = 20_000
#: Outgoing messages the SDK keeps per client (its ``message_backlog_size``): a client that does not
#: read loses the oldest of them. About 0.25 s of the bench's ~4 kHz of messages.
CLIENT_BACKLOG_MESSAGES = 1024
#: The forwarding thread's sleep between batches [s] (a wake-up per batch, not per message).
FORWARD_BATCH_S = 0.005
#: Separator of a node and its parameter in a parameter's name (``/controller.k_c``), as foxglove_bridge.
PARAM_SEPARATOR = '.'


def parse_address(text: str) -> tuple[str, int]:
    """``'[HOST:]PORT'`` → ``(host, port)``; the host defaults to :data:`DEFAULT_HOST`.

    Port 0 lets the system pick a free port (the start line names it).

    Raises
    ------
    ValueError
        Not ``PORT`` or ``HOST:PORT`` with a port in [0, 65535].
    """
    host, sep, port_text = str(text).strip().rpartition(':')
    host = host.strip('[]') if sep else DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f'expected [HOST:]PORT, got {text!r}') from None
    if not 0 <= port <= 65535 or not host:
        raise ValueError(f'expected [HOST:]PORT with a port in [0, 65535], got {text!r}')
    return host, port


def is_loopback(host: str) -> bool:
    """Does ``host`` bind the loopback interface only (``127.x``, ``::1``, ``localhost``)?"""
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def start_line(host: str, port: int, namespace: str, n_topics: int) -> str:
    """The one line ``rfpt-foxglove`` prints when it serves: the address and who can reach it."""
    reach = ('localhost only; --foxglove HOST:PORT serves elsewhere' if is_loopback(host) else
             f'reachable from other hosts at {host}: anyone who reaches it can set the controller\'s parameters')
    return (f'rfpt-foxglove: serving {n_topics} topics and the parameters of bench {namespace or "/"} on '
            f'ws://{host}:{port} ({reach})')


class ParameterAccess(Protocol):
    """Where the server's parameters live (the node's: ROS parameter services)."""

    def get(self, names: Sequence[str] | None) -> list[tuple[str, Any]]:
        """``(name, value)`` of ``names`` (None: all) that exist; missing ones are left out."""

    def set(self, changes: Sequence[tuple[str, Any]]) -> list[tuple[str, bool, str]]:
        """Set each ``(name, value)``; ``(name, accepted, reason)`` for each, in order."""


class LiveTopic:
    """One channel: its bench name, type, the converter to exact CDR and its counts."""

    __slots__ = ('name', 'type_name', 'channel', 'convert', 'received', 'forwarded', 'dropped', 'unwatched',
                 'passed_raw')

    def __init__(self, name: str, type_name: str, channel):
        self.name, self.type_name, self.channel = name, type_name, channel
        self.convert = converter(type_name)
        self.received = self.forwarded = self.dropped = self.unwatched = self.passed_raw = 0

    def counts(self) -> dict:
        """``received`` (taken off DDS), ``forwarded`` (logged to the channel), ``dropped`` (queue full),
        ``unwatched`` (no client subscribed), ``passed_raw`` (not canonicalised: sent as rmw gave it)."""
        return {'received': self.received, 'forwarded': self.forwarded, 'dropped': self.dropped,
                'unwatched': self.unwatched, 'passed_raw': self.passed_raw}


class LiveView:
    """The Foxglove WebSocket server of one bench.

    Parameters
    ----------
    topics : sequence of (str, str)
        ``(bench name, pkg/msg/Type)`` of each channel, in order: :meth:`accept` takes the index.
    host, port : str, int
        Where to listen (default 127.0.0.1:8765; port 0: any free port).
    parameters : ParameterAccess, optional
        Enables the parameter capability.
    max_queue_messages : int
        Bound of the queue between :meth:`accept` and the forwarding thread.
    log : callable
        ``log(text)`` for the lines about clients and refusals (default: nothing).

    Notes
    -----
    :meth:`start` binds and starts forwarding; :meth:`close` stops both. The SDK calls the listener
    (:class:`_Listener`) from its own threads.
    """

    def __init__(self, topics: Sequence[tuple[str, str]], host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 parameters: ParameterAccess | None = None, max_queue_messages: int = DEFAULT_MAX_QUEUE_MESSAGES,
                 log: Callable[[str], None] | None = None):
        self.host, self.port = host, port
        self.parameters = parameters
        self.max_queue_messages = int(max_queue_messages)
        self.log = log or (lambda _text: None)
        self._context = foxglove.Context()
        self.topics = [LiveTopic(name, msgdefs.normalize_type_name(type_name),
                                 self._channel(name, msgdefs.normalize_type_name(type_name)))
                       for name, type_name in topics]
        self._queue: collections.deque = collections.deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._forward_loop, name='foxglove-forward', daemon=True)
        self.server = None
        self.front: SubprotocolFront | None = None
        self.clients: set = set()
        self.refusals = 0

    def _channel(self, name: str, type_name: str):
        """A ``cdr`` channel with the ``ros2msg`` schema the recorder writes for ``type_name``."""
        schema = foxglove.Schema(name=type_name, encoding='ros2msg', data=msgdefs.full_definition(type_name).encode())
        return foxglove.Channel(name, schema=schema, message_encoding='cdr', context=self._context)

    def start(self) -> int:
        """Bind and serve; start forwarding. Returns the port it listens on.

        Raises
        ------
        RuntimeError
            The address cannot be bound (in use, no such interface).
        """
        caps = [Capability.Parameters] if self.parameters is not None else []
        try:
            # the SDK on a loopback port behind the front door (rfpt_record/ws_front.py), which takes
            # both names of the protocol on the user's address
            self.server = foxglove.start_server(
                name='rfpt_testbench', host='127.0.0.1', port=0, capabilities=caps,
                server_listener=_Listener(self), context=self._context,
                message_backlog_size=CLIENT_BACKLOG_MESSAGES)
        except Exception as exc:  # the SDK raises its own error types
            raise RuntimeError(f'cannot serve on {self.host}:{self.port}: {exc}') from None
        self.front = SubprotocolFront(self.host, self.port, self.server.port, log=self.log)
        try:
            self.port = self.front.start()
        except OSError as exc:
            self.server.stop()
            self.server = None
            raise RuntimeError(f'cannot serve on {self.host}:{self.port}: {exc}') from None
        self._thread.start()
        return self.port

    # ------------------------------------------------------------------ receive thread
    def accept(self, index: int, data: bytes, log_time_ns: int) -> None:
        """Queue one sample of topic ``index`` (the raw CDR, its reception time [ns]); never blocks."""
        t = self.topics[index]
        t.received += 1
        if not t.channel.has_sinks():
            t.unwatched += 1
        elif len(self._queue) >= self.max_queue_messages:
            t.dropped += 1
        else:
            self._queue.append((t, data, log_time_ns))

    # ------------------------------------------------------------------ forwarding thread
    def _forward_loop(self) -> None:
        """Exact CDR of each queued sample, logged to its channel; a batch per wake-up."""
        pop = self._queue.popleft
        while not self._stop.is_set():
            time.sleep(FORWARD_BATCH_S)
            while True:
                try:
                    t, data, log_ns = pop()
                except IndexError:
                    break
                self._forward(t, data, log_ns)

    @staticmethod
    def _forward(t: LiveTopic, data: bytes, log_ns: int) -> None:
        exact = data
        if t.convert is not None:
            try:
                exact = t.convert(data)
            except cdr.CdrError:   # e.g. big-endian CDR: the client's reader takes rmw's bytes too
                t.passed_raw += 1
        else:
            t.passed_raw += 1
        try:
            t.channel.log(exact, log_time=log_ns)
        except Exception:   # a closed channel (shutting down): counted as dropped
            t.dropped += 1
            return
        t.forwarded += 1

    # ------------------------------------------------------------------ parameters
    def get_parameters(self, names: Sequence[str] | None) -> list:
        """The SDK ``Parameter`` of each of ``names`` (None or empty: all) that exists."""
        if self.parameters is None:
            return []
        return [to_sdk_parameter(name, value) for name, value in self.parameters.get(list(names) or None)]

    def set_parameters(self, changes: Sequence[tuple[str, Any]]) -> list:
        """Set through :attr:`parameters`; a refusal goes to the clients as a warning with the node's reason.

        Returns the SDK ``Parameter`` of every name asked for, with its value after the set (the
        old value of a refused one), as the protocol wants.
        """
        if self.parameters is None or not changes:
            return []
        for name, accepted, reason in self.parameters.set(changes):
            if not accepted:
                self.refusals += 1
                self.status(f'{name}: refused: {reason}', warning=True)
        return self.get_parameters([name for name, _ in changes])

    def publish_parameters(self, values: Iterable[tuple[str, Any]]) -> None:
        """Tell subscribed clients of changed values (a change made over ROS, e.g. ``ros2 param set``)."""
        params = [to_sdk_parameter(name, value) for name, value in values]
        if params and self.server is not None:
            self.server.publish_parameter_values(params)

    def status(self, text: str, warning: bool = False) -> None:
        """A status message to every client, and the log."""
        self.log(text)
        if self.server is not None:
            level = foxglove.StatusLevel.Warning if warning else foxglove.StatusLevel.Info
            self.server.publish_status(text, level)

    # ------------------------------------------------------------------ state, shutdown
    def counts(self) -> dict:
        """``{topic: counts}`` (:meth:`LiveTopic.counts`) and ``queued`` (waiting now)."""
        out = {t.name: t.counts() for t in self.topics}
        out['queued'] = len(self._queue)
        return out

    def close(self) -> None:
        """Stop forwarding and serving. Idempotent."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        if self.front is not None:
            self.front.close()
            self.front = None
        if self.server is not None:
            self.server.stop()
            self.server = None


def to_sdk_parameter(name: str, value: Any):
    """A Foxglove SDK ``Parameter``; floats typed ``Float64`` so that 2.0 stays a double on the wire."""
    Parameter, ParameterType = foxglove.Parameter, foxglove.ParameterType
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, float) for v in value):
        return Parameter(name, value=list(value), type=ParameterType.Float64Array)
    if isinstance(value, (bytes, bytearray)):
        return Parameter(name, value=bytes(value), type=ParameterType.ByteArray)
    return Parameter(name, value=list(value) if isinstance(value, tuple) else value)


class _Listener(ServerListener):
    """The SDK's callbacks: subscriptions (logged once per client) and parameters (to the view)."""

    def __init__(self, view: LiveView):
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        if client.id not in self.view.clients:
            self.view.clients.add(client.id)
            self.view.log(f'client {client.id} subscribed ({channel.topic} first)')

    def on_get_parameters(self, client, param_names, request_id=None) -> list:
        try:
            return self.view.get_parameters(param_names)
        except Exception as exc:   # a node that is not up, a service that timed out
            self.view.status(f'get parameters failed: {exc}', warning=True)
            return []

    def on_set_parameters(self, client, parameters, request_id=None) -> list:
        try:
            return self.view.set_parameters([(p.name, p.get_value()) for p in parameters])
        except Exception as exc:
            self.view.status(f'set parameters failed: {exc}', warning=True)
            return []
