"""Run the bridge and the emulated board as child processes (``rfpt-run --plant serial|emulator``, tests,
docs/BENCH.md).

Plain Python, no rclpy: the command lines are built and validated here; the bridge child imports rclpy.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import List, Mapping, Optional, Sequence

from rfpt_sim.params import PLANT_PARAMS

from rfpt_bridge.bridge_params import BRIDGE_PARAMS

__all__ = ['bridge_values', 'bridge_command', 'start_bridge_process', 'emulator_command', 'wait_for_port', 'start_emulator_process']


def _param_text(value: object) -> str:
    """A coerced parameter value as command-line text: bools as ``true``/``false``, floats exactly (repr)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def bridge_values(port: str, params: Optional[Mapping[str, object]] = None) -> dict:
    """``params`` and ``port`` validated against ``BRIDGE_PARAMS`` and coerced to the spec's types
    (a numpy scalar becomes a float); only the names given.

    Raises
    ------
    ParamError
        If a parameter is invalid.
    """
    values = dict(params or {})
    values['port'] = port
    coerced = BRIDGE_PARAMS.validate(values)
    return {name: coerced[name] for name in values}


def bridge_command(port: str, params: Optional[Mapping[str, object]] = None,
                   extra_args: Sequence[str] = ()) -> List[str]:
    """argv running the bridge in a child process with this interpreter.

    Parameters
    ----------
    port : str
        Serial port path (``/dev/serial/by-id/...`` or the emulator's link path).
    params : mapping, optional
        More bridge parameters (``BRIDGE_PARAMS`` names), validated here, passed as
        ``--ros-args -p name:=value``.
    extra_args : sequence of str
        Appended after the parameters (e.g. ``['-r', '__ns:=/bench']``; still inside
        ``--ros-args``).

    Returns
    -------
    list of str
        The command line.

    Raises
    ------
    ParamError
        If a parameter is invalid.
    """
    coerced = bridge_values(port, params)
    cmd = [sys.executable, '-m', 'rfpt_bridge.bridge_node', '--ros-args']
    for name, value in coerced.items():
        text = "''" if value == '' else _param_text(value)  # an empty string must stay a string
        cmd += ['-p', f'{name}:={text}']
    cmd += [str(a) for a in extra_args]
    return cmd


def start_bridge_process(port: str, params: Optional[Mapping[str, object]] = None,
                         extra_args: Sequence[str] = (), **popen_kwargs) -> subprocess.Popen:
    """Start ``rfpt-bridge`` as a child process (see :func:`bridge_command`).

    Returns
    -------
    subprocess.Popen
        The bridge; stop it with ``send_signal(SIGINT)`` or ``terminate()`` (it disarms the board,
        writes ``summary_file`` and exits).
    """
    return subprocess.Popen(bridge_command(port, params, extra_args), **popen_kwargs)


def emulator_command(plant_overrides: Optional[Mapping[str, object]] = None,
                     link_path: Optional[str] = None,
                     extra_args: Sequence[str] = ()) -> List[str]:
    """argv that runs the emulator in a child process with this interpreter.

    Parameters
    ----------
    plant_overrides : mapping, optional
        Plant parameters (validated here, passed as ``--set NAME=VALUE``).
    link_path : str, optional
        ``--link`` path.
    extra_args : sequence of str
        More CLI flags (fault injection, ``--seconds`` ...).

    Returns
    -------
    list of str
        The command line.

    Raises
    ------
    ParamError
        If a plant override is invalid.
    """
    overrides = dict(plant_overrides or {})
    coerced = PLANT_PARAMS.validate(overrides)  # the spec's types (a numpy scalar becomes a float)
    cmd = [sys.executable, '-m', 'rfpt_bridge.emulator']
    if link_path:
        cmd += ['--link', str(link_path)]
    for name in overrides:
        cmd += ['--set', f'{name}={_param_text(coerced[name])}']
    cmd += [str(a) for a in extra_args]
    return cmd


def wait_for_port(link_path: str, timeout_s: float = 10.0,
                  proc: Optional[subprocess.Popen] = None) -> str:
    """Wait until ``link_path`` resolves to a live pseudo-terminal.

    Parameters
    ----------
    link_path : str
        The emulator's ``--link`` path.
    timeout_s : float
        Give up after this long.
    proc : subprocess.Popen, optional
        The emulator process; its death ends the wait early.

    Returns
    -------
    str
        The slave path the link points to.

    Raises
    ------
    RuntimeError
        If the process exited or the timeout passed.
    """
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f'emulator exited with code {proc.returncode} before its port came up')
        if os.path.exists(link_path):
            return os.path.realpath(link_path)
        time.sleep(0.01)
    raise RuntimeError(f'emulator port {link_path} did not appear within {timeout_s} s')


def start_emulator_process(plant_overrides: Optional[Mapping[str, object]], link_path: str,
                           extra_args: Sequence[str] = (), *, wait_s: float = 10.0,
                           **popen_kwargs) -> subprocess.Popen:
    """Start ``rfpt-emulator`` as a child process serving ``link_path``.

    Parameters
    ----------
    plant_overrides : mapping or None
        Plant parameters (``rfpt_sim.params.PLANT_PARAMS`` names), e.g. ``{'spring_enabled': True}``.
    link_path : str
        Symlink the emulator keeps pointing at its pseudo-terminal; give it to the bridge as
        ``--ros-args -p port:=<link_path>``. A stale file there is replaced.
    extra_args : sequence of str
        More emulator flags (``--corrupt-p 1e-3``, ``--seconds 30`` ...).
    wait_s : float, keyword
        Wait up to this long for the port to come up (0: return at once).
    **popen_kwargs
        Passed to :class:`subprocess.Popen` (e.g. ``stdout=subprocess.DEVNULL``).

    Returns
    -------
    subprocess.Popen
        The running emulator. Stop it with ``terminate()`` (SIGTERM: prints its summary, exits 0).

    Raises
    ------
    ParamError
        If a plant override is invalid (before anything is started).
    RuntimeError
        If the port does not come up within ``wait_s`` (the process is killed).
    """
    cmd = emulator_command(plant_overrides, link_path, extra_args)
    proc = subprocess.Popen(cmd, **popen_kwargs)
    if wait_s > 0:
        try:
            wait_for_port(link_path, wait_s, proc)
        except RuntimeError:
            proc.kill()
            proc.wait(timeout=5.0)
            raise
    return proc
