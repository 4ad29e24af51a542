"""Throughput of the streaming frame decoder (``rfpt-protocol-bench``, ``python -m rfpt_bridge.protocol_bench``).

Feeds a seeded stream of random frames, every second one with a bit flipped, through
:class:`rfpt_bridge.stream.FrameDecoder` in 4 KiB chunks and prints frames/s and the accepted and rejected
counts (the counts are the same on every machine for a given ``--frames`` and ``--seed``).
"""
from __future__ import annotations

import argparse
import random
import sys
import time
from typing import Dict, List, Optional

from rfpt_bridge.framing import MAX_PAYLOAD_SIZE
from rfpt_bridge.frames import Arm, Cmd, Disarm, Frame, Hello, HelloAck, Ping, Pong, Telemetry, encode_frame
from rfpt_bridge.stream import FrameDecoder

__all__ = ['random_frame', 'bench_decoder', 'build_arg_parser', 'main']


def random_frame(rng: random.Random) -> Frame:
    """A frame of a random type with random valid field values.

    Parameters
    ----------
    rng : random.Random
        Seeded generator.

    Returns
    -------
    Frame
        One of the eight frame types, equally likely.
    """
    kind = rng.randrange(8)
    s, q = rng.randrange(1, 1 << 16), rng.randrange(1 << 16)
    if kind == 0:
        return Hello(s, q, rng.randrange(1 << 32))
    if kind == 1:
        return Arm(s, q)
    if kind == 2:
        return Disarm(s, q)
    if kind == 3:
        return Cmd(s, q, rng.randrange(-32768, 32768), rng.randrange(1 << 16))
    if kind == 4:
        return Ping(s, q, rng.randbytes(rng.randrange(MAX_PAYLOAD_SIZE + 1)))
    if kind == 5:
        return Telemetry(s, q, rng.randrange(1 << 32), rng.randrange(-(1 << 31), 1 << 31),
                         rng.randrange(-255, 256), rng.randrange(1 << 16), rng.randrange(1 << 16),
                         rng.randrange(3), rng.randrange(4), rng.randrange(64),
                         *(rng.randrange(1 << 16) for _ in range(4)))
    if kind == 6:
        return HelloAck(s, q, rng.randrange(1 << 32), 0x0100, 100, 1000, 255)
    return Pong(s, q, rng.randbytes(rng.randrange(MAX_PAYLOAD_SIZE + 1)))


def bench_decoder(n_frames: int = 100000, seed: int = 1) -> Dict[str, float]:
    """Feed ``n_frames`` seeded frames, half of them mutated, through a :class:`FrameDecoder`.

    Parameters
    ----------
    n_frames : int
        Frames to generate.
    seed : int
        RNG seed.

    Returns
    -------
    dict
        ``frames``, ``seconds``, ``frames_per_s``, ``accepted``, ``rejected``.
    """
    rng = random.Random(seed)
    pool = [encode_frame(random_frame(rng)) for _ in range(512)]
    stream = bytearray()
    for i in range(n_frames):
        wire = bytearray(pool[i % len(pool)])
        if i & 1:
            pos = rng.randrange(len(wire) - 1)
            wire[pos] ^= 1 << rng.randrange(8)
        stream += wire
    dec = FrameDecoder()
    chunk = 4096
    t0 = time.perf_counter()
    for i in range(0, len(stream), chunk):
        dec.feed(stream[i:i + chunk])
    dt = time.perf_counter() - t0
    rejected = dec.crc_errors + dec.frame_errors
    return {'frames': float(n_frames), 'seconds': dt, 'frames_per_s': n_frames / dt,
            'accepted': float(dec.frames_ok), 'rejected': float(rejected)}


def build_arg_parser() -> argparse.ArgumentParser:
    """The ``rfpt-protocol-bench`` command line."""
    ap = argparse.ArgumentParser(
        prog='rfpt-protocol-bench',
        description='Throughput of the streaming frame decoder: a seeded stream of random frames, every '
                    'second one with a bit flipped, fed in 4 KiB chunks; prints frames/s and the accepted '
                    'and rejected counts.')
    ap.add_argument('--frames', type=int, default=100000, metavar='N',
                    help='frames in the stream, half of them with a bit flipped (default: %(default)s)')
    ap.add_argument('--seed', type=int, default=1, help='RNG seed (default: %(default)s)')
    return ap


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``rfpt-protocol-bench`` (``args``: argv list without the program name)."""
    ap = build_arg_parser()
    ns = ap.parse_args(sys.argv[1:] if args is None else args)
    if ns.frames < 1:
        ap.error(f'--frames must be >= 1, got {ns.frames}')
    r = bench_decoder(ns.frames, ns.seed)
    print(f"{int(r['frames'])} frames in {r['seconds']:.3f} s: {r['frames_per_s']:.0f} frames/s "
          f"(accepted {int(r['accepted'])}, rejected {int(r['rejected'])})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
