"""PSO baselines (dissertation section 3.4, Appendix D) and the Tables 3.1-3.4 test functions."""

import json
import math

import numpy as np
import pytest

from dgenv.baselines.pso import DEFAULTS, constriction, pso
from dgenv.baselines.test_functions import FUNCTIONS

SEEDS = range(20)
TOL = 1e-3
# Successes out of SEEDS (seeds 0-19) required per variant and function. Runs are seeded, so
# these are regression floors, set once from the measurement (docs/pso.md), not loosened to pass:
# modern measured 19/20 on Levy no. 3 (97 % over seeds 0-99, 99 % over 100-299) and 20/20
# elsewhere; the floor for Levy no. 3 leaves one more failure. Appendix D with the Table 3.5
# budget measured 0, 0, 1 and 5 out of 20 (1, 0, 3 and 22 % over seeds 0-99): it rarely polishes
# the minimum to 1e-3, so its floors are the measured counts and its real check is the basin test.
MIN_SUCCESSES = {
    "modern": {"levy3": 18, "levy5": 20, "freudenstein_roth": 20, "goldstein_price": 20},
    "appendix-d": {"levy3": 0, "levy5": 0, "freudenstein_roth": 1, "goldstein_price": 5},
}


def sphere(X):
    return np.sum(X ** 2, axis=1)


class Recorder:
    """Wraps an objective and keeps every X it was called with and the J it returned."""

    def __init__(self, f):
        self.f = f
        self.X = []
        self.out = []

    def __call__(self, X):
        self.X.append(X.copy())
        out = self.f(X)
        self.out.append(out)
        return out


@pytest.mark.parametrize("key", list(FUNCTIONS))
def test_minimum_value_at_minimisers(key):
    tf = FUNCTIONS[key]
    for x in tf.x_min:
        assert float(tf.f(np.array(x))) == pytest.approx(tf.f_min, abs=1e-9)
    (a, b), (c, d) = tf.bounds
    g1, g2 = np.meshgrid(np.linspace(a, b, 401), np.linspace(c, d, 401))
    assert tf.f(np.stack([g1, g2], axis=-1)).min() >= tf.f_min - 1e-9


@pytest.mark.parametrize("key", list(FUNCTIONS))
def test_printed_points_give_printed_values(key):
    """The Tables' x and f (stray trailing '2' removed) agree with our formulas."""
    tf = FUNCTIONS[key]
    for method in ("pso", "ga"):
        x1, x2, f = tf.printed[method]
        assert float(tf.f(np.array([x1, x2]))) == pytest.approx(f, abs=1e-6)


def test_functions_are_vectorised_over_rows():
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, size=(3, 4, 2))
    for tf in FUNCTIONS.values():
        F = tf.f(X)
        assert F.shape == (3, 4)
        assert F[1, 2] == pytest.approx(float(tf.f(X[1, 2])))
    with pytest.raises(ValueError, match="^X"):
        FUNCTIONS["levy3"].f(np.zeros((4, 3)))


@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
@pytest.mark.parametrize("key", list(FUNCTIONS))
def test_success_rate(variant, key):
    tf = FUNCTIONS[key]
    runs = [pso(tf.f, tf.bounds, variant=variant, seed=s) for s in SEEDS]
    successes = sum(abs(r.f - tf.f_min) <= TOL for r in runs)
    assert successes >= MIN_SUCCESSES[variant][key]
    assert min(r.f for r in runs) < tf.f_next, "best run is not in the global minimum's basin"


def test_constriction_factor():
    assert constriction(2.05, 2.05) == pytest.approx(0.729843788, abs=1e-9)
    phi = 4.01
    assert constriction(2.0, 2.01) == pytest.approx(2 / (phi - 2 + math.sqrt(phi * phi - 4 * phi)))


@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
def test_seed_reproducibility(variant):
    tf = FUNCTIONS["goldstein_price"]
    a = pso(tf.f, tf.bounds, variant=variant, seed=7)
    b = pso(tf.f, tf.bounds, variant=variant, seed=7)
    c = pso(tf.f, tf.bounds, variant=variant, seed=8)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.history, b.history) and a.evaluations == b.evaluations
    assert not np.array_equal(a.x, c.x)
    assert a.seed == 7
    drawn = pso(tf.f, tf.bounds, variant=variant)
    again = pso(tf.f, tf.bounds, variant=variant, seed=drawn.seed)
    assert np.array_equal(drawn.history, again.history)


@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
def test_one_batched_call_per_generation(variant):
    rec = Recorder(FUNCTIONS["levy5"].f)
    r = pso(rec, FUNCTIONS["levy5"].bounds, variant=variant, seed=3, n_particles=17)
    assert len(rec.X) == r.calls == r.iterations == len(r.history)
    assert all(X.shape == (17, 2) for X in rec.X)
    assert r.evaluations == 17 * r.iterations


@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
def test_positions_stay_in_bounds(variant):
    bounds = [(-1.0, 2.0), (10.0, 10.5)]
    rec = Recorder(lambda X: np.sum((X - [5.0, 0.0]) ** 2, axis=1))
    pso(rec, bounds, variant=variant, seed=0)
    X = np.stack(rec.X)
    lo, hi = np.array(bounds).T
    assert np.all(X >= lo) and np.all(X <= hi)


def test_appendix_d_moves_at_most_vk():
    """Appendix D: vk = (max - min of the initial positions)/n bounds every step."""
    rec = Recorder(sphere)
    r = pso(rec, [(-5, 5), (-5, 5)], variant="appendix-d", seed=1)
    X = np.stack(rec.X)
    vk = (X[0].max(axis=0) - X[0].min(axis=0)) / 50
    assert np.allclose(r.settings["vlim"], vk)
    assert np.all(np.abs(np.diff(X, axis=0)) <= vk * (1 + 1e-12))


def _disc_infeasible(X):
    """Sphere with the unit disc around its minimum infeasible: constrained optimum f = 1."""
    J = sphere(X)
    return J, J >= 1.0


def _disc_nan(X):
    J = sphere(X)
    return np.where(J >= 1.0, J, np.nan)


@pytest.mark.parametrize("objective", [_disc_infeasible, _disc_nan])
@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
def test_infeasible_particles_never_become_best(variant, objective):
    rec = Recorder(objective)
    r = pso(rec, [(-3, 3), (-3, 3)], variant=variant, seed=2)
    J = np.concatenate([o[0] if isinstance(o, tuple) else o for o in rec.out])
    ok = np.concatenate([o[1] if isinstance(o, tuple) else np.isfinite(o) for o in rec.out])
    assert (~ok).any(), "the test needs some infeasible evaluations"
    assert r.infeasible_evaluations == int((~ok).sum())
    assert r.feasible and sphere(r.x[None])[0] >= 1.0
    assert r.f == J[ok].min()
    assert np.all(np.asarray(r.history) >= 1.0)


@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
def test_no_feasible_particle(variant):
    r = pso(lambda X: (sphere(X), np.zeros(len(X), bool)), [(-1, 1)], variant=variant, seed=0)
    assert not r.feasible and r.x is None and r.f == math.inf
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["f"] is None and d["x"] is None


def _flat(X):
    return np.zeros(len(X))


def test_appendix_d_countmax_fires_on_flat_function():
    """Appendix D breaks when m > countmax: the initial swarm plus countmax + 1 idle iterations."""
    r = pso(_flat, [(0, 1), (0, 1)], variant="appendix-d", seed=0)
    assert r.stop_reason == "stall"
    assert r.iterations == 1 + DEFAULTS["appendix-d"]["stall_iter"] + 1
    assert r.evaluations == 50 * r.iterations
    r3 = pso(_flat, [(0, 1)], variant="appendix-d", seed=0, stall_iter=3)
    assert r3.iterations == 5 and r3.stop_reason == "stall"
    rm = pso(_flat, [(0, 1)], variant="modern", seed=0, stall_iter=4)
    assert rm.iterations == 5 and rm.stop_reason == "stall"


def test_appendix_d_itermax_counts_generations():
    """An objective that always improves runs to tmax = 50 generations (initial swarm included)."""
    calls = iter(range(10 ** 6))
    r = pso(lambda X: np.full(len(X), -float(next(calls))), [(0, 1)], variant="appendix-d", seed=0)
    assert r.stop_reason == "max_iter" and r.iterations == 50 and r.evaluations == 2500


def test_result_to_dict_is_json():
    r = pso(sphere, [(-1, 1), (-2, 2)], seed=0, max_iter=20)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert set(d) >= {"x", "f", "iterations", "evaluations", "history", "stop_reason", "seed", "settings"}
    assert d["settings"]["variant"] == "modern" and len(d["history"]) == r.iterations


def test_progress_bar_runs(capsys):
    r = pso(sphere, [(-1, 1)], seed=0, max_iter=5, stall_iter=10, progress=True)
    assert r.iterations == 5
    assert "PSO modern" in capsys.readouterr().err


def _bad_shape(X):
    return np.zeros((len(X), 2))


def _bad_mask(X):
    return sphere(X), np.ones(len(X))


@pytest.mark.parametrize("kwargs, field", [
    ({"bounds": [1.0, 2.0]}, "bounds"),
    ({"bounds": [(1.0, 0.0)]}, "bounds"),
    ({"bounds": [(0.0, 1.0), (2.0, 2.0)]}, "bounds"),
    ({"bounds": [(0.0, math.inf)]}, "bounds"),
    ({"bounds": [(0.0, math.nan)]}, "bounds"),
    ({"bounds": [("a", "b")]}, "bounds"),
    ({"n_particles": 1}, "n_particles"),
    ({"n_particles": 2.5}, "n_particles"),
    ({"max_iter": 0}, "max_iter"),
    ({"stall_iter": 0}, "stall_iter"),
    ({"variant": "spso2011"}, "variant"),
    ({"boundary": "wrap"}, "boundary"),
    ({"c1": 1.0, "c2": 1.0}, r"c1 \+ c2"),
    ({"c1": -3.0}, "c1"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"objective": 3}, "objective"),
    ({"objective": _bad_shape}, "objective"),
    ({"objective": _bad_mask}, "objective"),
    ({"objective": lambda X: np.full(len(X), -np.inf)}, "objective"),
    ({"objective": lambda X: (sphere(X), X[:, 0] > 0, 1)}, "objective"),
])
def test_bad_input_names_the_field(kwargs, field):
    args = {"objective": sphere, "bounds": [(-1.0, 1.0)]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"^{field}"):
        pso(args.pop("objective"), args.pop("bounds"), **args)


def _needle(X):
    """Feasible only within 0.01 of (0.7, -0.3): a random swarm of 10 practically never hits it
    (its area is 8e-5 of the box); J is the distance to (0.705, -0.3)."""
    d = np.hypot(X[:, 0] - 0.7, X[:, 1] + 0.3)
    return np.hypot(X[:, 0] - 0.705, X[:, 1] + 0.3), d < 0.01


@pytest.mark.parametrize("variant", ["modern", "appendix-d"])
def test_seeded_positions_are_scored_first_and_the_result_is_never_worse(variant):
    seed_x = np.array([[0.7, -0.3], [0.5, 0.5]])
    rec = Recorder(_needle)
    r = pso(rec, [(-1, 1), (-1, 1)], variant=variant, n_particles=10, max_iter=6, stall_iter=6, seed=4,
            initial=seed_x)
    assert np.array_equal(rec.X[0][:2], seed_x)                        # generation 1 holds the seeds
    j_seed = float(_needle(seed_x)[0][0])
    assert rec.out[0][1][0] and r.history[0] == j_seed                 # the first one feasible, scored at once
    assert r.feasible and r.f <= j_seed and np.all(np.diff(r.history) <= 0)
    assert r.settings["n_initial"] == 2
    plain = pso(_needle, [(-1, 1), (-1, 1)], variant=variant, n_particles=10, max_iter=6, stall_iter=6, seed=4)
    assert not plain.feasible                                          # what seeding is for
    again = Recorder(_needle)
    pso(again, [(-1, 1), (-1, 1)], variant=variant, n_particles=10, max_iter=6, stall_iter=6, seed=4)
    assert np.array_equal(rec.X[0][2:], again.X[0][2:])                 # the other particles as unseeded
    twice = pso(_needle, [(-1, 1), (-1, 1)], variant=variant, n_particles=10, max_iter=6, stall_iter=6, seed=4,
                initial=seed_x)
    assert np.array_equal(twice.history, r.history) and np.array_equal(twice.x, r.x)


def test_a_seed_at_the_minimum_is_kept():
    """Seeded with the minimiser, the best can only stay there (ties keep the first particle)."""
    r = pso(sphere, [(-1, 1), (-2, 2)], seed=0, n_particles=5, max_iter=5, initial=[0.0, 0.0])
    assert r.f == 0.0 and np.array_equal(r.x, [0.0, 0.0]) and r.stop_reason == "max_iter"
    full = pso(sphere, [(-1, 1)], seed=0, n_particles=3, max_iter=2, initial=[[0.5], [0.1], [-0.2]])
    assert full.history[0] == pytest.approx(0.01)                      # k = n_particles: no random particle


@pytest.mark.parametrize("initial, message", [
    ([[0.0, 0.0]], r"shape \(k, 1\)"),
    ([[[0.0]]], "shape"),
    (np.zeros((0, 1)), "shape"),
    (np.zeros((6, 1)), "n_particles = 5"),
    ([[0.0], [np.nan]], r"finite, not so in rows \[1\]"),
    ([[np.inf]], "finite"),
    ([[0.5], [1.5]], r"row 1, dimension 0: 1.5 is outside the bounds \[-1.0, 1.0\]"),
    ([["a"]], "not an array of numbers"),
])
def test_bad_initial_positions_raise(initial, message):
    with pytest.raises(ValueError, match=f"^initial: .*{message}"):
        pso(sphere, [(-1.0, 1.0)], n_particles=5, seed=0, initial=initial)


def test_reproduce_section_3_pso_smoke(tmp_path):
    from dgenv.reproduce.section_3_pso import run

    s = run(str(tmp_path), seeds=2, progress=False)
    for name in ("tables_3_1_3_4.csv", "runs.csv", "report.md", "convergence.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert set(s["results"]) == set(FUNCTIONS)
    assert s["results"]["goldstein_price"]["modern"]["n_runs"] == 2
    assert all(s["checks"][f"{k}_printed_pso_within_tol_of_true_min"] for k in FUNCTIONS)
