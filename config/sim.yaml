# Gear-motor plant (rfpt_sim). Generated from the parameter spec; edit values, not names.
# Regenerate: python -m rfpt_tools.paramdocs --write-config
/**/sim:
  ros__parameters:
    # Sample period: one joint state and one zero-order-held command per step [s]; float in [1e-05, 0.1] (read-only)
    dt_s: 0.001
    # Integration substeps of the mechanics per sample; int in [1, 1000]
    substeps: 10
    # H-bridge supply voltage (calibrated: the paper's bench never saturates, 12 V with the catalogue k_e would need 92 % duty at peak speed; docs/PLANT.md) [V]; float in (0.0, 48.0]
    supply_voltage_v: 14.0
    # Armature resistance R (inductance neglected) [ohm]; float in (0.0, 100.0]
    resistance_ohm: 1.71
    # Back-EMF constant k_e, output-shaft referred (catalogue 83 rpm at 12 V gives 1.31; calibrated to a unit 19 % faster, within the unit spread; docs/PLANT.md) [V*s/rad]; float in [0.0, 100.0]
    back_emf_v_s_per_rad: 1.1
    # Torque constant k_t at the output shaft (gear efficiency ≈0.51 lumped in) [N*m/A]; float in [0.0, 100.0]
    torque_constant_nm_per_a: 0.664
    # Inertia on the motor/encoder side of the backlash, output-referred (mostly the rotor times the gear ratio squared; plausible 0.017-0.05) [kg*m^2]; float in (0.0, 10.0]
    inertia_kg_m2: 0.0225
    # Viscous friction b [N*m*s/rad]; float in [0.0, 10.0]
    viscous_friction_nm_s_per_rad: 0.008
    # Coulomb friction τ_c of motor and gearbox (no-load current 0.35-0.45 A × k_t) [N*m]; float in [0.0, 10.0]
    coulomb_friction_nm: 0.29
    # Static (break-away) friction τ_s (calibrated; gearboxes at rest break away at 1.5-5 τ_c) [N*m]; float in [0.0, 10.0]
    static_friction_nm: 1.2
    # Load-dependent gear friction μ_L: Coulomb and static friction grow by μ_L·|load torque| (the spring, or the mesh torque beyond the backlash). A gear train of efficiency η under load loses about (1/η - 1) of the torque it transmits: 0.3-1 for small multi-stage gearboxes; float in [0.0, 5.0]
    load_friction_coefficient: 0.05
    # Load-dependent gear friction at rest μ_Ls: the break-away friction grows by μ_Ls·|load torque| (gears start less efficiently than they run: μ_Ls >= μ_L); it fades into μ_L over the Stribeck velocity; float in [0.0, 10.0]
    load_static_friction_coefficient: 1.9
    # Stribeck velocity v_s (output side; 0.3 rad/s is 39 rad/s at the motor) [rad/s]; float in (0.0, 10.0]
    stribeck_velocity_rad_s: 0.3
    # Karnopp stick band: stuck while |ω| below this and |drive torque| <= τ_s [rad/s]; float in (0.0, 1.0]
    stick_velocity_rad_s: 0.001
    # Amplitude of the motor's cogging torque (slot/magnet detent), output-referred: τ = τ_cog·sin(N·q) on the motor side. Felt at low speed only; at speed its frequency is far above the mechanics [N*m]; float in [0.0, 10.0]
    cogging_torque_nm: 0.0
    # Cogging periods per output revolution N (motor slots × gear ratio: 5 × 131) [periods/rev]; int in [1, 100000]
    cogging_periods_per_rev: 655
    # H-bridge PWM full scale (Teensy 8-bit) [PWM]; float in [1.0, 65535.0]
    pwm_max: 255.0
    # abs(PWM) <= this gives no voltage (motor start voltage plus driver drop, calibrated; plausible 15-60); above, duty = (abs(PWM) - dead zone)/(pwm_max - dead zone) [PWM]; float in [0.0, 65535.0]
    dead_zone_pwm: 40.0
    # Round the command to an integer PWM as the MCU does; true or false
    pwm_integer: true
    # Modelled time from the measurement until its command acts (offline runs and the lockstep sim; 0 = zero-order hold over the next interval, the paper). The realtime sim ignores it: there the latency is the real one [s]; float in [0.0, 0.1]
    command_latency_s: 0.0
    # Standard deviation of a normal jitter on command_latency_s (each command drawn anew, clipped to >= 0; a command overtaken by a newer one is dropped, as on a plant side that keeps the newest). 0 = constant latency [s]; float in [0.0, 0.1]
    command_latency_jitter_s: 0.0
    # Seed of the latency jitter (runs are reproducible); int in [0, 2147483647]
    command_latency_seed: 1
    # Total gearbox backlash (play) between the motor/encoder side and the output/spring side, output-referred (small gearmotors: 1-3°, 0.05 rad = 2.9°); 0 = rigid gear (one mass) [rad]; float in [0.0, 0.2]
    backlash_rad: 0.05
    # Inertia beyond the backlash (output stage, shaft, hub, lever; the spring coupling inertia adds to it). With backlash_rad = 0 it adds to inertia_kg_m2 [kg*m^2]; float in [0.0, 10.0]
    output_inertia_kg_m2: 0.003
    # Torsional stiffness between the two sides when the play is closed (last gear stage, shaft and coupling in series) [N*m/rad]; float in [1.0, 100000.0]
    gear_stiffness_nm_per_rad: 55.0
    # Damping of the gear mesh in contact [N*m*s/rad]; float in [0.0, 100.0]
    gear_damping_nm_s_per_rad: 0.027
    # Coulomb friction of the output bearing (beyond the backlash; regularised over 0.05 rad/s). With backlash_rad = 0 it adds to both τ_c and τ_s [N*m]; float in [0.0, 10.0]
    output_friction_nm: 0.011
    # Spring load of eq 29 attached (with the coupling inertia θ_w); true or false
    spring_enabled: false
    # Spring constant D_s (eq 29; the paper gives none, calibrated) [N/m]; float in [0.0, 100000.0]
    spring_stiffness_n_per_m: 975.0
    # Lever length l_e (eq 29) [m]; float in (0.0, 1.0]
    spring_lever_m: 0.03
    # Distance l_t from shaft to spring mount (eq 29) [m]; float in (0.0, 1.0]
    spring_mount_distance_m: 0.06
    # Spring length l_r0 at q = 0 (eq 29) [m]; float in [0.0, 1.0]
    spring_rest_length_m: 0.04
    # Shaft angle (encoder frame, output side) at which the lever points at the spring mount, i.e. q of eq 29 is measured from here. The encoder counts from wherever the shaft was at power-up, so on a bench this offset is arbitrary [rad]; float in [-1000.0, 1000.0]
    spring_zero_rad: 2.0
    # Coupling inertia θ_w (eq 29) [kg*m^2]; float in [0.0, 10.0]
    coupling_inertia_kg_m2: 0.0005
    # Coulomb friction of the spring mechanism (lever and mount pins, carriage), present only with the spring attached: adds to output_friction_nm (beyond the backlash; with backlash_rad = 0 to both τ_c and τ_s). 0 = none (the calibrated plant); PLAUSIBLE_START_PLANT: docs/PLANT.md [N*m]; float in [0.0, 10.0]
    spring_friction_nm: 0.0
    # Quadrature counts per output revolution (16 PPR × 131 × 4) [counts/rev]; int in [1, 10000000] (read-only)
    encoder_counts_per_rev: 8384
    # Quadrature phase error of the encoder: the B channel edges sit this far from their ideal place (Hall encoders: typically 0.05-0.3 count) [counts]; float in [-0.45, 0.45] (read-only)
    encoder_phase_error_counts: 0.0
    # Wiring fault: the motor leads are swapped, so a positive PWM turns the shaft backwards (with the encoder right, the loop is positive feedback); true or false (read-only)
    motor_reversed: false
    # Wiring fault: the encoder counts the other way (mounted or wired reversed; positive feedback with the motor right); true or false (read-only)
    encoder_reversed: false
    # Wiring fault: encoder channels A and B swapped, which a quadrature decoder sees as the reversed direction (the same as encoder_reversed; both together cancel); true or false (read-only)
    encoder_ab_swapped: false
    # Wiring fault: the encoder is unpowered or disconnected: the count never leaves its power-up value and no edge is seen (zero velocity); true or false (read-only)
    encoder_dead: false
    # Resolution of the board's encoder-edge time stamps (Teensy 4.0: 1 µs from micros(), 1.7 ns from the cycle counter) [s]; float in [1e-09, 0.001]
    encoder_edge_time_resolution_s: 1.0e-06
    # Shaft position at t = 0 (on the trajectory) [rad]; float in [-1000000.0, 1000000.0]
    initial_position_rad: 12.566370614359172
    # Shaft velocity at t = 0 [rad/s]; float in [-1000.0, 1000.0]
    initial_velocity_rad_s: 0.0
    # --- Simulator node (rfpt_sim.sim_node)
    # 'lockstep': steps when the command for the current step arrived, publishes /clock, deterministic; 'realtime': 1 kHz on the wall clock; one of 'lockstep', 'realtime' (read-only)
    mode: 'lockstep'
    # Stop (and exit) after this much simulated time; 0 runs forever [s]; float in [0.0, 10000000.0] (read-only)
    duration_s: 0.0
    # Realtime: no fresh command for this long → PWM 0 (as the MCU watchdog) [s]; float in (0.0, 10.0]
    command_timeout_s: 0.1
    # Lockstep (and the realtime start handshake): re-publish the joint state if its command has not arrived after this long (best-effort loss) [s]; float in [0.001, 10.0]
    lockstep_retry_s: 0.005
    # Lockstep: publish /clock every this much simulated time (and at step 0); timers and log times on sim time advance in these steps. Every /clock message wakes the executor of each node on sim time: published every 1 ms step it halved the lockstep loop's speed (docs/BENCHMARKS.md) [s]; float in [0.001, 1.0]
    lockstep_clock_period_s: 0.01
    # Give up if no controller answers within this long [s]; float in [0.1, 3600.0] (read-only)
    start_timeout_s: 30.0
    # Start stepping once joint_states has this many subscribers (controller, recorder, ...), so nothing of the run goes unrecorded; int in [0, 100] (read-only)
    wait_for_subscribers: 1
    # Joint name in joint_states; any string (read-only)
    joint_name: 'motor'
    # Write a JSON summary (steps, misses, latency) here at exit; empty: none; any string (read-only)
    summary_file: ''
    # Write per-step wall-clock times (joint state out, command in) to this .npz at exit, for the latency breakdown (rfpt-run --trace); empty: off; any string (read-only)
    loop_trace_file: ''
    # Hold a Linux PM QoS request (/dev/cpu_dma_latency) while the node runs: no CPU enters an idle state that takes longer than this to leave, so the loop thread wakes and runs at once (0: the CPUs poll when idle, the lowest latency and the most power; docs/TIMING.md). Needs write access to the device (root, or a udev rule: docs/BENCH.md); refused, the node runs on without it and says why. -1 leaves the system as it is [µs]; int in [-1, 2000000000] (read-only)
    cpu_dma_latency_us: -1
    # Node name(s) whose rfpt/command publishers may drive the plant (relative: in this node's namespace; comma-separated list). Commands from any other publisher are dropped and reported as intruders (docs/BENCH.md, "Who may drive the motor"). Read-only: a parameter set cannot say who asked for it; any string (read-only)
    authorized_controller: 'controller'
    # Plant step: 'native' = the compiled plant (firmware/rfpt_sim_core through rfpt_sim/native.py), 'python' = the reference implementation (rfpt_sim/plant.py); same digits; one of 'native', 'python' (read-only)
    engine: 'native'
