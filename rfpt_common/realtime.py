"""Realtime helpers for the 1 kHz threads (Linux; harmless no-ops elsewhere).

Two things decide how quickly a woken 1 kHz thread answers on a Linux host: the timer slack of its
sleeps (:func:`reduce_timer_slack`), and how deep the CPUs go into idle states between samples
(:class:`CpuDmaLatency`). The second is the larger one on the machines measured
(docs/TIMING.md, "Why woken code is slow, and the PM QoS request").
"""
from __future__ import annotations

import os
import struct

from rfpt_common.paramspec import ParamSpec

PR_SET_TIMERSLACK = 29

#: The Linux PM QoS device: while a process keeps it open with a value written, no CPU enters an
#: idle state whose exit latency exceeds that many µs (kernel docs, "PM Quality Of Service Interface").
CPU_DMA_LATENCY_PATH = '/dev/cpu_dma_latency'

#: One declaration, in the parameter tables of every node that times a 1 kHz loop on the host (the
#: serial bridge, the simulator in realtime mode).
CPU_DMA_LATENCY_PARAM = ParamSpec(
    'cpu_dma_latency_us', int, -1, 'µs',
    'Hold a Linux PM QoS request (/dev/cpu_dma_latency) while the node runs: no CPU enters an idle '
    'state that takes longer than this to leave, so the loop thread wakes and runs at once (0: the CPUs '
    'poll when idle, the lowest latency and the most power; docs/TIMING.md). Needs write access to the '
    'device (root, or a udev rule: docs/BENCH.md); refused, the node runs on without it and says why. '
    '-1 leaves the system as it is', min=-1, max=2_000_000_000, read_only=True)


def reduce_timer_slack(slack_ns: int = 1000) -> None:
    """Ask Linux for ``slack_ns`` timer slack on the calling thread (default 50 µs) so sleeps end on time."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0)
    except (OSError, AttributeError):
        pass


class CpuDmaLatency:
    """A PM QoS CPU-latency request held for the life of this object (or of the process).

    The kernel keeps the request while the descriptor is open and drops it when it is closed, by
    :meth:`release` or by the process exiting however it exits: nothing lingers after a crash.

    Parameters
    ----------
    latency_us : int
        The largest idle-state exit latency allowed [µs]; 0 keeps the CPUs polling when idle; -1
        requests nothing.
    path : str
        The device (a regular file works the same way, for tests).

    Attributes
    ----------
    held : bool
        The request is in force.
    reason : str
        Why it is not (empty when held or not requested).
    """

    def __init__(self, latency_us: int, path: str = CPU_DMA_LATENCY_PATH):
        if isinstance(latency_us, bool) or not isinstance(latency_us, int) or latency_us < -1:
            raise ValueError(f'cpu_dma_latency_us must be an int >= -1, got {latency_us!r}')
        self.latency_us = latency_us
        self.path = path
        self.held = False
        self.reason = ''
        self._fd = None
        if latency_us < 0:
            return
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CLOEXEC)
        except OSError as exc:
            self.reason = f'{path}: {exc.strerror}'
            return
        try:
            # the device takes a binary s32 (a text value with a newline works too)
            os.write(fd, struct.pack('=i', latency_us))
        except OSError as exc:
            os.close(fd)
            self.reason = f'{path}: {exc.strerror}'
            return
        self._fd = fd
        self.held = True

    def describe(self) -> str:
        """One line for logs and diagnostics."""
        if self.latency_us < 0:
            return 'not requested'
        if self.held:
            return f'held at {self.latency_us} µs ({self.path})'
        return f'{self.latency_us} µs requested, refused: {self.reason}'

    def summary(self) -> dict:
        """``requested_us``, ``held``, ``reason`` (run summaries)."""
        return {'requested_us': self.latency_us, 'held': self.held, 'reason': self.reason}

    def release(self) -> None:
        """Drop the request (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            self.held = False
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> 'CpuDmaLatency':
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def yield_cpu_to_the_loop() -> str:
    """Put this process at the lowest CPU priority, so that on a busy host it never takes a CPU from the loop.

    ``SCHED_IDLE`` (Linux: runs only on a CPU nothing else wants), else ``nice`` 19, for every thread
    the process has (``/proc/self/task``; threads started later inherit it from the one that starts
    them). Call it once the process is up: its start-up at SCHED_IDLE beside a CPU-bound job took
    longer than 30 s. Returns what was set (``'SCHED_IDLE'``, ``'nice 19'``) or ``''`` when neither
    could be.
    """
    try:
        tids = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        tids = [0]
    try:
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        return 'SCHED_IDLE'
    except (AttributeError, OSError):
        pass
    try:
        for tid in tids:
            os.setpriority(os.PRIO_PROCESS, tid, 19)
        return 'nice 19'
    except OSError:
        return ''

