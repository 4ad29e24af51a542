"""Small helpers the integration tests share (imported as ``helpers``: pytest puts test/ on sys.path)."""
from __future__ import annotations

import signal
import subprocess
import time


def wait_for(cond, timeout_s: float, what: str) -> None:
    """Poll ``cond()`` every 10 ms until it is true; AssertionError naming ``what`` after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')


def stop_process(proc, sig=signal.SIGINT, timeout_s: float = 10.0) -> str:
    """Stop a child this test started: ``sig``, then SIGKILL after ``timeout_s``; its piped output."""
    if proc is None:
        return ''
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.stdout.read() if proc.stdout else ''


def assert_family_below(family, index: str, bound: float, claim: str, measured: str, worst: bool = False) -> None:
    """Assert ``family``'s median (or worst member) of ``index`` is below ``bound``; the message names all.

    ``measured`` is the spread written next to the threshold when it was chosen (units as in the
    test), so a failure shows the claim, the threshold, today's spread and the spread it was set on.
    """
    value = family.worst(index) if worst else family.median(index)
    what = 'worst' if worst else 'median'
    assert value < bound, (f'{claim}: {what} {index} {value * 1e3:.3f} mrad is not below {bound * 1e3:.3f} mrad; '
                           f'{family.describe(index)}; measured when set: {measured}')


def copy_package_source(root, dst) -> None:
    """Copy the package's committed files (``git ls-files``, without ``test/``) to ``dst``: what a
    clone into a colcon workspace's ``src/`` holds (``firmware/`` included: setup.py builds the
    firmware host library from it)."""
    import pathlib
    import shutil

    root, dst = pathlib.Path(root), pathlib.Path(dst)
    files = subprocess.run(['git', 'ls-files'], cwd=root, capture_output=True, text=True, check=True).stdout.split()
    for rel in files:
        if rel.startswith('test/') or not (root / rel).is_file():
            continue
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, dst / rel)


class ColconInstall:
    """A colcon workspace built from the package's committed files (:func:`colcon_build`).

    Attributes: ``ws`` (the workspace: ``src/``, ``build/``, ``install/``, ``log/``), ``install_base``
    (``ws/install``: its ``setup.sh`` is what a user sources), ``prefix`` (``install/rfpt_testbench``,
    the package's prefix), ``site`` (its site-packages), ``output`` (what ``colcon build`` printed).
    """

    def __init__(self, ws, output: str):
        import pathlib

        self.ws = pathlib.Path(ws)
        self.install_base = self.ws / 'install'
        self.prefix = self.install_base / 'rfpt_testbench'
        self.site = next((self.prefix / 'lib').glob('python3*/site-packages'))
        self.output = output


#: What a test runner's environment carries and a user's shell does not (or must not, here): the
#: source tree's paths, and PYTHONDONTWRITEBYTECODE (with it setuptools warns that byte-compiling is off).
NOT_IN_A_USERS_SHELL = ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'RFPT_FW_LIB', 'VIRTUAL_ENV',
                        'PYTHONDONTWRITEBYTECODE')


def sourced_environment(*scripts) -> dict:
    """The environment of a shell after ``. script`` for each of ``scripts`` (in order, no arguments),
    started from this process's environment without :data:`NOT_IN_A_USERS_SHELL`."""
    import os

    clean = {k: v for k, v in os.environ.items() if k not in NOT_IN_A_USERS_SHELL}
    # the paths go in as arguments; each file is sourced with none, as when typed
    names = [f's{i}' for i in range(len(scripts))]
    line = (' '.join(f'{n}="${{{i + 1}}}"' for i, n in enumerate(names)) + '; set --; '
            + ' && '.join(f'. "${n}"' for n in names) + ' && env -0')
    out = subprocess.run(['bash', '-c', line, 'bash', *map(str, scripts)], env=clean, capture_output=True,
                         timeout=60)
    if out.returncode != 0:
        raise AssertionError(f'sourcing {scripts} failed: {out.stderr.decode(errors="replace")}')
    return dict(item.split('=', 1) for item in out.stdout.decode().split('\0') if '=' in item)


def colcon_build(root, ws) -> ColconInstall:
    """``colcon build`` in ``ws`` (a clone of ``root`` in ``ws/src/rfpt_testbench``), as a user runs it:
    after ``. scripts/ros2-env.sh`` (README, "As a ROS user"), the colcon of the venv."""
    import pathlib

    ws = pathlib.Path(ws)
    copy_package_source(root, ws / 'src' / 'rfpt_testbench')
    env = sourced_environment(pathlib.Path(root) / 'scripts' / 'ros2-env.sh')
    proc = subprocess.run(['colcon', 'build'], cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise AssertionError(f'colcon build failed ({proc.returncode}):\n{output[-4000:]}')
    return ColconInstall(ws, output)


def drive_board(offsets_us, pwms, plant_params=None, limits=None, board=None):
    """Drive a BoardEmulator over its real pseudo-terminal with given arrival times (no thread).

    ``plant_params``: the plant's overrides (default: the spring attached); ``limits``: the fields of
    a LIMITS sent after the HELLO (default: none, the board's defaults); ``board``: a dict that gets
    the LIMITS_ACK (``limits_ack``) and the emulator's summary (``summary``). Returns the decoded
    telemetry, the plant position and the plant's edge velocity (what the sim would publish) after
    each commanded tick.
    """
    import os
    import tty

    from rfpt_bridge import protocol
    from rfpt_bridge.board import BoardEmulator
    from rfpt_bridge.faults import FaultConfig

    params = {'spring_enabled': True} if plant_params is None else plant_params
    emu = BoardEmulator(params, faults=FaultConfig(seed=3), log=lambda _s: None)
    emu.port.open()
    host = os.open(emu.port.slave_name, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(host)
    hs, dec = protocol.HostSession(0x4242), protocol.FrameDecoder(protocol.Direction.TO_HOST)
    k = 0

    def send_at(wire, offset_us):
        os.write(host, wire)
        emu.service(offset_us, 0, 0.0)

    def tick():
        nonlocal k
        emu.tick_io(k * 1000, 0, 0.0)
        k += 1
        try:
            frames = dec.feed(os.read(host, 4096))
        except BlockingIOError:
            return []
        for f in frames:
            if isinstance(f, protocol.LimitsAck) and board is not None:
                board['limits_ack'] = f
        return [f for f in frames if isinstance(f, protocol.Telemetry)]

    try:
        tick()
        send_at(hs.hello(1), 100)
        tick()
        if limits is not None:
            send_at(hs.limits(**limits), 100)
            tick()
        send_at(hs.arm(), 200)
        (tlm,) = tick()
        out, positions, velocities = [], [], []
        for off, pwm in zip(offsets_us, pwms):
            send_at(hs.cmd(pwm, tlm.seq), off)
            (tlm,) = tick()
            out.append(tlm)
            positions.append(emu.plant.q_rad)
            velocities.append(emu.plant.edge_velocity_rad_s())
        if board is not None:
            board['summary'] = emu.summary()
        return out, positions, velocities
    finally:
        os.close(host)
        emu.port.close()
        emu.fw.close()


class LinkRig:
    """A :class:`SerialLink` on the pseudo-terminal of an in-process :class:`BoardEmulator` (no ROS).

    ``answer_pwm`` (when not None) is sent back for every telemetry frame from the reader thread, as a
    controller would; ``tlms`` holds ``(tlm, stamp_ns, arrival_ns)``, ``sessions`` the session ids,
    ``board_faults`` the ``(new_bits, tlm, stamp_ns)`` of each board trip the link reported.
    ``plant_params``: the emulated plant (default: the spring attached).
    """

    def __init__(self, tmp_path, board_kwargs=None, plant_params=None, **link_params):
        from rfpt_bridge.board import BoardEmulator
        from rfpt_bridge.bridge_params import BRIDGE_PARAMS
        from rfpt_bridge.serial_link import SerialLink

        self.link_path = str(tmp_path / 'tty')
        self.emu = BoardEmulator({'spring_enabled': True} if plant_params is None else plant_params,
                                 link_path=self.link_path, log=lambda _s: None, **(board_kwargs or {}))
        self.tlms, self.events, self.sessions, self.board_faults = [], [], [], []
        self.answer_pwm = None
        params = {'port': self.link_path, 'reconnect_backoff_min_s': 0.02, 'reconnect_backoff_max_s': 0.1,
                  'telemetry_lost_s': 2.0}
        params.update(link_params)
        self.link = SerialLink(BRIDGE_PARAMS.validate(params), self._on_tlm,
                               lambda text, level: self.events.append((level, text)),
                               on_session=self.sessions.append,
                               on_board_fault=lambda bits, tlm, stamp: self.board_faults.append((bits, tlm, stamp)))

    def _on_tlm(self, tlm, stamp_ns, arrival_ns):
        self.tlms.append((tlm, stamp_ns, arrival_ns))
        if self.answer_pwm is not None:
            self.link.send_cmd(self.answer_pwm, tlm.seq, tlm.session)

    def __enter__(self):
        self.emu.start()
        self.link.start()
        return self

    def __exit__(self, *exc):
        self.link.stop(disarm=True)
        self.emu.stop()
        self.emu.fw.close()


def apply_vector_event(ctrls, kind: str, arg) -> None:
    """One event of a shared controller vector case (``set``, ``enable`` or ``reset``) on each of ``ctrls``."""
    for c in ctrls:
        if kind == 'set':
            c.set_params(arg)
        elif kind == 'enable':
            c.enabled = arg
        else:
            c.reset()
