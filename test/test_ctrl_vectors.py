"""The board-side equivalence harness (firmware/tests/ctrl_vectors.cpp) against the host's binding.

``ctrl_vectors`` steps the controller core over the shared open-loop input vectors
(test/vectors/native_vectors.*) with each case's events and records every step (command,
``rfpt_ctrl_view``, ``internal_values()``); ``scripts/test-firmware-qemu.sh`` compares its Cortex-M7
build with the host build's records. These tests tie the host records to what the node steps: the
records of the host build are the commands and state of :class:`NativeRfptController` (unsupervised,
the harness runs no block hook) bit for bit, and the comparison refuses a difference beyond 1e-9.
"""
from __future__ import annotations

import pathlib
import subprocess

import numpy as np
import pytest

from helpers import apply_vector_event
from rfpt_controller.native import NativeRfptController
from rfpt_tools import native_vectors

pytestmark = pytest.mark.unit

ROOT = pathlib.Path(__file__).resolve().parents[1]
HARNESS = ROOT / 'build' / 'firmware-host' / 'ctrl_vectors'
VECTORS = native_vectors.load()


@pytest.fixture(scope='module')
def records(tmp_path_factory):
    if not HARNESS.exists():
        pytest.skip(f'{HARNESS} is not built (scripts/build-firmware-host.sh)')
    out = tmp_path_factory.mktemp('ctrl') / 'host.f64'
    proc = subprocess.run([str(HARNESS), str(native_vectors.MANIFEST), str(native_vectors.DATA), '--write', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def test_the_host_records_are_the_bindings_steps(records):
    data = np.fromfile(records, dtype='<f8')
    at = 0
    for case in VECTORS['controller']:
        ctrl = NativeRfptController(case['controller'])
        ctrl.set_block_hook(None)
        events = {step: (kind, arg) for step, kind, arg in case['events']}
        cols = [case['data'][c].tolist() for c in native_vectors.CONTROLLER_COLUMNS]
        width = 1 + len(ctrl._v) + len(ctrl.internal_labels())
        got = data[at:at + width * case['steps']].reshape(case['steps'], width)
        at += width * case['steps']
        for k, row in enumerate(zip(*cols)):
            if k in events:
                apply_vector_event((ctrl,), *events[k])
            cmd = ctrl.step(*row)
            want = [cmd, *ctrl._v, *ctrl.internal_values()]
            assert np.array_equal(np.asarray(want), got[k], equal_nan=True), f"{case['name']} step {k}"
    assert at == data.size


def test_a_difference_beyond_1e9_is_refused(records, tmp_path):
    data = np.fromfile(records, dtype='<f8')
    # the first command of case 0 that is not 0 (deformation on), moved by 2e-9 relative
    ctrl = NativeRfptController(VECTORS['controller'][0]['controller'])
    width = 1 + len(ctrl._v) + len(ctrl.internal_labels())
    cmds = data[:width * VECTORS['controller'][0]['steps']:width]
    k = int(np.flatnonzero(np.abs(cmds) > 1.0)[0])
    bad = data.copy()
    bad[k * width] *= 1.0 + 2e-9
    ref = tmp_path / 'bad.f64'
    bad.tofile(ref)
    proc = subprocess.run([str(HARNESS), str(native_vectors.MANIFEST), str(native_vectors.DATA), '--compare', str(ref)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f's1_spring_off step {k} value 0 (command)' in proc.stdout
    assert '1 values beyond 1e-9 relative' in proc.stdout
