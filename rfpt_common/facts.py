"""Physical and wiring facts of the testbench, declared once and shared by the parameter tables.

The controller, plant, simulator-node and bridge tables (``rfpt_controller/params.py``,
``rfpt_sim/params.py``, ``rfpt_bridge/bridge_params.py``) take these values as their defaults, so
the encoder resolution, the start position and the joint name cannot drift apart between the
simulated and the real bench. Plain Python.
"""
import math

#: Control / sample period δt [s] (the paper's filter constants fix it at 1 ms).
DT_S = 1e-3
#: Quadrature counts per output revolution of the FIT0185: 16 PPR × 131 (gear) × 4 (quadrature).
ENCODER_COUNTS_PER_REV = 16 * 131 * 4
#: Amplitude A_t of the paper's trajectory q^N = A_t cos(2π·0.1·t) (eq 34) [rad]; a run starts on the
#: trajectory, so it is also the start position q(0) of the plant and of the bridge's encoder count 0.
TRAJECTORY_AMPLITUDE_RAD = 4.0 * math.pi
#: The joint's name in ``joint_states`` and ``rfpt/command``.
JOINT_NAME = 'motor'
