"""``rfpt-bridge-controller``: the serial bridge and the controller as two nodes of one process.

On the bench the loop is board → USB serial → bridge → controller → bridge → serial → board. With
the bridge and the controller in separate processes every sample crosses DDS twice and wakes two
more threads (the controller's loop thread, the bridge's command thread) on its way back: on this
project's machine a command acted 0.72–0.79 of a period after its telemetry left the emulated
board, and 0.32–0.38 with this process (the controller's delay estimate; docs/TIMING.md). Here
the bridge's serial reader thread decodes the telemetry frame, hands the sample to the controller
core in the same thread, and writes the CMD frame at once; only then are the joint state, the command, the reference and the internals published, so
recording, plots and ``rfpt-run`` see the same topics as with two processes. This is the layout of
ros2_control, whose controller manager calls the hardware's ``read()``, the controllers'
``update()`` and the hardware's ``write()`` in one realtime thread.

The two nodes keep their own names, parameters, services and diagnostics: ``/bridge`` (managed:
configure, activate, ``~/arm``, ...; docs/BENCH.md) and ``/controller`` (``~/enable``, ``~/reset``,
runtime retuning; docs/PARAMETERS.md). Both read the same ``--ros-args``: each takes its own
section of a parameter file (``config/bridge.yaml`` and ``config/controller.yaml`` together), a
``-p name:=value`` goes to whichever node declares ``name`` — to both where both do
(``joint_name``, ``pwm_limit``, ``diagnostics_period_s``, ``loop_trace_file``) — and
``-p bridge:name:=value`` or ``-p controller:name:=value`` to that node only. A name neither
declares is refused, as by every node here, and so are two different ``joint_name`` values (the
controller would refuse every sample).

The bridge applies every rule it applies to a command from ``rfpt/command`` (finite, within
``pwm_limit``, answering the newest telemetry of this session, not stale, link up;
:meth:`rfpt_bridge.bridge_node.BridgeNode.forward_command`), and the controller applies every rule
it applies to a ``joint_states`` message (joint name, stamp stream, plausibility;
:meth:`rfpt_controller.controller_node.ControllerNode.answer`). ``rfpt-run --plant serial|emulator``
runs this process unless ``--separate-controller``.

Run: ``rfpt-bridge-controller --ros-args --params-file config/bridge.yaml --params-file
config/controller.yaml -p port:=/dev/serial/by-id/usb-Teensyduino_...``
"""
from __future__ import annotations

import sys
from typing import List, Mapping, Optional, Sequence

from rfpt_bridge.bridge_params import BRIDGE_PARAMS
from rfpt_bridge.processes import bridge_values
from rfpt_common.paramspec import to_ros_params_yaml
from rfpt_controller.params import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS

__all__ = ['bridge_section_yaml', 'bridge_controller_command', 'main']


def bridge_section_yaml(port: str, params: Optional[Mapping[str, object]] = None) -> str:
    """The ``bridge`` section of a parameter file: the spec's defaults, ``port`` and ``params``.

    Raises
    ------
    ParamError
        If a parameter is invalid.
    """
    return to_ros_params_yaml('bridge', BRIDGE_PARAMS, dict(BRIDGE_PARAMS.defaults(), **bridge_values(port, params)))


def bridge_controller_command(params_files: Sequence[str], extra_args: Sequence[str] = ()) -> List[str]:
    """argv running this process with this interpreter, reading ``params_files`` (in order)."""
    cmd = [sys.executable, '-m', 'rfpt_tools.bridge_controller', '--ros-args']
    for path in params_files:
        cmd += ['--params-file', str(path)]
    return cmd + [str(a) for a in extra_args]


def _make_nodes():
    from rfpt_bridge.bridge_node import BridgeNode
    from rfpt_common.node_params import StartupParamError
    from rfpt_controller.controller_node import ControllerNode

    ctrl_names = CONTROLLER_PARAMS.names() + CONTROLLER_NODE_PARAMS.names()
    controller = ControllerNode(samples_from_topic=False, sibling_params=BRIDGE_PARAMS.names())
    try:
        bridge = BridgeNode(controller=controller, sibling_params=ctrl_names)
    except BaseException:
        controller.destroy_node()
        raise
    if bridge.joint_name != controller.joint_name:
        # the controller would refuse every sample (another joint's) and the board's watchdog trip
        bridge.shutdown()
        bridge.destroy_node()
        controller.destroy_node()
        raise StartupParamError(f"joint_name: the bridge publishes '{bridge.joint_name}', the controller "
                                f"answers '{controller.joint_name}' (one process: give both the same)")
    return bridge, controller


def _on_exit(bridge) -> None:
    from rfpt_bridge.bridge_node import disarm_at_exit
    from rfpt_controller.controller_node import report_at_exit

    disarm_at_exit(bridge)   # first: PWM 0 before anything else
    report_at_exit(bridge.controller)


def main(args=None):
    """Entry point of ``bridge_controller`` / ``rfpt-bridge-controller``; SIGINT/SIGTERM disarm and exit."""
    from rfpt_common.fast_loop import run_loop_node
    from rfpt_common.node_params import handle_help

    if handle_help(args, 'rfpt-bridge-controller', __doc__, (BRIDGE_PARAMS, CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS)):
        return 0
    return run_loop_node(_make_nodes, 'rfpt-bridge-controller', args, loop_subs=('command_sub', 'joint_state_sub'),
                         on_exit=_on_exit, sigterm_exits=True)


if __name__ == '__main__':
    raise SystemExit(main())
