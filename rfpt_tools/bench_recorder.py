"""Recorder throughput for ``rfpt-bench`` (e): a recorder process under 3 topics × 1 kHz.

This process publishes ``/joint_states`` and ``/rfpt/command`` (best effort, as the loop does) and
``/rfpt/internals`` (reliable, ~40 labelled values) every millisecond on absolute deadlines; a real
``rfpt-record`` process records them; its exit summary gives written / dropped / lost counts.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time


def bench_recorder(domain_id: int, seconds: float = 10.0) -> dict:
    """Messages/s written and drops of a recorder at 3 topics × 1 kHz for ``seconds``."""
    import rclpy
    from sensor_msgs.msg import JointState

    from rfpt_common.contract import COMMAND, INTERNALS, JOINT_STATES

    from rfpt_common.cdr import encode_joint_state_fields
    from rfpt_common.facts import JOINT_NAME

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    tmp = tempfile.mkdtemp(prefix='rfpt-bench-rec-')
    path = os.path.join(tmp, 'bench.mcap')
    summary_path = os.path.join(tmp, 'summary.json')
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_recorder_source', context=ctx)
    pubs = {t.root_name: node.create_publisher(JointState, t.root_name, t.pub_qos.profile)
            for t in (JOINT_STATES, COMMAND, INTERNALS)}
    labels = [f'value_{i}' for i in range(40)]
    rec = subprocess.Popen([sys.executable, '-m', 'rfpt_record.recorder_cli', '-o', path, '--summary-json',
                            summary_path, '--topics', *pubs], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while any(node.count_subscribers(t) == 0 for t in pubs) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        n = int(seconds * 1000)
        start = time.monotonic_ns() + 1_000_000
        t0 = time.perf_counter()
        for k in range(n):
            wait = start + k * 1_000_000 - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait * 1e-9)
            sec, nsec = divmod(k * 1_000_000, 1_000_000_000)
            pubs['/joint_states'].publish(encode_joint_state_fields(sec, nsec, '', [JOINT_NAME], [0.001 * k], (), [1.0]))
            pubs['/rfpt/command'].publish(encode_joint_state_fields(sec, nsec, '', [JOINT_NAME], (), (), [2.0]))
            pubs['/rfpt/internals'].publish(encode_joint_state_fields(sec, nsec, '', labels, [0.5] * 40, (), ()))
        publish_wall = time.perf_counter() - t0
        time.sleep(1.0)
    finally:
        rec.send_signal(signal.SIGINT)
        try:
            rec.wait(timeout=60)
        except subprocess.TimeoutExpired:
            rec.kill()
            rec.wait()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    with open(summary_path, encoding='utf-8') as fh:
        summary = json.load(fh)
    tot = summary['totals']
    sent = 3 * n
    return {'msgs_per_s': tot['written'] / publish_wall, 'sent': sent, 'written': tot['written'],
            'drops': tot['dropped'], 'lost_in_transport': tot['lost'], 'missing': sent - tot['written'],
            'seconds': seconds, 'file_bytes': summary.get('file_bytes')}
