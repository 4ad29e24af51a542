"""The realtime helpers of rfpt_common.realtime: the PM QoS CPU-latency request (cpu_dma_latency_us)."""
from __future__ import annotations

import os
import struct

import pytest

pytestmark = pytest.mark.unit

from rfpt_common.realtime import CPU_DMA_LATENCY_PATH, CPU_DMA_LATENCY_PARAM, CpuDmaLatency


def _device_value() -> int:
    """The kernel's current aggregate CPU-latency target [µs] (reading the device gives it)."""
    with open(CPU_DMA_LATENCY_PATH, 'rb') as fh:
        return struct.unpack('=i', fh.read(4))[0]


def test_the_request_is_written_as_the_binary_s32_the_device_takes_and_released(tmp_path):
    path = tmp_path / 'qos'
    path.write_bytes(b'')
    req = CpuDmaLatency(25, path=str(path))
    assert req.held and req.reason == '' and req.describe().startswith('held at 25 µs')
    assert path.read_bytes() == struct.pack('=i', 25)
    req.release()
    req.release()   # idempotent
    assert not req.held and req.summary() == {'requested_us': 25, 'held': False, 'reason': ''}


def test_nothing_is_opened_when_not_requested(tmp_path):
    req = CpuDmaLatency(-1, path=str(tmp_path / 'never-created'))
    assert not req.held and req.describe() == 'not requested'
    assert not (tmp_path / 'never-created').exists()


def test_a_refused_request_says_why_and_the_caller_goes_on(tmp_path):
    req = CpuDmaLatency(0, path=str(tmp_path / 'no-such-dir' / 'cpu_dma_latency'))
    assert not req.held and 'No such file' in req.reason
    assert 'refused' in req.describe() and req.summary()['requested_us'] == 0
    req.release()   # nothing to release: no error


@pytest.mark.parametrize('bad', [-2, True, 1.5, '0'])
def test_bad_values_are_refused(bad):
    with pytest.raises(ValueError):
        CpuDmaLatency(bad)
    if not isinstance(bad, str):   # the parameter's range agrees (strings are parsed there)
        with pytest.raises(ValueError):
            CPU_DMA_LATENCY_PARAM.coerce(bad)


@pytest.mark.skipif(not os.access(CPU_DMA_LATENCY_PATH, os.W_OK), reason=f'{CPU_DMA_LATENCY_PATH} not writable here')
def test_the_kernel_applies_the_request_while_it_is_held():
    with CpuDmaLatency(0) as req:
        assert req.held
        assert _device_value() == 0
    # released: the target is whatever the other requests on the machine make it (none: the default)
    assert not req.held


def test_yielding_the_cpu_lowers_every_thread_already_running_and_those_started_later():
    """``yield_cpu_to_the_loop`` after start-up: the threads that exist (DDS's, the server's) and
    the ones they start later all run at SCHED_IDLE (in a child process: pytest keeps its priority)."""
    import subprocess
    import sys
    code = '''
import os, threading, time
from rfpt_common.realtime import yield_cpu_to_the_loop
ready, go = threading.Event(), threading.Event()
later = {}
def worker():
    ready.set(); go.wait()
    t = threading.Thread(target=lambda: later.setdefault('tid', threading.get_native_id()) and time.sleep(0.2))
    t.start(); time.sleep(0.1)
    later['policy'] = os.sched_getscheduler(later['tid'])
    t.join()
t = threading.Thread(target=worker); t.start(); ready.wait()
print(yield_cpu_to_the_loop())
print(sorted({os.sched_getscheduler(int(tid)) for tid in os.listdir('/proc/self/task')}))
go.set(); t.join()
print(later['policy'])
'''
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60, check=True).stdout.split('\n')
    assert out[0] == 'SCHED_IDLE', out
    assert out[1] == str([os.SCHED_IDLE]) and out[2] == str(os.SCHED_IDLE), out
