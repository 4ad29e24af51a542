"""The Markdown report of ``rfpt-bringup --report FILE``: each phase's verdict and a figure of it (no rclpy).

One figure per recorded phase (``FILE_<phase>.png`` beside the report): the shaft position from the
encoder count [rad] and the applied PWM over the phase's bench time,

.. math:: q_k = n_k\\,\\frac{2\\pi}{N_{cpr}},\\qquad t_k = k\\,\\Delta t

then the summary table of the fit. Each figure's caption names the command that regenerates it.
"""
from __future__ import annotations

import os
from typing import Mapping, Sequence

__all__ = ['write_report', 'phase_figure']


def phase_figure(path: str, rec, rad_per_count: float, caption: str) -> None:
    """The figure of one phase's recording: position and applied PWM over time."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    n = len(rec.counts)
    t_s = np.arange(1, n + 1) * rec.dt_s
    q0 = rec.counts[0] if n else 0
    fig, (ax_q, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(9.0, 4.8), constrained_layout=True)
    # q = (n - n_0) 2π / N_cpr
    ax_q.plot(t_s, (np.asarray(rec.counts, dtype=float) - q0) * rad_per_count, lw=0.8)
    ax_q.set_ylabel('position from start [rad]')
    ax_u.plot(t_s, rec.applied_pwm, lw=0.8, color='tab:red')
    ax_u.set_ylabel('applied PWM')
    ax_u.set_xlabel('bench time of the phase [s]')
    ax_q.set_title(f'{rec.name}: {caption}', fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(path: str, result: Sequence[Mapping], recordings: Sequence, rad_per_count: float,
                 command: str) -> list:
    """Write the Markdown report and its figures; returns the paths written.

    Parameters
    ----------
    path : str
        The report (``.md``); the figures go beside it as ``<stem>_<phase>.png``.
    result : sequence of dict
        The phases' verdicts (:func:`rfpt_tools.bringup.run_phases`).
    recordings : sequence of Recording
        What each driven phase recorded (:attr:`rfpt_tools.bringup_bench.SimBench.recorded`).
    rad_per_count : float
        2π / counts per revolution.
    command : str
        The command line that made the report (named under every figure).
    """
    from rfpt_tools.bringup_fit import format_table

    stem = os.path.splitext(path)[0]
    written = []
    lines = ['# Bring-up report', '', f'Made by `{command}`.', '', '| phase | verdict | reason |', '|---|---|---|']
    for r in result:
        lines.append(f"| {r['phase']} | {'ok' if r['passed'] else 'FAILED'} | {r['reason']} |")
    for rec in recordings:
        fig = f'{stem}_{rec.name}.png'
        phase_figure(fig, rec, rad_per_count, f'{len(rec.counts) * rec.dt_s:.2f} s')
        written.append(fig)
        lines += ['', f'## {rec.name}', '', f'![{rec.name}]({os.path.basename(fig)})', '',
                  f'Position and applied PWM of the {rec.name} phase; regenerate with `{command}`.']
    if result and result[-1]['phase'] == 'friction' and result[-1]['passed']:
        lines += ['', '## Fitted plant', '', '```', format_table(result[-1]['table']), '```']
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(lines) + '\n')
    return [path] + written


def write_recording(path: str, recordings: Sequence, rad_per_count: float, q0_rad: float,
                    overwrite: bool = False) -> int:
    """Record the bring-up as an MCAP file (the project's recorder, :class:`rfpt_record.mcap_writer.McapRecorder`).

    ``/joint_states`` once per sample of every driven phase, one after the other on one time line
    (bench time, ``ROS_TIME``): position :math:`q_k = q_0 + n_k 2\\pi/N_{cpr}` [rad], effort the PWM
    applied during the interval that ended at the sample (the columns ``rfpt-fit-plant`` reads). A
    metadata record ``rfpt_bringup`` names each phase's span of samples. Returns the messages written.

    Raises
    ------
    rfpt_record.mcap_writer.RecordingError
        The file cannot be written (it exists without ``overwrite``, no space, ...).
    """
    from rfpt_common.facts import JOINT_NAME
    from rfpt_record.mcap_format import LOG_TIME_CLOCK_ROS
    from rfpt_record.mcap_writer import McapRecorder

    n_msgs, spans = 0, {}
    with McapRecorder(path, overwrite=overwrite, fsync=False, log_time_clock=LOG_TIME_CLOCK_ROS) as rec:
        rec.add_channel('/joint_states', 'sensor_msgs/msg/JointState')
        for phase in recordings:
            dt_ns = int(round(phase.dt_s * 1e9))
            first = n_msgs
            for counts, pwm in zip(phase.counts, phase.applied_pwm):
                n_msgs += 1
                t_ns = n_msgs * dt_ns
                rec.write('/joint_states', t_ns, t_ns, {
                    'stamp_ns': t_ns, 'frame_id': '', 'name': [JOINT_NAME],
                    'position': [q0_rad + counts * rad_per_count], 'velocity': [], 'effort': [float(pwm)]})
            spans[phase.name] = f'{first + 1}-{n_msgs}'
        rec.add_metadata('rfpt_bringup', {f'samples_{name}': span for name, span in spans.items()})
    return n_msgs
