"""Plant of DESIGN.md §3 against hand-computed reference values."""
import math

import pytest

from rfpt_sim.params import PLANT_PARAMS
from rfpt_sim.plant import GearMotorPlant, h_bridge_voltage, spring_torque_nm

NOM = PLANT_PARAMS.defaults()


def settle(plant, pwm, seconds):
    for _ in range(int(seconds / plant.dt_s)):
        plant.step(pwm)


def test_no_load_speed_at_full_pwm():
    # steady state: k_t (V - k_e ω)/R = τ_c + b ω  →  ω = (k_t V/R - τ_c)/(k_t k_e/R + b)
    kt, ke, r = 0.664, 1.31, 1.71
    w_ss = (kt * 12 / r - 0.23) / (kt * ke / r + 0.008)
    plant = GearMotorPlant({'initial_position_rad': 0.0})
    settle(plant, 255, 1.0)
    assert plant.omega_rad_s == pytest.approx(w_ss, rel=1e-3)
    # ≈ the datasheet's 83 rpm no-load (the trajectory's 75 rpm peak is 91 % of it)
    assert plant.omega_rad_s * 60 / (2 * math.pi) == pytest.approx(83, rel=0.03)


def test_stall_current_and_torque():
    plant = GearMotorPlant()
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
    plant = GearMotorPlant()
    settle(plant, 20, 0.2)
    assert plant.q_rad == NOM['initial_position_rad'] and plant.stuck


def test_sticks_below_static_friction():
    # k_t V/R ≤ τ_s = 0.39 N·m ⇔ V ≤ 1.004 V (the datasheet's 1 V start voltage): PWM ≤ 39 sticks
    plant = GearMotorPlant()
    settle(plant, 39, 0.5)
    assert plant.q_rad == NOM['initial_position_rad'] and plant.omega_rad_s == 0.0
    plant = GearMotorPlant()
    settle(plant, 45, 0.5)
    assert plant.q_rad > NOM['initial_position_rad'] + 0.01


def test_sliding_stops_and_sticks_again():
    plant = GearMotorPlant({'initial_velocity_rad_s': 3.0})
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
    stuck = GearMotorPlant({'spring_enabled': True, 'initial_position_rad': 2.0})
    settle(stuck, 0, 0.2)
    assert stuck.q_rad == 2.0
    free = GearMotorPlant({'spring_enabled': True, 'initial_position_rad': 2.0, 'static_friction_nm': 0.1,
                           'coulomb_friction_nm': 0.05})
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
