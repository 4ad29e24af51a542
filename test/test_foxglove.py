"""rfpt-foxglove: a real bench (controller and sim nodes over DDS, lockstep) served to real WebSocket clients.

The clients speak the Foxglove WebSocket protocol with the ``websockets`` package: they read the
advertised channels, subscribe to all, decode every message with the advertised schema (rosbags'
message parser and CDR deserialiser, strict about the size), get and set the controller's parameters
(an accepted set changes the node's value, checked with a ROS parameter get; a refused one keeps the
old value and the client sees the node's reason). A client that sends garbage and one that
disconnects mid-stream leave a lockstep run with the digits of the offline experiment.
"""
import asyncio
import json
import os
import pathlib
import re
import shutil
import socket
import struct
import tempfile
import threading
import time

import pytest
import websockets

from helpers import wait_for
from rfpt_common import msgdefs
from rfpt_common.contract import BENCH_TOPICS
from rfpt_record.live_view import LEGACY_SUBPROTOCOL, SUBPROTOCOL, parse_address, start_line
from rfpt_sim.experiment import ExperimentConfig, run_experiment

pytestmark = pytest.mark.ros

#: Bench topics a running lockstep loop publishes continuously (events only on an event).
STREAMED = {'/joint_states', '/rfpt/command', '/rfpt/reference', '/rfpt/internals', '/clock', '/diagnostics'}


class FoxgloveClient:
    """A Foxglove WebSocket client (protocol messages as JSON, message data as binary frames)."""

    def __init__(self, ws):
        self.ws = ws
        self.channels: dict = {}      # id -> advertised channel
        self.server_info: dict = {}
        self.texts: list = []         # every JSON message after the advertisements
        self.messages: list = []      # (channel, payload)

    @classmethod
    async def connect(cls, address: str, timeout_s: float = 30.0) -> 'FoxgloveClient':
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                # the protocol's specified name (the SDK's own name is served as well: the handshake test)
                ws = await websockets.connect(f'ws://{address}', subprotocols=[LEGACY_SUBPROTOCOL], open_timeout=5)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)
        client = cls(ws)
        while not client.channels or len(client.channels) < len(BENCH_TOPICS):
            await client.receive_one(timeout_s)
        return client

    async def receive_one(self, timeout_s: float) -> None:
        raw = await asyncio.wait_for(self.ws.recv(), timeout_s)
        if isinstance(raw, bytes):
            # server MessageData: opcode 1, subscription id u32, log time u64, payload
            assert raw[0] == 1, raw[:16]
            sub_id, _log_ns = struct.unpack_from('<IQ', raw, 1)
            self.messages.append((self.channels[sub_id], raw[13:]))
            return
        msg = json.loads(raw)
        if msg['op'] == 'serverInfo':
            self.server_info = msg
        elif msg['op'] == 'advertise':
            self.channels.update({c['id']: c for c in msg['channels']})
        else:
            self.texts.append(msg)

    async def subscribe_all(self) -> None:
        # subscription id = channel id, so a data frame names its channel
        await self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': cid, 'channelId': cid} for cid in self.channels]}))

    async def until(self, cond, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f'{what}: not within {timeout_s} s (texts: {self.texts[-5:]})')
            try:
                await self.receive_one(left)
            except asyncio.TimeoutError:
                pass

    def reply(self, request_id: str):
        return next((m for m in self.texts if m.get('id') == request_id), None)

    async def set_parameter(self, name: str, value, request_id: str) -> dict:
        await self.ws.send(json.dumps({'op': 'setParameters', 'parameters': [{'name': name, 'value': value}],
                                       'id': request_id}))
        await self.until(lambda: self.reply(request_id) is not None, 30, f'reply to {request_id}')
        return {p['name']: p.get('value') for p in self.reply(request_id)['parameters']}


def decoder(channels):
    """A rosbags type store with every advertised schema: the ``ros2msg`` text as the client got it."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    for c in channels.values():
        store.register(get_types_from_msg(c['schema'], c['schemaName']))
    return store


def ros_parameter(node, fq_node: str, name: str):
    """The value of ``name`` on ``fq_node``, read with its get_parameters service (a ROS parameter get)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python

    client = node.create_client(GetParameters, f'{fq_node}/get_parameters')
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        assert client.wait_for_service(timeout_sec=30.0), f'{fq_node}/get_parameters'
        future = client.call_async(GetParameters.Request(names=[name]))
        executor.spin_until_future_complete(future, timeout_sec=30.0)
        return parameter_value_to_python(future.result().values[0])
    finally:
        executor.shutdown()
        node.destroy_client(client)


@pytest.fixture
def bench():
    """A lockstep bench as rfpt-run starts it (controller, viewer, sim) that outlasts the test; stopped after."""
    from rfpt_tools.run_bench import Bench, RunOptions, SimSide

    tmp = tempfile.mkdtemp(prefix='rfpt-foxglove-test-')
    cfg = ExperimentConfig(seconds=600.0)
    opts = RunOptions(mode='lockstep', domain_id=int(os.environ['ROS_DOMAIN_ID']), progress=False,
                      foxglove='127.0.0.1:0').checked(cfg.seconds)
    b = Bench(cfg, opts, tmp)
    side = SimSide(b)
    try:
        b.start_controller()
        b.start_viewer()
        side.start(None)
        yield b
    finally:
        side.stop(False)
        b.stop()
        with open(b.viewer_log, encoding='utf-8') as fh:
            print(fh.read()[-3000:])
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture
def ros_node():
    import rclpy

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('foxglove_test_probe', context=ctx)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def test_a_client_sees_every_topic_decoded_and_tunes_the_controller(bench, ros_node):
    host, port = parse_address(bench.viewer_address)
    assert host == '127.0.0.1' and port > 0

    async def session():
        client = await FoxgloveClient.connect(bench.viewer_address)
        assert 'parameters' in client.server_info['capabilities']
        by_topic = {c['topic']: c for c in client.channels.values()}
        assert set(by_topic) == {t.root_name for t in BENCH_TOPICS}
        for t in BENCH_TOPICS:
            c = by_topic[t.root_name]
            # the schema the MCAP recorder writes, messages as CDR
            assert (c['encoding'], c['schemaEncoding'], c['schemaName']) == ('cdr', 'ros2msg', t.type_name)
            assert c['schema'] == msgdefs.full_definition(t.type_name)
        await client.subscribe_all()
        await client.until(lambda: STREAMED <= {c['topic'] for c, _ in client.messages}, 60, 'every streamed topic')

        everything = await client_get(client, [], 'g0')
        assert '/controller.k_c' in everything and '/sim.duration_s' in everything, sorted(everything)[:20]
        accepted = await client.set_parameter('/controller.k_c', 2.0e6, 's1')
        refused = await client.set_parameter('/controller.k_c', 0.5, 's2')
        await client.until(lambda: any(m['op'] == 'status' and 'refused' in m['message'] for m in client.texts),
                           30, 'the refusal')
        await client.ws.close()
        return client, accepted, refused

    client, accepted, refused = asyncio.run(asyncio.wait_for(session(), 180))
    store = decoder(client.channels)
    for channel, payload in client.messages:   # every message, with the schema it was advertised with
        msg = store.deserialize_cdr(payload, channel['schemaName'])
        if channel['topic'] == '/joint_states':
            assert len(msg.position) == 1
    assert accepted == {'/controller.k_c': 2.0e6}
    assert refused == {'/controller.k_c': 2.0e6}   # the old value stays
    status = next(m for m in client.texts if m['op'] == 'status' and 'refused' in m['message'])
    assert status['message'].startswith('/controller.k_c: refused: ') and 'k_c' in status['message'][26:], status
    assert status['level'] == 1   # warning
    assert ros_parameter(ros_node, '/controller', 'k_c') == 2.0e6
    # recorded like any ROS parameter change: the controller applied it at a step boundary and said so
    wait_for(lambda: "'k_c': 2000000.0" in _text(bench.ctrl_log_name), 30, 'the controller applying k_c')


def _text(path: str) -> str:
    with open(path, encoding='utf-8', errors='replace') as fh:
        return fh.read()


async def client_get(client: FoxgloveClient, names, request_id: str) -> dict:
    await client.ws.send(json.dumps({'op': 'getParameters', 'parameterNames': names, 'id': request_id}))
    await client.until(lambda: client.reply(request_id) is not None, 30, f'reply to {request_id}')
    return {p['name']: p.get('value') for p in client.reply(request_id)['parameters']}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_garbage_and_a_vanishing_client_leave_the_lockstep_run_unchanged():
    from rfpt_tools.run import RunOptions, run_closed_loop

    cfg = ExperimentConfig(seconds=3.0)
    address = f'127.0.0.1:{free_port()}'
    result, seen = {}, {}

    def run():
        result['live'] = run_closed_loop(cfg, RunOptions(mode='lockstep', domain_id=int(os.environ['ROS_DOMAIN_ID']),
                                                         progress=False, foxglove=address))

    async def disturb():
        vanishing = await FoxgloveClient.connect(address, timeout_s=60)
        rude = await FoxgloveClient.connect(address, timeout_s=60)
        await vanishing.subscribe_all()
        await rude.subscribe_all()
        for junk in (b'\x02\xff\xff\xff\xff' + os.urandom(64), b'\x99' * 10, os.urandom(4096), 'not json',
                     json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 1, 'channelId': 10 ** 6}]}),
                     json.dumps({'op': 'setParameters', 'parameters': [{'name': 'nonsense', 'value': []}]}),
                     json.dumps({'op': 'getParameters', 'parameterNames': ['/controller'], 'id': 'x'})):
            await rude.ws.send(junk)
        await vanishing.until(lambda: len(vanishing.messages) >= 50, 120, 'messages before vanishing')
        seen['before_vanishing'] = len(vanishing.messages)
        vanishing.ws.transport.abort()   # no close handshake: gone mid-stream
        await asyncio.sleep(0.5)
        try:
            await rude.ws.send(os.urandom(1 << 16))
            await rude.until(lambda: False, 1.0, 'nothing')
        except (AssertionError, websockets.exceptions.ConnectionClosed):
            pass   # the server may close a client that sends garbage; the bench must not notice
        seen['rude_texts'] = rude.texts
        rude.ws.transport.abort()

    thread = threading.Thread(target=run)
    thread.start()
    try:
        asyncio.run(asyncio.wait_for(disturb(), 240))
    finally:
        thread.join(timeout=300)
    live = result['live']
    offline = run_experiment(cfg, keep_series=False)
    assert seen['before_vanishing'] >= 50
    assert any(m['op'] == 'status' for m in seen['rude_texts'])   # the server said the input was invalid
    assert live['missing_internals'] == 0 and live['steps_run'] == 3000
    for key in ('e_max', 'mu_e', 'sigma_e'):   # lockstep: the offline digits, disturbed or not
        assert live[key] == pytest.approx(offline[key], rel=1e-9), key


@pytest.mark.unit
def test_addresses_and_the_start_line():
    assert parse_address('8765') == ('127.0.0.1', 8765)
    assert parse_address('0.0.0.0:9000') == ('0.0.0.0', 9000)
    assert parse_address('[::1]:9000') == ('::1', 9000)
    for bad in ('', 'x', 'host:', '1:99999', ':80'):
        with pytest.raises(ValueError):
            parse_address(bad)
    assert 'localhost only' in start_line('127.0.0.1', 8765, '', 7)
    assert 'ws://127.0.0.1:8765' in start_line('127.0.0.1', 8765, '', 7)
    assert 'other hosts' in start_line('0.0.0.0', 8765, '/b1', 7)


@pytest.mark.unit
def test_both_names_of_the_protocol_are_served_and_other_handshakes_answered():
    """A client offering ``foxglove.websocket.v1`` only, ``foxglove.sdk.v1`` only, or both is served
    with a name it offered (rfpt_record/ws_front.py); an unknown subprotocol gets the SDK's HTTP 400;
    a client that never ends its request head is closed, and the server serves the next one."""
    from rfpt_record.live_view import LiveView

    view = LiveView([(t.root_name, t.type_name) for t in BENCH_TOPICS], port=0)
    port = view.start()

    async def handshake(protocols):
        try:
            async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=protocols, open_timeout=10) as ws:
                first = json.loads(await asyncio.wait_for(ws.recv(), 10))
                return ws.subprotocol, first['op']
        except websockets.exceptions.InvalidStatus as exc:
            return exc.response.status_code

    try:
        assert asyncio.run(handshake([LEGACY_SUBPROTOCOL])) == (LEGACY_SUBPROTOCOL, 'serverInfo')
        assert asyncio.run(handshake([SUBPROTOCOL])) == (SUBPROTOCOL, 'serverInfo')
        assert asyncio.run(handshake([LEGACY_SUBPROTOCOL, SUBPROTOCOL])) == (SUBPROTOCOL, 'serverInfo')
        assert asyncio.run(handshake(['no.such.protocol'])) == 400
        with socket.create_connection(('127.0.0.1', port), timeout=10) as raw:
            raw.sendall(b'GET / HTTP/1.1\r\nHost: x\r\n' + b'X-Pad: ' + b'a' * 20000)
            raw.settimeout(10)
            try:
                assert raw.recv(100) == b''   # closed without an answer
            except ConnectionResetError:
                pass
        assert asyncio.run(handshake([LEGACY_SUBPROTOCOL])) == (LEGACY_SUBPROTOCOL, 'serverInfo')
        assert view.front.legacy_clients == 2
    finally:
        view.close()


LAYOUT = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'foxglove' / 'rfpt_layout.json'
_PATH = re.compile(r'^(?P<topic>/[\w/]+)\.(?P<field>position|velocity|effort)\[(?P<index>\d+)\]$')


def _panel_ids(node) -> list:
    return [node] if isinstance(node, str) else _panel_ids(node['first']) + _panel_ids(node['second'])


@pytest.mark.unit
def test_the_layout_plots_what_the_nodes_publish():
    """Each plotted series is a bench topic's JointState field, and an internals or reference series is
    the value whose label it carries (the controller's ``internal_labels()`` with the default parameters)."""
    from rfpt_common.contract import REFERENCE_LABELS
    from rfpt_controller.native import make_controller
    from rfpt_controller.params import CONTROLLER_PARAMS

    layout = json.loads(LAYOUT.read_text(encoding='utf-8'))
    assert sorted(_panel_ids(layout['layout'])) == sorted(layout['configById'])
    labels = {'/rfpt/internals': make_controller(CONTROLLER_PARAMS.defaults(), engine='python').internal_labels(),
              '/rfpt/reference': list(REFERENCE_LABELS)}
    types = {t.root_name: t.type_name for t in BENCH_TOPICS}
    plotted = set()
    for panel, config in layout['configById'].items():
        if panel.startswith('Plot!'):
            for series in config['paths']:
                m = _PATH.match(series['value'])
                assert m and types.get(m['topic']) == 'sensor_msgs/msg/JointState', series
                plotted.add(series['label'])
                if m['topic'] in labels:
                    assert labels[m['topic']][int(m['index'])] == series['label'], series
    assert {'q_N_rad', 'q_rad', 'e_rad', 'command_pwm', 'y_hat_2_rad_s2', 'iterations', 'trace_P'} <= plotted
    assert layout['configById']['DiagnosticSummary!diagnostics']['topicToRender'] == '/diagnostics'
    assert layout['configById']['RawMessages!events']['topicPath'] == '/rfpt/events'
