"""The firmware core on an emulated Cortex-M7: images built by ``scripts/test-firmware-qemu.sh --build``
(firmware/qemu, QEMU's mps2-an500) and run under qemu-system-arm with semihosting.

``scripts/test.sh`` runs the whole suite there (``scripts/test-firmware-qemu.sh``); these tests check what
that command relies on: an image's exit status and output reach the host, the vector tests pass on the
M7, and fuzz corpora other than the one the script runs give the host build's counters byte for byte.
"""
from __future__ import annotations

import pathlib
import re
import subprocess

import pytest

pytestmark = pytest.mark.install

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'test-firmware-qemu.sh'
QEMU_OUT = ROOT / 'build' / 'firmware-qemu'
HOST_OUT = ROOT / 'build' / 'firmware-host'


@pytest.fixture(scope='module')
def images():
    proc = subprocess.run([str(SCRIPT), '--build'], capture_output=True, text=True, timeout=900)
    if proc.returncode == 77:
        pytest.skip(proc.stderr.strip().splitlines()[-1])
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    host = subprocess.run([str(ROOT / 'scripts' / 'build-firmware-host.sh')], capture_output=True, text=True,
                          timeout=900)
    assert host.returncode == 0, host.stdout[-4000:] + host.stderr[-4000:]
    return QEMU_OUT


def on_m7(elf: pathlib.Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(SCRIPT), '--run', str(elf), *args], capture_output=True, text=True, timeout=600)


def counters(output: str) -> list[str]:
    """The fuzz run's lines that are the same on every machine (all but the timing line)."""
    return [ln for ln in output.splitlines() if not ln.startswith('  time:')]


def test_the_vector_tests_pass_on_the_m7(images):
    proc = on_m7(images / 'fw_tests.elf', '--test-case=Vectors.*')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = re.search(r'test cases:\s+(\d+) \|\s+(\d+) passed \|\s+0 failed', proc.stdout)
    assert m and m.group(1) == m.group(2) and int(m.group(1)) >= 7, proc.stdout


@pytest.mark.parametrize('frames, seed', [(3000, 2), (3000, 3)])
def test_other_fuzz_corpora_give_the_host_builds_counters(images, frames, seed):
    m7 = on_m7(images / 'fuzz_parser.elf', str(frames), str(seed))
    host = subprocess.run([str(HOST_OUT / 'fuzz_parser'), str(frames), str(seed)], capture_output=True,
                          text=True, timeout=120)
    assert m7.returncode == 0 and host.returncode == 0, m7.stdout + m7.stderr + host.stdout
    assert counters(m7.stdout) == counters(host.stdout)
    assert f'{frames} frames' in m7.stdout and m7.stdout.rstrip().endswith('OK')


def test_a_failing_run_reaches_the_host_as_its_exit_status(images):
    # no frames: the fuzzer calls the run degenerate and returns 1; the M7's exit status is QEMU's
    proc = on_m7(images / 'fuzz_parser.elf', '0')
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert 'FAILED: degenerate run' in proc.stdout


def test_the_controller_core_on_the_m7_agrees_with_the_host_core(images, tmp_path):
    vec = ROOT / 'test' / 'vectors' / 'native_vectors'
    ref = tmp_path / 'host.f64'
    host = subprocess.run([str(HOST_OUT / 'ctrl_vectors'), f'{vec}.json', f'{vec}.f64', '--write', str(ref)],
                          capture_output=True, text=True, timeout=120)
    assert host.returncode == 0, host.stdout + host.stderr
    m7 = on_m7(images / 'ctrl_vectors.elf', f'{vec}.json', f'{vec}.f64', '--compare', str(ref))
    assert m7.returncode == 0, m7.stdout + m7.stderr
    m = re.search(r'(\d+) values compared, (\d+) not bit-identical, worst relative difference (\S+)', m7.stdout)
    # measured: 5584200 values, 270511 not bit-identical (newlib's libm rounds some results differently
    # from glibc's: the trajectory's q^N at step 1570, for one), worst 2.59e-10
    assert m and int(m.group(1)) > 5_000_000 and float(m.group(3)) <= 1e-9, m7.stdout
    assert m7.stdout.rstrip().endswith('ctrl_vectors: OK')


@pytest.mark.parametrize('archive', ['librfpt_ctrl_core.a', 'librfpt_fw_core.a'])
def test_the_cores_in_the_image_need_no_heap_and_no_exceptions(images, archive):
    # the controller and firmware cores as the images link them: no malloc, operator new or throw
    proc = subprocess.run(['arm-none-eabi-nm', '-u', str(images / archive)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    undefined = {ln.split()[-1] for ln in proc.stdout.splitlines() if ln.strip().startswith('U ')}
    assert 'rfpt_ctrl_step' in undefined or archive == 'librfpt_ctrl_core.a'
    heap = {s for s in undefined if s in ('malloc', 'calloc', 'realloc', 'free', '_Znwj', '_Znaj', '_Znwm',
                                           '__cxa_allocate_exception', '__cxa_throw', '_sbrk')}
    assert not heap, heap
