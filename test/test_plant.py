"""Plant of docs/DESIGN.md §3 against hand-computed reference values."""
import math

import pytest

from rfpt_sim.params import CATALOGUE_PLANT, PLANT_PARAMS
from rfpt_sim.plant import GearMotorPlant, h_bridge_voltage, spring_torque_nm

pytestmark = pytest.mark.unit


NOM = PLANT_PARAMS.defaults()
#: The data-sheet derivation of docs/PLANT.md (FIT0185 catalogue values, rigid gear, ideal encoder):
#: the hand-computed references below are for it; the calibrated nominal differs (docs/PLANT.md).
CATALOGUE = CATALOGUE_PLANT


def catalogue_plant(**over):
    return GearMotorPlant(dict(CATALOGUE, **over))


def settle(plant, pwm, seconds):
    for _ in range(int(seconds / plant.dt_s)):
        plant.step(pwm)


def test_no_load_speed_at_full_pwm():
    # steady state: k_t (V - k_e ω)/R = τ_c + b ω  →  ω = (k_t V/R - τ_c)/(k_t k_e/R + b)
    kt, ke, r = 0.664, 1.31, 1.71
    w_ss = (kt * 12 / r - 0.23) / (kt * ke / r + 0.008)
    plant = catalogue_plant(initial_position_rad=0.0)
    settle(plant, 255, 1.0)
    assert plant.omega_rad_s == pytest.approx(w_ss, rel=1e-3)
    # ≈ the datasheet's 83 rpm no-load (the trajectory's 75 rpm peak is 91 % of it)
    assert plant.omega_rad_s * 60 / (2 * math.pi) == pytest.approx(83, rel=0.03)


def test_stall_current_and_torque():
    plant = catalogue_plant()
    plant.step(255)  # first substep at ω = 0: i = V/R
    assert 12 / 1.71 == pytest.approx(7.0, rel=0.01)  # datasheet stall current 7 A
    # stall torque k_t V/R ≈ 45 kg·cm = 4.41 N·m (datasheet), within 6 %
    assert 0.664 * 12 / 1.71 == pytest.approx(45 * 0.0980665, rel=0.06)
    assert plant.omega_rad_s > 0


def test_dead_zone_and_duty():
    assert h_bridge_voltage(20, 12, 255, 20) == 0.0
    assert h_bridge_voltage(-20, 12, 255, 20) == 0.0
    assert h_bridge_voltage(21, 12, 255, 20) == pytest.approx(12 / 235)
    assert h_bridge_voltage(-255, 12, 255, 20) == pytest.approx(-12)
    assert h_bridge_voltage(137.5, 12, 255, 20) == pytest.approx(6.0)
    plant = catalogue_plant()
    settle(plant, 20, 0.2)
    assert plant.q_rad == NOM['initial_position_rad'] and plant.stuck


def test_sticks_below_static_friction():
    # k_t V/R ≤ τ_s = 0.39 N·m ⇔ V ≤ 1.004 V (the datasheet's 1 V start voltage): PWM ≤ 39 sticks
    plant = catalogue_plant()
    settle(plant, 39, 0.5)
    assert plant.q_rad == NOM['initial_position_rad'] and plant.omega_rad_s == 0.0
    plant = catalogue_plant()
    settle(plant, 45, 0.5)
    assert plant.q_rad > NOM['initial_position_rad'] + 0.01


def test_sliding_stops_and_sticks_again():
    plant = catalogue_plant(initial_velocity_rad_s=3.0)
    settle(plant, 0, 1.0)  # back-EMF braking + friction stop the shaft; then it stays stuck
    q = plant.q_rad
    settle(plant, 0, 0.2)
    assert plant.omega_rad_s == 0.0 and plant.q_rad == q


@pytest.mark.parametrize('q, tau', [(0.3, -0.0364057445), (math.pi / 2, 0.2180062112), (2.0, 0.2374191056),
                                    (3.0, 0.0422604297), (-1.0, -0.0948065314), (0.0, 0.0)])
def test_spring_torque_eq29(q, tau):
    # hand-evaluated eq 29: 300·0.03·0.06·sin q·(1 - 0.04/√(0.03² + 0.06² - 2·0.03·0.06·cos q))
    assert spring_torque_nm(q, 300, 0.03, 0.06, 0.04) == pytest.approx(tau, abs=1e-9)


def test_spring_loads_the_shaft():
    # at q = 2 rad the spring pulls with 0.237 N·m < τ_s: stuck; with a weaker break-away it turns back
    stuck = catalogue_plant(spring_enabled=True, initial_position_rad=2.0)
    settle(stuck, 0, 0.2)
    assert stuck.q_rad == 2.0
    free = catalogue_plant(spring_enabled=True, initial_position_rad=2.0, static_friction_nm=0.1,
                           coulomb_friction_nm=0.05)
    settle(free, 0, 0.2)
    assert free.q_rad < 2.0 - 0.01


def test_encoder_quantum_and_floor():
    plant = GearMotorPlant({'initial_position_rad': 0.0})
    quantum = 2 * math.pi / 8384
    assert quantum == pytest.approx(0.749e-3, rel=1e-3)
    plant.q_rad = 2.5 * quantum
    assert plant.encoder_counts() == 2
    assert plant.measured_position_rad() == pytest.approx(2 * quantum)
    plant.q_rad = -0.5 * quantum
    assert plant.encoder_counts() == -1  # floor, not truncation


def test_command_sanitised_by_the_h_bridge():
    plant = GearMotorPlant()
    assert plant.apply_pwm(math.nan) == 0.0
    assert plant.apply_pwm(1e9) == 255.0
    assert plant.apply_pwm(-300.4) == -255.0
    assert plant.apply_pwm(12.5) == 13.0 and plant.apply_pwm(-12.5) == -13.0


# ---------------------------------------------------------------- calibrated mechanisms (docs/PLANT.md)
def test_rigid_limit_of_the_two_mass_model():
    # backlash 0 folds the output side into one mass with the summed inertia and friction
    rigid = catalogue_plant(output_inertia_kg_m2=0.002, output_friction_nm=0.02)
    ref = catalogue_plant(inertia_kg_m2=0.032, coulomb_friction_nm=0.25, static_friction_nm=0.41)
    for _ in range(300):
        rigid.step(150)
        ref.step(150)
    assert rigid.q_rad == pytest.approx(ref.q_rad, rel=1e-12)


def test_backlash_decouples_the_output_inside_the_play():
    # the motor side turns the play through before the output side moves at all
    plant = catalogue_plant(backlash_rad=0.05, output_inertia_kg_m2=0.002, output_friction_nm=0.05,
                            initial_position_rad=0.0)
    q_out0 = plant.q_out_rad
    while plant.q_rad - plant.q_out_rad < 0.02:   # still inside the half play
        plant.step(120)
        assert plant.q_out_rad == pytest.approx(q_out0, abs=1e-12)
    settle(plant, 120, 0.5)
    # in contact and driven: the output follows the motor one half play (plus the mesh wind-up) behind
    lag = plant.q_rad - plant.q_out_rad
    assert 0.025 <= lag < 0.03 and plant.omega_out_rad_s == pytest.approx(plant.omega_rad_s, rel=0.05)


def test_spring_zero_shifts_eq29():
    a = catalogue_plant(spring_enabled=True, initial_position_rad=2.0 + 0.7, spring_zero_rad=0.7,
                        static_friction_nm=0.1, coulomb_friction_nm=0.05)
    b = catalogue_plant(spring_enabled=True, initial_position_rad=2.0, static_friction_nm=0.1,
                        coulomb_friction_nm=0.05)
    settle(a, 0, 0.1)
    settle(b, 0, 0.1)
    assert a.q_rad - 0.7 == pytest.approx(b.q_rad, abs=1e-9)


def test_load_dependent_static_friction():
    # the spring's 0.237 N·m at q = 2 rad: free with τ_s = 0.1, held again by μ_Ls·|τ_L| = 1.0·0.237
    free = catalogue_plant(spring_enabled=True, initial_position_rad=2.0, static_friction_nm=0.1,
                           coulomb_friction_nm=0.05)
    held = catalogue_plant(spring_enabled=True, initial_position_rad=2.0, static_friction_nm=0.1,
                           coulomb_friction_nm=0.05, load_static_friction_coefficient=1.0)
    settle(free, 0, 0.2)
    settle(held, 0, 0.2)
    assert free.q_rad < 2.0 - 0.01 and held.q_rad == 2.0


def test_encoder_phase_error_moves_the_b_edges():
    quantum = 2 * math.pi / 8384
    plant = catalogue_plant(initial_position_rad=0.0, encoder_phase_error_counts=0.3)
    plant.q_rad = 1.2 * quantum      # before the late B edge at 1.3
    assert plant.encoder_counts() == 0
    plant.q_rad = 1.35 * quantum
    assert plant.encoder_counts() == 1
    plant.q_rad = 2.1 * quantum      # A edges stay where they were
    assert plant.encoder_counts() == 2
    plant.q_rad = 3.2 * quantum
    assert plant.encoder_counts() == 2


def test_edge_timing_at_constant_speed():
    # coasting-free constant speed (no friction, no back-EMF load at speed): edges every Δ/ω
    plant = catalogue_plant(initial_position_rad=0.0, initial_velocity_rad_s=2.0, coulomb_friction_nm=0.0,
                            static_friction_nm=0.0, viscous_friction_nm_s_per_rad=0.0, back_emf_v_s_per_rad=0.0,
                            encoder_edge_time_resolution_s=1e-9)
    quantum = 2 * math.pi / 8384
    for _ in range(5):
        plant.step(0)
    # position 0.01 rad = 13.35 counts: last edge at 13 Δ, reached at 13 Δ / 2 rad/s
    assert plant.last_edge_direction == 1
    assert plant.edge_age_s() == pytest.approx(5e-3 - 13 * quantum / 2.0, abs=2e-9)
    assert plant.edge_velocity_rad_s() == pytest.approx(2.0, rel=1e-5)


def test_edge_velocity_bounded_when_no_edge_comes():
    plant = catalogue_plant(initial_position_rad=0.0, initial_velocity_rad_s=0.5)
    settle(plant, 0, 0.5)            # friction stops the shaft; the last edge ages
    assert plant.omega_rad_s == 0.0
    quantum = 2 * math.pi / 8384
    assert abs(plant.edge_velocity_rad_s()) <= quantum / plant.edge_age_s() + 1e-12


def test_cogging_detent_holds_a_slow_shaft():
    plant = catalogue_plant(static_friction_nm=0.0, coulomb_friction_nm=0.0, initial_position_rad=0.0,
                            cogging_torque_nm=0.2)
    settle(plant, 0, 0.3)
    n = 655
    # comes to rest in a detent: τ_cog sin(N q) = 0 with positive stiffness, q = 2πk/N
    k = round(plant.q_rad * n / (2 * math.pi))
    assert plant.q_rad == pytest.approx(2 * math.pi * k / n, abs=2e-4)


def test_catalogue_set_is_valid_and_gives_the_first_plant_back():
    # the data-sheet derivation is a valid configuration: rigid gear, catalogue constants
    p = PLANT_PARAMS.validate(CATALOGUE_PLANT)
    assert p['backlash_rad'] == 0.0 and p['supply_voltage_v'] == 12.0


def test_backlash_without_an_output_mass_is_rejected_and_changes_nothing():
    from rfpt_common.paramspec import ParamError

    plant = catalogue_plant()
    with pytest.raises(ParamError, match='output_inertia_kg_m2'):
        plant.set_params({'backlash_rad': 0.05})
    assert plant.params['backlash_rad'] == 0.0
    plant.step(100.0)   # still the rigid plant
