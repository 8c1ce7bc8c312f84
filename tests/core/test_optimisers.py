"""PSO on standard test functions (pyswarms' set) and the exhaustive optimiser."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch.errors import OptimiserError
from mapmatch.search import Exhaustive, ParticleSwarm


def sphere(X):
    return (X**2).sum(axis=1)


def rastrigin(X):
    return 10 * X.shape[1] + (X**2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)


def ackley(X):
    d = X.shape[1]
    return (-20 * np.exp(-0.2 * np.sqrt((X**2).sum(axis=1) / d))
            - np.exp(np.cos(2 * np.pi * X).sum(axis=1) / d) + 20 + np.e)


def himmelblau(X):
    x, y = X[:, 0], X[:, 1]
    return (x**2 + y - 11) ** 2 + (x + y**2 - 7) ** 2


HIMMELBLAU_MINIMA = np.array([[3.0, 2.0], [-2.805118, 3.131312], [-3.779310, -3.283186], [3.584428, -1.848126]])


@pytest.mark.parametrize(
    "fn, box, optimum, tol",
    [(sphere, 5.12, [0.0, 0.0], 1e-3), (rastrigin, 5.12, [0.0, 0.0], 1e-2), (ackley, 32.0, [0.0, 0.0], 1e-2)],
)
def test_pso_finds_known_optima(fn, box, optimum, tol):
    pso = ParticleSwarm(particles=50, iterations=150, inertia=0.72, c1=1.49, c2=1.49)
    bounds = np.array([[-box, box], [-box, box]])
    hits = 0
    for seed in range(5):
        r = pso.maximise(lambda X: -fn(X), bounds, rng=seed)
        hits += np.linalg.norm(r.x - optimum) < tol
        assert r.evaluations == 50 * 150
    assert hits >= 4


@pytest.mark.parametrize("fn, box, optimum, tol", [(sphere, 5.12, [0.0, 0.0], 1e-3), (rastrigin, 5.12, [0.0, 0.0], 1e-2)])
def test_ring_pso_finds_known_optima(fn, box, optimum, tol):
    pso = ParticleSwarm(particles=50, iterations=200, inertia=0.72, c1=1.49, c2=1.49, neighbours=5)
    bounds = np.array([[-box, box], [-box, box]])
    hits = sum(np.linalg.norm(pso.maximise(lambda X: -fn(X), bounds, rng=seed).x - optimum) < tol for seed in range(5))
    assert hits >= 4


def test_ring_neighbourhoods_keep_several_himmelblau_minima():
    """lBest: after a short run the personal bests still sit on more minima than gBest's."""
    b = np.array([[-5.0, 5.0], [-5.0, 5.0]])

    def minima_held(pso, seed):
        pbest, pval = pso.maximise(lambda X: -himmelblau(X), b, rng=seed).samples
        near = np.linalg.norm(pbest[:, None, :] - HIMMELBLAU_MINIMA[None], axis=2) < 0.3
        return int(near.any(axis=0).sum())

    ring = [minima_held(ParticleSwarm(iterations=30, neighbours=2), s) for s in range(5)]
    star = [minima_held(ParticleSwarm(iterations=30), s) for s in range(5)]
    assert np.mean(ring) > np.mean(star)
    assert min(ring) >= 2


def test_pso_finds_a_himmelblau_minimum():
    pso = ParticleSwarm(particles=50, iterations=150, inertia=0.72, c1=1.49, c2=1.49)
    for seed in range(5):
        r = pso.maximise(lambda X: -himmelblau(X), np.array([[-5.0, 5.0], [-5.0, 5.0]]), rng=seed)
        assert np.min(np.linalg.norm(HIMMELBLAU_MINIMA - r.x, axis=1)) < 1e-2
        assert r.value > -1e-4


def test_paper_pso_spends_2000_evaluations_and_is_deterministic():
    pso = ParticleSwarm()  # 50 particles, 40 iterations, ω = 0.8, c1 = c2 = 2
    b = np.array([[-5.0, 5.0], [-5.0, 5.0]])
    a = pso.maximise(lambda X: -sphere(X), b, rng=42, record=True)
    c = pso.maximise(lambda X: -sphere(X), b, rng=42)
    d = pso.maximise(lambda X: -sphere(X), b, rng=43)
    assert a.evaluations == 2000 and len(a.history) == 40
    np.testing.assert_array_equal(a.x, c.x)
    assert not np.array_equal(a.x, d.x)
    assert np.linalg.norm(a.x) < 0.05


def test_pso_stays_in_bounds():
    for boundary in ("clip", "reflect"):
        pso = ParticleSwarm(boundary=boundary, iterations=30)
        seen = []

        def f(X):
            seen.append(X.copy())
            return X[:, 0]  # pushes particles against the upper wall

        r = pso.maximise(f, np.array([[0.0, 1.0], [2.0, 3.0]]), rng=1)
        allx = np.concatenate(seen)
        assert (allx[:, 0] >= 0).all() and (allx[:, 0] <= 1).all()
        assert (allx[:, 1] >= 2).all() and (allx[:, 1] <= 3).all()
        assert r.x[0] == pytest.approx(1.0, abs=1e-3)


def test_polish_improves_and_counts():
    b = np.array([[-5.0, 5.0], [-5.0, 5.0]])
    plain = ParticleSwarm(iterations=5).maximise(lambda X: -sphere(X - 1.234), b, rng=0)
    polished = ParticleSwarm(iterations=5, polish=20).maximise(lambda X: -sphere(X - 1.234), b, rng=0,
                                                              steps=np.array([0.5, 0.5]))
    assert polished.value >= plain.value
    assert polished.evaluations == plain.evaluations + 20 * 4
    assert np.linalg.norm(polished.x - 1.234) < 1e-3


def test_exhaustive_lattice():
    r = Exhaustive().maximise(lambda X: -sphere(X - [0.3, -0.2]), np.array([[-1.0, 1.0], [-1.0, 1.0]]),
                              steps=np.array([0.1, 0.1]))
    np.testing.assert_allclose(r.x, [0.3, -0.2], atol=0.051)
    assert r.evaluations == 400


@pytest.mark.parametrize("bounds", [np.zeros((2, 3)), np.array([[1.0, 0.0]]), np.array([[0.0, np.inf]])])
def test_bad_bounds(bounds):
    with pytest.raises(OptimiserError):
        ParticleSwarm().maximise(lambda X: X[:, 0], bounds, rng=0)


def test_bad_options():
    with pytest.raises(OptimiserError):
        ParticleSwarm(particles=0)
    with pytest.raises(OptimiserError):
        ParticleSwarm(boundary="wrap")
    with pytest.raises(OptimiserError, match="neighbours"):
        ParticleSwarm(neighbours=0)
    with pytest.raises(OptimiserError, match="init"):
        ParticleSwarm(init="sobol")
    for bad in (0, -3, 2.5, True):
        with pytest.raises(OptimiserError, match="patience"):
            ParticleSwarm(patience=bad)


def test_patience_stops_on_the_real_objective_only():
    """The early stop: a flat objective never improves, so the swarm stops ``patience`` rounds
    after its first; its smooth rounds (``coarse``) always run, and only then is it watched."""
    b = np.array([[-1.0, 1.0], [-1.0, 1.0]])

    def flat(X):
        return np.zeros(len(X))

    r = ParticleSwarm(particles=10, iterations=40, patience=3).maximise(flat, b, rng=0)
    assert r.evaluations == 10 * (1 + 3)
    flat.coarse = flat  # a "smoother" objective: 12 rounds of it, a re-score, then 3 watched rounds
    r = ParticleSwarm(particles=10, iterations=40, patience=3, coarse_iterations=12).maximise(flat, b, rng=0)
    assert r.evaluations == 10 * (12 + 1 + 3)
    # on the sphere, 30 rounds without a better best: near the optimum at under a third of the cost
    full = ParticleSwarm(iterations=200).maximise(lambda X: -sphere(X), b * 5.12, rng=1)
    early = ParticleSwarm(iterations=200, patience=30).maximise(lambda X: -sphere(X), b * 5.12, rng=1)
    assert np.abs(early.x).max() < 0.02 and early.evaluations < full.evaluations / 3


def test_latin_start_puts_one_particle_in_each_stratum_of_each_dimension():
    """Record the first round: 20 particles in a 3-D box, each axis cut into 20 bands."""
    b = np.array([[-2.0, 2.0], [0.0, 10.0], [5.0, 6.0]])
    r = ParticleSwarm(particles=20, iterations=1, init="latin").maximise(lambda X: -X[:, 0] ** 2, b, rng=3, record=True)
    x0 = r.history[0]["positions"]
    bands = np.floor((x0 - b[:, 0]) / (b[:, 1] - b[:, 0]) * 20).astype(int)
    for j in range(3):
        assert sorted(bands[:, j]) == list(range(20))
    uniform = ParticleSwarm(particles=20, iterations=1).maximise(lambda X: -X[:, 0] ** 2, b, rng=3, record=True)
    ub = np.floor((uniform.history[0]["positions"] - b[:, 0]) / (b[:, 1] - b[:, 0]) * 20).astype(int)
    assert any(len(set(ub[:, j])) < 20 for j in range(3))  # uniform draws share bands


@pytest.mark.parametrize("fn, box, optimum, tol", [(sphere, 5.12, [0.0, 0.0], 1e-3), (rastrigin, 5.12, [0.0, 0.0], 1e-2)])
def test_latin_pso_finds_known_optima(fn, box, optimum, tol):
    pso = ParticleSwarm(particles=50, iterations=150, inertia=0.72, c1=1.49, c2=1.49, init="latin")
    bounds = np.array([[-box, box], [-box, box]])
    hits = sum(np.linalg.norm(pso.maximise(lambda X: -fn(X), bounds, rng=seed).x - optimum) < tol for seed in range(5))
    assert hits >= 4
    a = pso.maximise(lambda X: -fn(X), bounds, rng=9)
    b = pso.maximise(lambda X: -fn(X), bounds, rng=9)
    assert np.array_equal(a.x, b.x) and a.value == b.value
