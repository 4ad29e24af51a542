"""Gear motor + H-bridge + friction + spring (eq 29) + encoder: the nominal plant of DESIGN.md §3.

Plain Python (no numpy in the hot loop, no rclpy). One :meth:`GearMotorPlant.step` is one sample
period with the command held constant (zero-order hold) and the mechanics integrated in substeps.
"""
from __future__ import annotations

import math
import random
from typing import Any, Mapping

from .params import PLANT_PARAMS


def h_bridge_voltage(pwm: float, supply_v: float, pwm_max: float, dead_zone_pwm: float) -> float:
    """Terminal voltage of the H-bridge for a (clamped, integer) PWM command.

    .. math:: V = \\mathrm{sign}(u)\\,V_s\\,\\frac{\\max(|u| - u_{dz}, 0)}{u_{max} - u_{dz}}

    In the dead zone (:math:`|u| \\le u_{dz}`) the bridge drives 0 V across the armature (low-side
    short: back-EMF current still brakes the motor).
    """
    mag = abs(pwm)
    if mag <= dead_zone_pwm:
        return 0.0
    v = supply_v * (mag - dead_zone_pwm) / (pwm_max - dead_zone_pwm)
    return v if pwm > 0.0 else -v


def spring_torque_nm(q_rad: float, stiffness_n_per_m: float, lever_m: float, mount_m: float,
                     rest_m: float) -> float:
    """Static part of the spring load torque, eq 29.

    .. math:: \\tau_{spring}(q) = D_s l_e l_t \\sin q
              \\left(1 - \\frac{l_{r0}}{\\sqrt{l_e^2 + l_t^2 - 2 l_e l_t \\cos q}}\\right)

    (the :math:`\\theta_w \\ddot q` part of eq 29 is added to the shaft inertia).
    """
    length = math.sqrt(lever_m * lever_m + mount_m * mount_m - 2.0 * lever_m * mount_m * math.cos(q_rad))
    # eq 29 without the coupling inertia term
    return stiffness_n_per_m * lever_m * mount_m * math.sin(q_rad) * (1.0 - rest_m / length)


def friction_torque_nm(omega_rad_s: float, coulomb_nm: float, static_nm: float, stribeck_rad_s: float,
                       viscous_nm_s: float) -> float:
    """Stribeck + viscous friction of a sliding shaft.

    .. math:: \\tau_f(\\omega) = \\mathrm{sign}(\\omega)\\left(\\tau_c + (\\tau_s - \\tau_c)
              e^{-(\\omega/v_s)^2}\\right) + b\\,\\omega
    """
    r = omega_rad_s / stribeck_rad_s
    mag = coulomb_nm + (static_nm - coulomb_nm) * math.exp(-r * r)
    return (mag if omega_rad_s > 0.0 else -mag) + viscous_nm_s * omega_rad_s


class GearMotorPlant:
    """DC gear motor driven by an H-bridge, with Karnopp stick-slip friction, spring and encoder.

    Mechanics, output-shaft referred, per substep of length h:

    .. math::
        i = \\frac{V - k_e\\omega}{R},\\qquad
        (J + \\theta_w)\\dot\\omega = k_t i - b\\omega - \\tau_{spring}(q) - \\tau_{c/s}(\\omega)

    Karnopp: while :math:`|\\omega|` is inside the stick band (or crosses zero in a substep) and the
    drive torque :math:`|k_t i - \\tau_{spring}|` does not exceed :math:`\\tau_s`, the shaft sticks
    (ω = 0); otherwise it breaks away against :math:`\\tau_s`. Velocity is integrated first and
    position with the new velocity (semi-implicit Euler).

    Parameters
    ----------
    params : mapping, optional
        Plant parameters (see :data:`rfpt_sim.params.PLANT_PARAMS`); validated, defaults nominal.
    """

    def __init__(self, params: Mapping[str, Any] | None = None):
        self.params = PLANT_PARAMS.validate(params or {})
        self.reset()

    def set_params(self, changes: Mapping[str, Any]) -> dict:
        """Validated change of plant parameters, applied from the next step (state kept).

        Raises
        ------
        rfpt_controller.paramspec.ParamError
            A bad value or a read-only parameter; nothing is changed.
        """
        from rfpt_controller.paramspec import ParamError

        for name in changes:
            if name in PLANT_PARAMS and PLANT_PARAMS[name].read_only:
                raise ParamError(name, 'read-only (structural); set it at start-up')
        self.params = PLANT_PARAMS.validate(changes, base=self.params)
        self._configure()
        return self.params

    def reset(self, q0_rad: float | None = None, omega0_rad_s: float | None = None) -> None:
        """Back to the initial state (``initial_position_rad`` unless given), command 0."""
        p = self.params
        self.dt_s = p['dt_s']
        self.q_rad = p['initial_position_rad'] if q0_rad is None else float(q0_rad)
        self.omega_rad_s = p['initial_velocity_rad_s'] if omega0_rad_s is None else float(omega0_rad_s)
        self.applied_pwm = 0.0
        self.voltage_v = 0.0
        self.current_a = 0.0
        self.stuck = False
        self.t_s = 0.0
        self.steps = 0
        self._cpr = p['encoder_counts_per_rev']
        self._rad_per_count = 2.0 * math.pi / self._cpr
        # encoder zero at power-up is the initial position: counts are relative, positions absolute
        self._count_offset = math.floor(self.q_rad / self._rad_per_count + 1e-9)
        self._configure()
        # modelled command latency (command_latency_s, command_latency_jitter_s)
        self._rng = random.Random(self.params['command_latency_seed'])
        self._pending = []      # (arrival time [s], sequence number, pwm) of commands in flight
        self._seq_sent = 0
        self._held = (0, 0.0)   # (sequence number, pwm) of the command in force

    def _configure(self) -> None:
        p = self.params
        spring = p['spring_enabled']
        l_e, l_t = p['spring_lever_m'], p['spring_mount_distance_m']
        inertia = p['inertia_kg_m2'] + (p['coupling_inertia_kg_m2'] if spring else 0.0)
        h = self.dt_s / p['substeps']
        self._latency_s = p['command_latency_s']
        self._jitter_s = p['command_latency_jitter_s']
        # constants of the substep loop, read once (a dict lookup each per step cost ~0.6 µs)
        self._consts = (p['supply_voltage_v'], p['pwm_max'], p['dead_zone_pwm'], h, p['resistance_ohm'],
                        p['back_emf_v_s_per_rad'], p['torque_constant_nm_per_a'], p['viscous_friction_nm_s_per_rad'],
                        p['coulomb_friction_nm'], p['static_friction_nm'], 1.0 / p['stribeck_velocity_rad_s'],
                        p['stick_velocity_rad_s'], spring, h / inertia,
                        p['spring_stiffness_n_per_m'] * l_e * l_t, p['spring_rest_length_m'],
                        l_e * l_e + l_t * l_t, 2.0 * l_e * l_t,
                        p['static_friction_nm'] - p['coulomb_friction_nm'])

    def apply_pwm(self, pwm: float) -> float:
        """What the MCU and H-bridge make of a command: non-finite → 0, clamp, integer rounding."""
        p = self.params
        if not math.isfinite(pwm):
            return 0.0
        lim = p['pwm_max']
        pwm = lim if pwm > lim else (-lim if pwm < -lim else pwm)
        if p['pwm_integer']:
            pwm = float(int(pwm + 0.5) if pwm >= 0.0 else -int(-pwm + 0.5))
        return pwm

    def step(self, pwm: float) -> None:
        """Advance one sample period with the command ``pwm`` answering the current measurement.

        With ``command_latency_s`` = 0 (and no jitter) the command is held over the whole period
        (zero-order hold). Otherwise it acts from its arrival, :meth:`_step_delayed`.
        """
        if self._latency_s > 0.0 or self._jitter_s > 0.0:
            self._step_delayed(pwm)
            return
        u = self.apply_pwm(pwm)
        self.applied_pwm = u
        self._integrate(u, self.params['substeps'])
        self.steps += 1
        self.t_s = self.steps * self.dt_s

    def step_switching(self, pwm_before: float, pwm_after: float, switch_fraction: float) -> None:
        """Advance one sample period in which the command changed part-way through.

        Models a plant side that applies a command the moment it arrives (as an MCU does): the
        first ``switch_fraction`` of the period runs on ``pwm_before``, the rest on ``pwm_after``
        (rounded to whole substeps). :attr:`applied_pwm` is then the time-weighted mean.
        """
        n = self.params['substeps']
        f = 0.0 if not switch_fraction > 0.0 else (1.0 if switch_fraction > 1.0 else switch_fraction)
        n_before = int(round(f * n))
        u0, u1 = self.apply_pwm(pwm_before), self.apply_pwm(pwm_after)
        if n_before:
            self._integrate(u0, n_before)
        if n - n_before:
            self._integrate(u1, n - n_before)
        self.applied_pwm = (u0 * n_before + u1 * (n - n_before)) / n
        self.steps += 1
        self.t_s = self.steps * self.dt_s

    def _step_delayed(self, pwm: float) -> None:
        """One period with the commands acting from their (modelled) arrival.

        The command answering the measurement at the start of this period arrives after
        L = max(command_latency_s + σ·N(0, 1), 0) (σ = ``command_latency_jitter_s``, seeded; L may
        exceed a period); each arrival takes effect at the nearest substep and holds until a newer
        command arrives; a command arriving after a newer one is dropped. Before the first arrival
        the plant holds 0 (nothing was commanded before the start).
        """
        n = self.params['substeps']
        dt = self.dt_s
        t0 = self.steps * dt
        self._seq_sent += 1
        lat = self._latency_s + (self._jitter_s * self._rng.gauss(0.0, 1.0) if self._jitter_s > 0.0 else 0.0)
        self._pending.append((t0 + (lat if lat > 0.0 else 0.0), self._seq_sent, pwm))
        # substep index at which each command in flight lands (n or more: not in this period)
        events = sorted((max(int(round((a - t0) / dt * n)), 0), seq, u) for a, seq, u in self._pending)
        self._pending = [(a, seq, u) for a, seq, u in self._pending if int(round((a - t0) / dt * n)) >= n]
        seq_held, u_held = self._held
        total = 0.0
        i = 0
        for idx, seq, u in events:
            if idx >= n:
                break
            if seq <= seq_held:
                continue              # overtaken by a newer command: dropped
            if idx > i:
                u_app = self.apply_pwm(u_held)
                self._integrate(u_app, idx - i)
                total += u_app * (idx - i)
                i = idx
            seq_held, u_held = seq, u
        if i < n:
            u_app = self.apply_pwm(u_held)
            self._integrate(u_app, n - i)
            total += u_app * (n - i)
        self._held = (seq_held, u_held)
        self.applied_pwm = total / n
        self.steps += 1
        self.t_s = self.steps * dt

    def _integrate(self, u: float, n: int) -> None:
        """``n`` substeps of dt/substeps with the (sanitised) PWM ``u`` held."""
        (supply_v, pwm_max, dead_zone, h, r_ohm, k_e, k_t, b, tau_c, tau_s, inv_vs, w_stick, spring, inv_j_h,
         k_spring, l_r0, l2, l2x, dc) = self._consts
        v = h_bridge_voltage(u, supply_v, pwm_max, dead_zone)
        self.voltage_v = v
        q, w = self.q_rad, self.omega_rad_s
        stuck = False
        cos, sin, sqrt, exp = math.cos, math.sin, math.sqrt, math.exp
        for _ in range(n):
            # i = (V - k_e ω) / R;  drive torque = k_t i - τ_spring(q)
            tau_drive = k_t * (v - k_e * w) / r_ohm
            if spring:
                # eq 29 (static part)
                tau_drive -= k_spring * sin(q) * (1.0 - l_r0 / sqrt(l2 - l2x * cos(q)))
            if -w_stick < w < w_stick:
                if -tau_s <= tau_drive <= tau_s:
                    # Karnopp: stuck, friction balances the drive torque
                    w = 0.0
                    stuck = True
                    continue
                # break-away against static friction
                tau_net = tau_drive - (tau_s if tau_drive > 0.0 else -tau_s) - b * w
            else:
                r = w * inv_vs
                r2 = r * r
                # Stribeck term; beyond |ω| = 6 v_s it is below e^-36 ≈ 2e-16 of τ_s - τ_c: skip the exp
                mag = tau_c + dc * exp(-r2) if r2 < 36.0 else tau_c
                tau_net = tau_drive - (mag if w > 0.0 else -mag) - b * w
            w_new = w + tau_net * inv_j_h
            if (w > 0.0 and w_new < 0.0) or (w < 0.0 and w_new > 0.0):
                # velocity reversal inside a substep: friction would reverse too; stop at zero
                w_new = 0.0
            w = w_new
            q += w * h
            stuck = False
        self.q_rad, self.omega_rad_s = q, w
        self.stuck = stuck
        self.current_a = (v - k_e * w) / r_ohm

    def encoder_counts(self) -> int:
        """Quadrature count since power-up: floor(q·cpr/2π) relative to the initial position."""
        return math.floor(self.q_rad / self._rad_per_count + 1e-9) - self._count_offset

    def measured_position_rad(self) -> float:
        """Position the controller sees: encoder counts × 2π/cpr plus the known initial position."""
        return (self.encoder_counts() + self._count_offset) * self._rad_per_count
