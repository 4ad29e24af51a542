"""Fault injection of the emulated board (``rfpt-emulator`` flags, :mod:`rfpt_bridge.emulator`): settings,
byte drops and bit flips, byte delay. Plain Python (no rclpy).
"""
from __future__ import annotations

import collections
import math
import random
from dataclasses import dataclass
from typing import Deque, Tuple

__all__ = ['FaultConfig', 'ByteFaulter', 'DelayLine']


@dataclass
class FaultConfig:
    """Fault injection settings of the emulated board.

    Parameters
    ----------
    drop_p : float
        Probability that a byte is dropped, in [0, 1].
    corrupt_p : float
        Probability that a byte gets one random bit flipped, in [0, 1].
    delay_s : float
        Extra latency of every byte, s (>= 0).
    direction : str
        Where drop/corrupt/delay apply: ``'both'``, ``'to_host'`` (MCU→host) or ``'to_mcu'``.
    start_s, stop_s : float
        Byte faults are active for ``start_s <= t < stop_s`` (seconds since the emulator
        started); ``stop_s = inf`` keeps them on.
    freeze_at_s, freeze_for_s : float
        Hang the board at ``freeze_at_s`` (``inf``: never; SIGUSR2 also triggers) for
        ``freeze_for_s`` seconds.
    vanish_at_s, vanish_for_s : float
        Remove the port at ``vanish_at_s`` (``inf``: never; SIGUSR1 also triggers) and bring a new
        one up after ``vanish_for_s`` seconds.
    reboot_on_vanish : bool
        Boot a fresh firmware instance when the port vanishes (USB-powered board).
    seed : int
        Seed of the fault RNG.

    Raises
    ------
    ValueError
        On a value out of range.
    """

    drop_p: float = 0.0
    corrupt_p: float = 0.0
    delay_s: float = 0.0
    direction: str = 'both'
    start_s: float = 0.0
    stop_s: float = math.inf
    freeze_at_s: float = math.inf
    freeze_for_s: float = 0.5
    vanish_at_s: float = math.inf
    vanish_for_s: float = 1.0
    reboot_on_vanish: bool = False
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ('drop_p', 'corrupt_p'):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], got {v!r}')
            setattr(self, name, v)
        for name in ('delay_s', 'freeze_for_s', 'vanish_for_s', 'start_s'):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {v!r}')
            setattr(self, name, v)
        for name in ('stop_s', 'freeze_at_s', 'vanish_at_s'):
            v = float(getattr(self, name))
            if math.isnan(v) or v < 0.0:
                raise ValueError(f'{name} must be >= 0 (inf: never), got {v!r}')
            setattr(self, name, v)
        if self.direction not in ('both', 'to_host', 'to_mcu'):
            raise ValueError(f"direction must be 'both', 'to_host' or 'to_mcu', got {self.direction!r}")

    def applies(self, to_host: bool) -> bool:
        """Whether byte faults apply in this direction."""
        return self.direction == 'both' or (self.direction == 'to_host') == to_host

    @property
    def byte_faults(self) -> bool:
        """Any byte fault (drop, corrupt, delay) configured."""
        return self.drop_p > 0.0 or self.corrupt_p > 0.0 or self.delay_s > 0.0


class ByteFaulter:
    """Drops and bit-flips bytes of a stream with given per-byte probabilities.

    Draws the distance to the next faulty byte from the geometric distribution instead of one
    random number per byte, so a clean stream costs almost nothing.

    Parameters
    ----------
    drop_p, corrupt_p : float
        Per-byte probabilities (each byte is first tested for drop, then for corruption).
    rng : random.Random
        Seeded generator.
    """

    def __init__(self, drop_p: float, corrupt_p: float, rng: random.Random) -> None:
        self.drop_p = drop_p
        self.corrupt_p = corrupt_p
        self.rng = rng
        self.dropped = 0
        self.corrupted = 0
        self._next_drop = self._draw(drop_p)
        self._next_corrupt = self._draw(corrupt_p)

    def _draw(self, p: float) -> float:
        if p <= 0.0:
            return math.inf
        if p >= 1.0:
            return 0
        # bytes to skip before the next event: geometric, P(k) = (1-p)^k p
        return int(math.log(1.0 - self.rng.random()) / math.log1p(-p))

    def apply(self, data: bytes) -> bytes:
        """Return ``data`` with the faults applied (same order, possibly shorter).

        Parameters
        ----------
        data : bytes
            A chunk of the stream.

        Returns
        -------
        bytes
            The faulty chunk.
        """
        n = len(data)
        if n == 0 or (self._next_drop >= n and self._next_corrupt >= n):
            self._next_drop -= n
            self._next_corrupt -= n
            return data
        out = bytearray()
        for b in data:
            if self._next_drop == 0:
                self._next_drop = self._draw(self.drop_p)
                self.dropped += 1
                self._next_corrupt -= 1 if self._next_corrupt > 0 else 0
                continue
            self._next_drop -= 1
            if self._next_corrupt == 0:
                b ^= 1 << self.rng.randrange(8)
                self.corrupted += 1
                self._next_corrupt = self._draw(self.corrupt_p)
            else:
                self._next_corrupt -= 1
            out.append(b)
        return bytes(out)



class DelayLine:
    """Bytes in, the same bytes out ``delay_ns`` later."""

    def __init__(self, delay_ns: int) -> None:
        self.delay_ns = delay_ns
        self._q: Deque[Tuple[int, bytes]] = collections.deque()

    def push(self, now_ns: int, data: bytes) -> None:
        if data:
            self._q.append((now_ns + self.delay_ns, data))

    def pop_due(self, now_ns: int) -> bytes:
        out = []
        q = self._q
        while q and q[0][0] <= now_ns:
            out.append(q.popleft()[1])
        return b''.join(out)

    def clear(self) -> None:
        self._q.clear()
