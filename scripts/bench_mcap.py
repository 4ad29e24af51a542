#!/usr/bin/env python3
"""Throughput of the MCAP recorder: 4 JointState topics, ~30 values on the internals topic.

Writes as fast as possible (no pacing) the message mix of one testbench control step:
``/joint_states`` (1 value + PWM), ``/rfpt/command`` (PWM), ``/rfpt/reference`` (3 labelled
values) and ``/rfpt/internals`` (30 labelled values), each encoded from Python lists or
numpy arrays through :class:`rfpt_record.mcap_writer.McapRecorder`, then reads the file back.
Prints messages per second for each compression and input kind, and the headroom against
the 4 kHz the testbench needs. Not a test; run ``.venv/bin/python scripts/bench_mcap.py``.
"""
import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from rfpt_record.mcap_columns import read_joint_state_columns  # noqa: E402
from rfpt_record.mcap_reader import read_bag  # noqa: E402
from rfpt_record.mcap_writer import McapRecorder  # noqa: E402

INTERNAL_LABELS = (['e_rad', 'e_int_rad_s', 'qdd_des', 'D_1', 'D_2', 'D_3', 'y_hat_2',
                    'y_hat_3', 'qd_S', 'qdd_S', 'Q_pwm', 'trace_P', 'e_dot_rad_s',
                    'q_rad', 'qd_rad_s', 'latency_s', 'overruns', 'rls_error']
                   + [f'theta_{i}' for i in range(11)] + ['seq'])
REFERENCE_LABELS = ['q_N_rad', 'qd_N_rad_s', 'qdd_N_rad_s2']
TOPICS = ('/joint_states', '/rfpt/command', '/rfpt/reference', '/rfpt/internals')


def run(path: str, steps: int, compression: str, use_numpy: bool, fsync: bool) -> dict:
    rng = np.random.default_rng(0)
    internals = rng.standard_normal((steps, len(INTERNAL_LABELS)))
    if not use_numpy:
        internals = internals.tolist()
    t0_ns = time.monotonic_ns()
    start = time.perf_counter()
    with McapRecorder(path, compression=compression, fsync=fsync, overwrite=True) as rec:
        for topic in TOPICS:
            rec.add_channel(topic, 'sensor_msgs/msg/JointState')
        for k in range(steps):
            stamp_ns = k * 1_000_000
            log_ns = t0_ns + stamp_ns
            q = 0.001 * k
            rec.write('/joint_states', log_ns, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': ['motor'], 'position': [q],
                       'velocity': [], 'effort': [12.0]})
            rec.write('/rfpt/command', log_ns, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': ['motor'], 'effort': [13.0]})
            rec.write('/rfpt/reference', log_ns, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': REFERENCE_LABELS,
                       'position': [q, 0.5, -0.25]})
            rec.write('/rfpt/internals', log_ns, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': INTERNAL_LABELS,
                       'position': internals[k]})
    write_s = time.perf_counter() - start
    size_bytes = os.path.getsize(path)
    start = time.perf_counter()
    cols = read_joint_state_columns(path, '/rfpt/internals')
    columns_s = time.perf_counter() - start
    start = time.perf_counter()
    n_decoded = sum(1 for _ in read_bag(path))
    decode_s = time.perf_counter() - start
    if cols['position'].shape != (steps, len(INTERNAL_LABELS)) or n_decoded != 4 * steps:
        raise RuntimeError('read-back mismatch')
    n = 4 * steps
    return {'write_msgs_per_s': n / write_s, 'write_us_per_msg': 1e6 * write_s / n,
            'size_bytes_per_msg': size_bytes / n, 'columns_msgs_per_s': steps / columns_s,
            'decode_msgs_per_s': n / decode_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=20000,
                        help='control steps (4 messages each), default 20000 = 20 s of data')
    args = parser.parse_args()
    print(f'{args.steps} steps x 4 JointState topics ({4 * args.steps} messages); '
          f'internals carry {len(INTERNAL_LABELS)} labelled values')
    print(f'{"compression":>11} {"input":>6} {"fsync":>5} | {"write msg/s":>11} '
          f'{"us/msg":>6} {"B/msg":>6} | {"cols msg/s":>10} {"decode msg/s":>12}')
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'bench.mcap')
        for compression in ('zstd', 'lz4', 'none'):
            for use_numpy in (False, True):
                fsync = compression == 'zstd'
                r = run(path, args.steps, compression, use_numpy, fsync)
                print(f'{compression:>11} {"numpy" if use_numpy else "list":>6} '
                      f'{str(fsync):>5} | {r["write_msgs_per_s"]:11.0f} '
                      f'{r["write_us_per_msg"]:6.1f} {r["size_bytes_per_msg"]:6.1f} | '
                      f'{r["columns_msgs_per_s"]:10.0f} {r["decode_msgs_per_s"]:12.0f}')
    print('needed: 4000 msg/s (4 topics x 1 kHz) plus /diagnostics and /clock')


if __name__ == '__main__':
    main()
