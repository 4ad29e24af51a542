"""RLS (eqs 25-26, corrected) against a known Hammerstein system and batch least squares (eq 21)."""
import numpy as np
import pytest

from rfpt_controller.hammerstein import (HammersteinRegressor, RecursiveLeastSquares,
                                         batch_least_squares, forecast_two_step, n_hammerstein_params)

pytestmark = pytest.mark.unit



def simulate_hammerstein(theta, n, na, nb, steps, seed, noise=0.0):
    """Drive y_k = ψ_kᵀΘ with a seeded random input; return (regressor rows, responses)."""
    rng = np.random.default_rng(seed)
    reg = HammersteinRegressor(n, na, nb)
    rows, ys = [], []
    y = 0.0
    for _ in range(steps):
        q = rng.uniform(-2.0, 2.0)
        reg.set_input(q)
        y = float(reg.psi @ theta) + noise * rng.standard_normal()
        if reg.full:
            rows.append(reg.psi.copy())
            ys.append(y)
        reg.advance(y)
    return np.array(rows), np.array(ys)


# a stable ARX with a quadratic input nonlinearity: u = Q + 0.3 Q², β = (0.5, 0.2, -0.1, 0.05)
ALPHA = np.array([-0.5, 0.2, -0.05])      # Θ holds -α: y_k = 0.5 y_{k-1} - 0.2 y_{k-2} + 0.05 y_{k-3} + ...
BETA = np.array([0.5, 0.2, -0.1, 0.05])
GAMMA2 = 0.3
THETA = np.concatenate([-ALPHA, BETA, BETA * GAMMA2])


def test_parameter_count_matches_paper():
    assert n_hammerstein_params(2, 3, 3) == 11


def test_regressor_layout():
    reg = HammersteinRegressor(2, 3, 3)
    for k, (y, q) in enumerate([(1.0, 10.0), (2.0, 20.0), (3.0, 30.0), (4.0, 40.0), (5.0, 50.0)]):
        reg.set_input(q)
        reg.advance(y)
    reg.set_input(60.0)
    # ψ = [y_{k-1}, y_{k-2}, y_{k-3}, Q_{k-1} .. Q_{k-4}, Q²_{k-1} .. Q²_{k-4}]
    np.testing.assert_array_equal(reg.psi, [5, 4, 3, 60, 50, 40, 30, 3600, 2500, 1600, 900])


def test_rls_recovers_known_hammerstein():
    rows, ys = simulate_hammerstein(THETA, 2, 3, 3, 3000, seed=1, noise=1e-4)
    # a weak prior: the AR directions are poorly excited by a white input (cond(Ψ) ≈ 170), and the
    # paper's P(0) = 100·I regularisation alone biases them by ~3e-3 (see the batch-LS test)
    rls = RecursiveLeastSquares(11, p0=1e6)
    for psi, y in zip(rows, ys):
        rls.update(psi, y)
    np.testing.assert_allclose(rls.theta, THETA, atol=2e-3)
    # γ_2 = κ_j2 / β_j recovered from the product form of eq 17
    np.testing.assert_allclose(rls.theta[7:] / rls.theta[3:7], GAMMA2, atol=0.05)


def test_rls_equals_batch_least_squares():
    rows, ys = simulate_hammerstein(THETA, 2, 3, 3, 500, seed=7, noise=0.05)
    rls = RecursiveLeastSquares(11, p0=100.0)
    for psi, y in zip(rows, ys):
        rls.update(psi, y)
    # RLS with Θ(0)=0, P(0)=p0·I is the regularised batch solution of eq 21
    np.testing.assert_allclose(rls.theta, batch_least_squares(rows, ys, p0=100.0), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.linalg.inv(rls.P), rows.T @ rows + np.eye(11) / 100.0, rtol=1e-6)
    assert rls.trace_p == pytest.approx(np.trace(rls.P), rel=1e-9)


def test_forgetting_tracks_parameter_change():
    # the input gain doubles half way; forgetting (with a covariance guard, which forgetting needs:
    # unexcited directions grow as λ^-k) follows it, the paper's λ = 1 stays in between
    rows1, ys1 = simulate_hammerstein(THETA, 2, 3, 3, 1500, seed=3, noise=1e-3)
    theta2 = THETA * np.r_[np.ones(3), 2.0 * np.ones(8)]
    rows2, ys2 = simulate_hammerstein(theta2, 2, 3, 3, 1500, seed=4, noise=1e-3)
    fits = {}
    for lam in (1.0, 0.98):
        rls = RecursiveLeastSquares(11, p0=100.0, forgetting=lam, trace_max=1e6)
        for psi, y in zip(np.r_[rows1, rows2], np.r_[ys1, ys2]):
            rls.update(psi, y)
        fits[lam] = np.abs(rls.theta - theta2).max()
    assert fits[0.98] < 0.02 and fits[1.0] > 0.1


def test_covariance_guard_resets_on_blow_up():
    rls = RecursiveLeastSquares(3, p0=1.0, forgetting=0.9, trace_max=50.0)
    psi = np.array([1.0, 0.0, 0.0])  # excites one direction only: the others grow as λ^-k
    for _ in range(40):
        rls.update(psi, 2.0)
    assert rls.guard_resets >= 1
    assert rls.trace_p <= 50.0
    assert rls.theta[0] == pytest.approx(2.0, rel=1e-3)


def test_forecast_equals_full_regressor_product():
    rng = np.random.default_rng(5)
    reg = HammersteinRegressor(2, 3, 3)
    theta = rng.normal(size=11)
    for _ in range(8):
        reg.set_input(rng.normal())
        reg.advance(rng.normal())
    base = reg.forecast_base(theta)
    full = reg.psi.copy()
    full[3], full[7] = 1.7, 1.7 ** 2
    assert reg.forecast(base, theta, 1.7) == pytest.approx(float(full @ theta))


@pytest.mark.parametrize('n, na, nb', [(2, 3, 3), (1, 2, 1), (3, 0, 2), (2, 2, 0), (1, 1, 4)])
def test_two_step_forecast_equals_pushing_the_regressor_twice(n, na, nb):
    import copy
    rng = np.random.default_rng(11 + n + 10 * na + 100 * nb)
    reg = HammersteinRegressor(n, na, nb)
    theta = rng.normal(size=reg.size)
    for _ in range(12):
        reg.set_input(rng.normal())
        reg.advance(rng.normal())
    u_next, q = 0.8, -1.3
    terms = reg.two_step_terms(theta)
    # explicit: fill u_k, forecast ŷ_{k+1}, push it, fill Q, forecast ŷ_{k+2}
    ref = copy.deepcopy(reg)
    ref.set_input(u_next)
    y1 = float(ref.psi @ theta)
    ref.advance(y1)
    ref.set_input(q)
    expected = float(ref.psi @ theta)
    assert forecast_two_step(terms, u_next, q) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # and its first stage is the one-step forecast
    assert terms[0] == pytest.approx(reg.forecast_base(theta))
