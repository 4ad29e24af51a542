"""Run the bridge as a child process (``rfpt-run --plant serial|emulator``, tests, docs/BENCH.md).

Plain Python, no rclpy: the command line is built and validated here, the child imports rclpy.
"""
from __future__ import annotations

import subprocess
import sys
from typing import List, Mapping, Optional, Sequence

from rfpt_bridge.bridge_params import BRIDGE_PARAMS

__all__ = ['bridge_command', 'start_bridge_process']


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
    values = dict(params or {})
    values['port'] = port
    BRIDGE_PARAMS.validate(values)
    cmd = [sys.executable, '-m', 'rfpt_bridge.bridge_node', '--ros-args']
    for name, value in values.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, str):
            text = value if value else "''"
        else:
            text = repr(value) if isinstance(value, float) else str(value)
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
