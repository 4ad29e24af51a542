"""Plant parameters: the nominal FIT0185-like gear motor of docs/DESIGN.md §3, one declaration each.

``python -m rfpt_tools.paramdocs --write-config`` regenerates ``config/*.yaml`` and
``docs/PARAMETERS.md`` from the specs; a test checks they are current.
"""
from __future__ import annotations


from rfpt_common.commander import AUTHORIZED_CONTROLLER_PARAM, node_names_check
from rfpt_common.facts import DT_S, ENCODER_COUNTS_PER_REV, JOINT_NAME, TRAJECTORY_AMPLITUDE_RAD
from rfpt_common.native import DEFAULT_ENGINE, ENGINES
from rfpt_common.paramspec import ParamSpec, ParamTable
from rfpt_common.realtime import CPU_DMA_LATENCY_PARAM

P = ParamSpec


def _check_dead_zone(v: dict) -> str | None:
    if v['dead_zone_pwm'] >= v['pwm_max']:
        return f"dead_zone_pwm: must be below pwm_max ({v['pwm_max']}), got {v['dead_zone_pwm']}"
    return None


def _check_friction(v: dict) -> str | None:
    if v['static_friction_nm'] < v['coulomb_friction_nm']:
        return (f"static_friction_nm: must be >= coulomb_friction_nm ({v['coulomb_friction_nm']}), "
                f"got {v['static_friction_nm']}")
    return None


def _check_output_side(v: dict) -> str | None:
    out = v['output_inertia_kg_m2'] + (v['coupling_inertia_kg_m2'] if v['spring_enabled'] else 0.0)
    if v['backlash_rad'] > 0.0 and not out > 0.0:
        return ('output_inertia_kg_m2: must be > 0 with backlash_rad > 0 (the output side needs a mass; '
                'with the spring the coupling inertia counts)')
    return None


PLANT_PARAMS = ParamTable('Gear-motor plant (rfpt_sim)', [
    P('dt_s', float, DT_S, 's', 'Sample period: one joint state and one zero-order-held command per step',
      min=1e-5, max=0.1, read_only=True),
    P('substeps', int, 10, '', 'Integration substeps of the mechanics per sample', min=1, max=1000),
    P('supply_voltage_v', float, 14.0, 'V', 'H-bridge supply voltage (calibrated: the paper\'s bench never saturates, '
      '12 V with the catalogue k_e would need 92 % duty at peak speed; docs/PLANT.md)', min=0.0, max=48.0,
      exclusive_min=True),
    P('resistance_ohm', float, 1.71, 'ohm', 'Armature resistance R (inductance neglected)', min=0.0,
      max=100.0, exclusive_min=True),
    P('back_emf_v_s_per_rad', float, 1.1, 'V*s/rad', 'Back-EMF constant k_e, output-shaft referred '
      '(catalogue 83 rpm at 12 V gives 1.31; calibrated to a unit 19 % faster, within the unit spread; docs/PLANT.md)',
      min=0.0, max=100.0),
    P('torque_constant_nm_per_a', float, 0.664, 'N*m/A', 'Torque constant k_t at the output shaft '
      '(gear efficiency ≈0.51 lumped in)', min=0.0, max=100.0),
    P('inertia_kg_m2', float, 0.0225, 'kg*m^2', 'Inertia on the motor/encoder side of the backlash, '
      'output-referred (mostly the rotor times the gear ratio squared; plausible 0.017-0.05)', min=0.0,
      max=10.0, exclusive_min=True),
    P('viscous_friction_nm_s_per_rad', float, 0.008, 'N*m*s/rad', 'Viscous friction b', min=0.0, max=10.0),
    P('coulomb_friction_nm', float, 0.29, 'N*m', 'Coulomb friction τ_c of motor and gearbox (no-load current 0.35-0.45 A × k_t)', min=0.0, max=10.0),
    P('static_friction_nm', float, 1.2, 'N*m', 'Static (break-away) friction τ_s (calibrated; gearboxes '
      'at rest break away at 1.5-5 τ_c)', min=0.0, max=10.0),
    P('load_friction_coefficient', float, 0.05, '', 'Load-dependent gear friction μ_L: Coulomb and static '
      'friction grow by μ_L·|load torque| (the spring, or the mesh torque beyond the backlash). A gear train '
      'of efficiency η under load loses about (1/η - 1) of the torque it transmits: 0.3-1 for small '
      'multi-stage gearboxes', min=0.0, max=5.0),
    P('load_static_friction_coefficient', float, 1.9, '', 'Load-dependent gear friction at rest μ_Ls: '
      'the break-away friction grows by μ_Ls·|load torque| (gears start less efficiently than they run: '
      'μ_Ls >= μ_L); it fades into μ_L over the Stribeck velocity', min=0.0, max=10.0),
    P('stribeck_velocity_rad_s', float, 0.3, 'rad/s', 'Stribeck velocity v_s (output side; 0.3 rad/s is 39 rad/s at the motor)', min=0.0, max=10.0,
      exclusive_min=True),
    P('stick_velocity_rad_s', float, 1e-3, 'rad/s', 'Karnopp stick band: stuck while |ω| below this and '
      '|drive torque| <= τ_s', min=0.0, max=1.0, exclusive_min=True),
    P('cogging_torque_nm', float, 0.0, 'N*m', 'Amplitude of the motor\'s cogging torque (slot/magnet '
      'detent), output-referred: τ = τ_cog·sin(N·q) on the motor side. Felt at low speed only; at speed '
      'its frequency is far above the mechanics', min=0.0, max=10.0),
    P('cogging_periods_per_rev', int, 655, 'periods/rev', 'Cogging periods per output revolution N '
      '(motor slots × gear ratio: 5 × 131)', min=1, max=100000),
    P('pwm_max', float, 255.0, 'PWM', 'H-bridge PWM full scale (Teensy 8-bit)', min=1.0, max=65535.0),
    P('dead_zone_pwm', float, 40.0, 'PWM', 'abs(PWM) <= this gives no voltage (motor start voltage plus '
      'driver drop, calibrated; plausible 15-60); above, duty = '
      '(abs(PWM) - dead zone)/(pwm_max - dead zone)', min=0.0, max=65535.0),
    P('pwm_integer', bool, True, '', 'Round the command to an integer PWM as the MCU does'),
    P('command_latency_s', float, 0.0, 's', 'Modelled time from the measurement until its command acts '
      '(offline runs and the lockstep sim; 0 = zero-order hold over the next interval, the paper). The '
      'realtime sim ignores it: there the latency is the real one', min=0.0, max=0.1),
    P('command_latency_jitter_s', float, 0.0, 's', 'Standard deviation of a normal jitter on '
      'command_latency_s (each command drawn anew, clipped to >= 0; a command overtaken by a newer one is '
      'dropped, as on a plant side that keeps the newest). 0 = constant latency', min=0.0, max=0.1),
    P('command_latency_seed', int, 1, '', 'Seed of the latency jitter (runs are reproducible)', min=0,
      max=2**31 - 1),
    P('backlash_rad', float, 0.05, 'rad', 'Total gearbox backlash (play) between the motor/encoder side '
      'and the output/spring side, output-referred (small gearmotors: 1-3°, 0.05 rad = 2.9°); 0 = rigid gear (one mass)', min=0.0, max=0.2),
    P('output_inertia_kg_m2', float, 0.003, 'kg*m^2', 'Inertia beyond the backlash (output stage, shaft, hub, '
      'lever; the spring coupling inertia adds to it). With backlash_rad = 0 it adds to inertia_kg_m2',
      min=0.0, max=10.0),
    P('gear_stiffness_nm_per_rad', float, 55.0, 'N*m/rad', 'Torsional stiffness between the two sides when the play is '
      'closed (last gear stage, shaft and coupling in series)', min=1.0, max=1e5),
    P('gear_damping_nm_s_per_rad', float, 0.027, 'N*m*s/rad', 'Damping of the gear mesh in contact',
      min=0.0, max=100.0),
    P('output_friction_nm', float, 0.011, 'N*m', 'Coulomb friction of the output bearing (beyond the '
      'backlash; regularised over 0.05 rad/s). With backlash_rad = 0 it adds to both τ_c and τ_s',
      min=0.0, max=10.0),
    P('spring_enabled', bool, False, '', 'Spring load of eq 29 attached (with the coupling inertia θ_w)'),
    P('spring_stiffness_n_per_m', float, 975.0, 'N/m', 'Spring constant D_s (eq 29; the paper gives none, calibrated)', min=0.0, max=1e5),
    P('spring_lever_m', float, 0.03, 'm', 'Lever length l_e (eq 29)', min=0.0, max=1.0, exclusive_min=True),
    P('spring_mount_distance_m', float, 0.06, 'm', 'Distance l_t from shaft to spring mount (eq 29)',
      min=0.0, max=1.0, exclusive_min=True),
    P('spring_rest_length_m', float, 0.04, 'm', 'Spring length l_r0 at q = 0 (eq 29)', min=0.0, max=1.0),
    P('spring_zero_rad', float, 2.0, 'rad', 'Shaft angle (encoder frame, output side) at which the '
      'lever points at the spring mount, i.e. q of eq 29 is measured from here. The encoder counts from '
      'wherever the shaft was at power-up, so on a bench this offset is arbitrary', min=-1e3, max=1e3),
    P('coupling_inertia_kg_m2', float, 5e-4, 'kg*m^2', 'Coupling inertia θ_w (eq 29)', min=0.0, max=10.0),
    P('spring_friction_nm', float, 0.0, 'N*m', 'Coulomb friction of the spring mechanism (lever and mount '
      'pins, carriage), present only with the spring attached: adds to output_friction_nm (beyond the '
      'backlash; with backlash_rad = 0 to both τ_c and τ_s). 0 = none (the calibrated plant); '
      'PLAUSIBLE_START_PLANT: docs/PLANT.md', min=0.0, max=10.0),
    P('encoder_counts_per_rev', int, ENCODER_COUNTS_PER_REV, 'counts/rev', 'Quadrature counts per output revolution '
      '(16 PPR × 131 × 4)', min=1, max=10_000_000, read_only=True),
    P('encoder_phase_error_counts', float, 0.0, 'counts', 'Quadrature phase error of the encoder: the B '
      'channel edges sit this far from their ideal place (Hall encoders: typically 0.05-0.3 count)',
      min=-0.45, max=0.45, read_only=True),
    # wiring faults (a bench wired wrongly; rfpt-bringup's wiring phase names them)
    P('motor_reversed', bool, False, '', 'Wiring fault: the motor leads are swapped, so a positive PWM turns the '
      'shaft backwards (with the encoder right, the loop is positive feedback)', read_only=True),
    P('encoder_reversed', bool, False, '', 'Wiring fault: the encoder counts the other way (mounted or wired '
      'reversed; positive feedback with the motor right)', read_only=True),
    P('encoder_ab_swapped', bool, False, '', 'Wiring fault: encoder channels A and B swapped, which a quadrature '
      'decoder sees as the reversed direction (the same as encoder_reversed; both together cancel)',
      read_only=True),
    P('encoder_dead', bool, False, '', 'Wiring fault: the encoder is unpowered or disconnected: the count never '
      'leaves its power-up value and no edge is seen (zero velocity)', read_only=True),
    P('encoder_edge_time_resolution_s', float, 1e-6, 's', 'Resolution of the board\'s encoder-edge '
      'time stamps (Teensy 4.0: 1 µs from micros(), 1.7 ns from the cycle counter)', min=1e-9, max=1e-3),
    P('initial_position_rad', float, TRAJECTORY_AMPLITUDE_RAD, 'rad', 'Shaft position at t = 0 (on the trajectory)',
      min=-1e6, max=1e6),
    P('initial_velocity_rad_s', float, 0.0, 'rad/s', 'Shaft velocity at t = 0', min=-1e3, max=1e3),
], checks=(_check_dead_zone, _check_friction, _check_output_side))


#: The first, data-sheet derivation of the plant (FIT0185 catalogue values, rigid gear, ideal spring
#: guess) as overrides of the calibrated nominal: docs/PLANT.md compares against it.
CATALOGUE_PLANT = {
    'supply_voltage_v': 12.0, 'back_emf_v_s_per_rad': 1.31, 'inertia_kg_m2': 0.03, 'coulomb_friction_nm': 0.23,
    'static_friction_nm': 0.39, 'stribeck_velocity_rad_s': 0.05, 'dead_zone_pwm': 20.0, 'backlash_rad': 0.0,
    'output_inertia_kg_m2': 0.0, 'output_friction_nm': 0.0, 'load_friction_coefficient': 0.0,
    'load_static_friction_coefficient': 0.0, 'spring_stiffness_n_per_m': 300.0, 'spring_zero_rad': 0.0,
}


#: The calibrated plant with a start-up friction a greased spur train can have (docs/PLANT.md,
#: "Is the stall credible?"): the load-dependent break-away friction μ_Ls at 0.8 instead of 1.9, and
#: the spring rows' low-speed error carried instead by the spring mechanism's own friction.
PLAUSIBLE_START_PLANT = {'load_static_friction_coefficient': 0.8, 'spring_friction_nm': 0.12}


#: Node-level parameters of the simulator node.
SIM_NODE_PARAMS = ParamTable('Simulator node (rfpt_sim.sim_node)', [
    P('mode', str, 'lockstep', '', "'lockstep': steps when the command for the current step arrived, "
      "publishes /clock, deterministic; 'realtime': 1 kHz on the wall clock", choices=('lockstep', 'realtime'), read_only=True),
    P('duration_s', float, 0.0, 's', 'Stop (and exit) after this much simulated time; 0 runs forever',
      min=0.0, max=1e7, read_only=True),
    P('command_timeout_s', float, 0.1, 's', 'Realtime: no fresh command for this long → PWM 0 '
      '(as the MCU watchdog)', min=0.0, max=10.0, exclusive_min=True),
    P('lockstep_retry_s', float, 0.005, 's', 'Lockstep (and the realtime start handshake): re-publish the '
      'joint state if its command has not arrived after this long (best-effort loss)', min=0.001, max=10.0),
    P('lockstep_clock_period_s', float, 0.01, 's', 'Lockstep: publish /clock every this much simulated time '
      '(and at step 0); timers and log times on sim time advance in these steps. Every /clock message '
      'wakes the executor of each node on sim time: published every 1 ms step it halved the lockstep '
      "loop's speed (docs/BENCHMARKS.md)", min=0.001, max=1.0),
    P('start_timeout_s', float, 30.0, 's', 'Give up if no controller answers within this long', min=0.1,
      max=3600.0, read_only=True),
    P('wait_for_subscribers', int, 1, '', 'Start stepping once joint_states has this many subscribers '
      '(controller, recorder, ...), so nothing of the run goes unrecorded', min=0, max=100, read_only=True),
    P('joint_name', str, JOINT_NAME, '', 'Joint name in joint_states', read_only=True),
    P('summary_file', str, '', '', 'Write a JSON summary (steps, misses, latency) here at exit; empty: none',
      read_only=True),
    P('loop_trace_file', str, '', '', 'Write per-step wall-clock times (joint state out, command in) to this '
      '.npz at exit, for the latency breakdown (rfpt-run --trace); empty: off', read_only=True),
    CPU_DMA_LATENCY_PARAM,
    AUTHORIZED_CONTROLLER_PARAM,
    P('engine', str, DEFAULT_ENGINE, '', "Plant step: 'native' = the compiled plant "
      "(firmware/rfpt_sim_core through rfpt_sim/native.py), 'python' = the reference "
      "implementation (rfpt_sim/plant.py); same digits", choices=ENGINES, read_only=True),
], checks=(node_names_check(AUTHORIZED_CONTROLLER_PARAM.name),))
