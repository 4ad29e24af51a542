"""``rfpt-run`` relays a failing child's own error line instead of only its exit code."""
import os
import subprocess
import sys

from rfpt_tools.run import child_error_line
import pytest

pytestmark = pytest.mark.unit



def test_child_error_line_picks_the_last_error(tmp_path):
    log = tmp_path / 'child.log'
    log.write_text('[INFO] [1.0] [bridge]: bridge up\n'
                   'rfpt-emulator: error: librfpt_fw.so not found: build it with ./scripts/build-firmware-host.sh\n'
                   'rfpt-emulator: summary {"ticks": 0}\n', encoding='utf-8')
    assert child_error_line(str(log)).startswith('rfpt-emulator: error: librfpt_fw.so not found')
    log.write_text('Traceback (most recent call last):\n  File "x.py", line 1, in <module>\n'
                   '    boom()\nValueError: bad value\n', encoding='utf-8')
    assert child_error_line(str(log)) == 'ValueError: bad value'
    log.write_text('all fine\n', encoding='utf-8')
    assert child_error_line(str(log)) == ''
    assert child_error_line(str(tmp_path / 'missing.log')) == ''


@pytest.mark.ros
def test_rfpt_run_relays_the_emulators_own_message(tmp_path):
    env = dict(os.environ, RFPT_FW_LIB=str(tmp_path / 'no' / 'librfpt_fw.so'))
    proc = subprocess.run([sys.executable, '-m', 'rfpt_tools.run', '--plant', 'emulator', '--mode', 'realtime',
                           '--seconds', '1', '--no-progress'], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    lines = [line for line in proc.stderr.splitlines() if line.startswith('rfpt-run: error:')]
    assert len(lines) == 1, proc.stderr
    assert 'emulator exited with code 2' in lines[0] and 'librfpt_fw.so' in lines[0] and 'not found' in lines[0]


@pytest.mark.parametrize('opts, why', [
    (dict(plant='sim', host_latency_ms=1.0), 'only with --plant emulator'),
    (dict(plant='emulator', mode='realtime', host_latency_ms=-1.0), 'must be in [0, 1000]'),
    (dict(plant='emulator', mode='realtime', host_latency_ms=float('nan')), 'must be in [0, 1000]'),
])
def test_a_host_latency_is_refused_where_it_means_nothing(opts, why):
    from rfpt_tools.run_bench import RunOptions

    with pytest.raises(ValueError, match=why.replace('[', r'\[').replace(']', r'\]')):
        RunOptions(**opts).checked(10.0)
    assert RunOptions(plant='emulator', mode='realtime', host_latency_ms=1.0).checked(10.0).host_latency_ms == 1.0
