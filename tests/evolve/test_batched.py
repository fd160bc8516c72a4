"""The batched GA (synergysim.evolve.batched): batching invariance, held to pymoo's GA, max-gene, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from synergysim.errors import InputError
from synergysim.evolve import RestingAngleObjective, StaticRestingAngle, make_target
from synergysim.evolve.batched import evolve_trials_batched

NATURAL = np.array([0.8, 1.0, 0.7, 0.1, 0.15, 0.1, 0.05])
#: (angle deg, target torque N·m) of the analytic knee: stable and near-flat balances, a small torque
TRIALS = [(30.0, 80.0), (60.0, 150.0), (90.0, 60.0)]
SEEDS = list(range(1, 13))


def _targets(knee, trials=TRIALS):
    return [make_target(knee, angle_deg=a, target_torque_nm=t) for a, t in trials]


def _same(a, b):
    assert np.array_equal(a.activations, b.activations)
    assert np.array_equal(a.population, b.population)
    assert a.fitness == b.fitness and a.knee_torque_nm == b.knee_torque_nm and a.resting_angle_deg == b.resting_angle_deg
    assert a.history == b.history and a.seed == b.seed


def _pymoo(knee, targets, seeds):
    from synergysim.evolve.ga import run_ga

    return [[run_ga(RestingAngleObjective(knee, t, StaticRestingAngle(knee)), seed=s) for s in seeds] for t in targets]


def _batched(knee, targets, seeds):
    flat = evolve_trials_batched(knee, [t for t in targets for _ in seeds], seeds=[s for _ in targets for s in seeds])
    return [flat[i * len(seeds):(i + 1) * len(seeds)] for i in range(len(targets))]


def _not_worse(batched, pymoo, *, factor):
    """Median torque error within ``factor`` of pymoo's per trial; the pooled errors and losses
    not stochastically greater (one-sided Mann-Whitney U, p < 0.05 fails)."""
    report = []
    for runs_b, runs_p in zip(batched, pymoo):
        err_b = np.median([r.torque_error for r in runs_b])
        err_p = np.median([r.torque_error for r in runs_p])
        report.append((err_b, err_p))
        assert err_b <= factor * err_p + 1e-9, report
    for metric in (lambda r: r.torque_error, lambda r: 1.0 - r.fitness):
        b = [metric(r) for runs in batched for r in runs]
        p = [metric(r) for runs in pymoo for r in runs]
        assert mannwhitneyu(b, p, alternative="greater").pvalue >= 0.05, (report, np.median(b), np.median(p))


# ------------------------------------------------------------------ the per-pattern evaluator


def test_resting_angles_per_pattern_equal_the_scalar_evaluator(knee):
    resting = StaticRestingAngle(knee)
    A = np.random.default_rng(0).random((300, 7))
    starts, counters = [], []
    expected = []
    for angle, counter in ((5.0, 10.0), (30.0, 60.0), (60.0, 120.0), (90.0, 20.0), (119.0, -30.0)):
        expected.append(resting(A, start_angle_deg=angle, counter_torque_nm=counter))
        starts.append(np.full(len(A), angle))
        counters.append(np.full(len(A), counter))
    got = resting.resting_angles(np.vstack([A] * 5), start_angle_deg=np.concatenate(starts), counter_torque_nm=np.concatenate(counters))
    np.testing.assert_array_equal(got, np.concatenate(expected))


# ------------------------------------------------------------------ (a) batching invariance


def test_results_do_not_depend_on_how_trials_are_batched(knee):
    trials = [(20.0, 40.0), (30.0, 80.0), (45.0, 120.0), (60.0, 150.0), (90.0, 60.0), (30.0, 80.0)]
    targets = _targets(knee, trials)
    seeds = [3, 1, 4, 1, 5, 1]
    together = evolve_trials_batched(knee, targets, seeds=seeds, generations=8)
    alone = [evolve_trials_batched(knee, [t], seeds=[s], generations=8)[0] for t, s in zip(targets, seeds)]
    split = evolve_trials_batched(knee, targets[:2], seeds=seeds[:2], generations=8) + evolve_trials_batched(
        knee, targets[2:], seeds=seeds[2:], generations=8
    )
    reordered = evolve_trials_batched(knee, targets[::-1], seeds=seeds[::-1], generations=8)[::-1]
    for a, b, c, d in zip(together, alone, split, reordered):
        _same(a, b)
        _same(a, c)
        _same(a, d)
    # the same trial and seed twice in one batch, and different seeds differ
    _same(together[1], together[5])
    assert not np.array_equal(together[1].population, evolve_trials_batched(knee, [targets[1]], seeds=[2], generations=8)[0].population)


# ------------------------------------------------------------------ (b) held to pymoo's GA


def test_batched_ga_is_no_worse_than_pymoo_on_the_analytic_knee(knee):
    targets = _targets(knee)
    batched = _batched(knee, targets, SEEDS)
    pymoo = _pymoo(knee, targets, SEEDS)
    _not_worse(batched, pymoo, factor=2.0)
    for runs in batched:
        assert all(len(r.history) == 20 and r.n_evaluations == 1000 for r in runs)
        assert all(np.all(np.diff(r.best_fitness_by_generation()) >= 0) for r in runs)


@pytest.fixture(scope="module")
def opensim_knee():
    from synergysim.model import build_knee_model
    from synergysim.protocol import knee_torque_function

    return knee_torque_function(build_knee_model())


def test_batched_ga_is_no_worse_than_pymoo_on_the_opensim_knee(opensim_knee):
    # 20 deg: a stable balance; 60 deg: past the model's torque peak (judged by torque error)
    targets = [make_target(opensim_knee, angle_deg=a, natural_activations=NATURAL) for a in (20.0, 60.0)]
    seeds = list(range(1, 11))
    batched = _batched(opensim_knee, targets, seeds)
    pymoo = _pymoo(opensim_knee, targets, seeds)
    _not_worse(batched, pymoo, factor=2.0)
    assert all(r.torque_error < 0.02 for runs in batched for r in runs)
    # the per-pattern evaluator equals the scalar one on the fast evaluator, and invariance holds
    resting = StaticRestingAngle(opensim_knee)
    A = np.random.default_rng(1).random((200, 7))
    for t in targets:
        np.testing.assert_array_equal(
            resting.resting_angles(A, start_angle_deg=np.full(200, t.angle_deg), counter_torque_nm=t.counter_torque_nm),
            resting(A, start_angle_deg=t.angle_deg, counter_torque_nm=t.counter_torque_nm),
        )
    _same(batched[1][3], evolve_trials_batched(opensim_knee, [targets[1]], seeds=[seeds[3]])[0])


# ------------------------------------------------------------------ (c) the max-gene rule


def test_every_returned_pattern_has_its_largest_gene_at_one(knee):
    results = evolve_trials_batched(knee, _targets(knee), seeds=[1, 2, 3], generations=6)
    for r in results:
        assert r.activations.max() == 1.0
        np.testing.assert_array_equal(r.population.max(axis=1), 1.0)
        assert np.all((r.population >= 0) & (r.population <= 1))
    free = evolve_trials_batched(knee, _targets(knee), seeds=[1, 2, 3], generations=6, max_gene=False)
    assert any(r.population.max(axis=1).min() < 1.0 for r in free)
    assert all(r.info["max_gene"] is False and r.info["batched"] for r in free)


# ------------------------------------------------------------------ (d) bad input


@pytest.mark.parametrize(
    "change, name",
    [
        ({"targets": []}, "targets"),
        ({"targets": [(30.0, 80.0)]}, "targets"),
        ({"seeds": [1, 2]}, "seeds"),
        ({"seeds": 7}, "seeds"),
        ({"seeds": [1, 2, -3]}, "seeds"),
        ({"seeds": [1, 2, 3.5]}, "seeds"),
        ({"generations": 0}, "generations"),
        ({"population": 1}, "population"),
        ({"tie_break": -1.0}, "tie_break"),
        ({"tie_break": float("nan")}, "tie_break"),
        ({"max_gene": "yes"}, "max_gene"),
    ],
)
def test_bad_input_names_the_parameter(knee, change, name):
    options = {"targets": _targets(knee), "seeds": [1, 2, 3], **change}
    targets = options.pop("targets")
    with pytest.raises(InputError) as raised:
        evolve_trials_batched(knee, targets, **options)
    assert raised.value.source == name


# ------------------------------------------------------------------ the study's [evolve] batched option


def test_study_evolve_batched_option(opensim_knee):
    from synergysim.evolve import evolve_activations
    from synergysim.model import build_knee_model
    from synergysim.study.config import load_config
    from synergysim.study.stages import _evolve_trial, _evolve_trials_batched, evolve_batched, unit_seed

    model = build_knee_model()
    target_torque = float(opensim_knee.muscle_torque(20.0, NATURAL[None, :])[0])
    keys = {"subject": "S1", "angle_deg": 20.0, "trial": 1}
    sizes = {"generations": 6, "population": 12, "runs": 2}
    default = load_config(None, overrides={"evolve": sizes})
    assert default["evolve"]["batched"] == "auto" and evolve_batched(default["evolve"])  # the ga batches
    pymoo = load_config(None, overrides={"evolve": {**sizes, "batched": False}})
    assert not evolve_batched(pymoo["evolve"])
    _, rows = _evolve_trial(keys, "u1", 20.0, NATURAL, target_torque, model, pymoo)
    seeds = [unit_seed(1, "u1"), unit_seed(2, "u1")]
    # batched = false: the per-trial pymoo GA, as before
    for row, seed in zip(rows, seeds):
        alone = evolve_activations(opensim_knee, angle_deg=20.0, target_torque_nm=target_torque, natural_activations=NATURAL,
                                   seed=seed, generations=6, population=12)
        assert row["seed"] == seed and row["fitness"] == alone.fitness and row["evolved_torque_nm"] == alone.knee_torque_nm
        assert row["batched"] is False
    [done] = _evolve_trials_batched([(keys, "u1", 20.0, NATURAL, target_torque, model)], default)
    target = make_target(opensim_knee, angle_deg=20.0, target_torque_nm=target_torque, natural_activations=NATURAL)
    expected = evolve_trials_batched(opensim_knee, [target, target], seeds=seeds, generations=6, population=12)
    assert [r["fitness"] for r in done["comparison"]] == [r.fitness for r in expected]
    assert all(r["batched"] for r in done["comparison"])
    assert len(done["evolved"]) == 14 and [r["seed"] for r in done["comparison"]] == seeds
    cmaes = load_config(None, overrides={"evolve": {"solver": "cmaes", "batched": True}})
    with pytest.raises(InputError, match="batched"):
        evolve_batched(cmaes["evolve"])


def test_duplicate_elimination_keeps_the_first_new_rows_in_order():
    # pymoo's rule: an offspring equal to a parent or to an earlier offspring is dropped; -0.0 == 0.0
    from synergysim.evolve.batched import _drop_duplicates

    existing = np.array([[0.0, 1.0], [0.5, 0.5]])
    candidates = np.array([[0.5, 0.5], [0.2, 0.3], [-0.0, 1.0], [0.2, 0.3], [0.3, 0.2], [0.2, 0.3]])
    np.testing.assert_array_equal(_drop_duplicates(candidates, existing), [[0.2, 0.3], [0.3, 0.2]])
    assert _drop_duplicates(candidates[:0], existing).shape == (0, 2)
    np.testing.assert_array_equal(_drop_duplicates(candidates, existing[:0]),
                                  [[0.5, 0.5], [0.2, 0.3], [-0.0, 1.0], [0.3, 0.2]])


def test_duplicates_are_found_per_trial_against_the_valid_rows_only():
    # the batched check of all trials at once: trial 0's third candidate repeats a parent, its
    # fourth an earlier candidate; trial 1's first equals a row marked not valid (a free slot of
    # the offspring array) and is kept, its second equals a valid kept offspring (-0.0 == 0.0)
    from synergysim.evolve.batched import _fresh

    existing = np.array([[[0.1, 0.2], [0.3, 0.4], [9.0, 9.0]],
                         [[0.5, 0.6], [0.0, 0.7], [0.8, 0.9]]])
    valid = np.array([[True, True, False], [True, True, False]])
    candidates = np.array([[[0.2, 0.2], [0.4, 0.4], [0.3, 0.4], [0.2, 0.2]],
                           [[0.8, 0.9], [-0.0, 0.7], [0.8, 0.9], [0.1, 0.1]]])
    np.testing.assert_array_equal(_fresh(candidates, existing, valid),
                                  [[True, True, False, False], [True, False, False, True]])


def test_the_search_gives_the_muscle_torque_at_the_start_bit_for_bit(opensim_knee):
    # what the batched GA takes instead of calling muscle_torque again: the torque function's own
    # numbers at each pattern's start angle, and the same resting angles as resting_angles
    resting = StaticRestingAngle(opensim_knee)
    rng = np.random.default_rng(7)
    A = rng.random((120, 7))
    start = rng.choice([0.0, 20.0, 60.0, 90.0], 120)
    counter = rng.uniform(-20.0, 150.0, 120)
    angles, torque = resting.resting_angles_and_torque(A, start_angle_deg=start, counter_torque_nm=counter)
    np.testing.assert_array_equal(torque, opensim_knee.muscle_torque(start, A))
    np.testing.assert_array_equal(angles, resting.resting_angles(A, start_angle_deg=start, counter_torque_nm=counter))
    assert np.ptp(angles) > 10.0  # the patterns come to rest at different angles
