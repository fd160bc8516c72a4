"""The paper's GA for many trials at once: one vectorised generation for every trial's population.

:func:`evolve_trials_batched` runs the same genetic algorithm as :func:`synergysim.evolve.ga.run_ga`
(pymoo's GA defaults there, Feldotto et al. 2022, Sec. "Genetic Algorithms to Compute Optimal
Muscle Activation") for a list of targets, but evaluates all trials' offspring in one call to the
resting-angle evaluator (:meth:`StaticRestingAngle.resting_angles`, one start angle and counter
torque per pattern) and so in one call to the fast torque evaluator per grid sweep. pymoo's
per-generation machinery (populations of objects, one problem per trial) is the larger part of a
study's GA time; here it is a few array operations per generation for all trials.

The operators are pymoo's defaults, re-implemented on arrays of shape (trials, population, n)
for the n channels of the torque function (:func:`~synergysim.evolve.objective.torque_channels`):

- initial population uniform in [0, 1];
- binary tournament selection on the loss (ties broken at random), from random permutations;
- simulated binary crossover (SBX: crossover probability 0.9 per mating, 0.5 per gene,
  distribution index 15, the two children exchanged per gene with probability 0.5);
- polynomial mutation (probability 0.9 per individual, ``min(0.5, 1/n)`` per gene as pymoo's PM,
  1/7 for the knee's seven channels, distribution index 20);
- the max-gene repair (:func:`rescale_max_gene`) after creation and variation (``max_gene``);
- duplicate elimination: an offspring equal to a parent, to an earlier offspring or to another
  of its round is dropped and mating repeated (at most 100 rounds, as pymoo);
- elitist survival of the best ``population`` of parents and offspring by the loss of
  :class:`RestingAngleObjective`, the same function :func:`~synergysim.evolve.objective.paper_loss`
  (``1 - fitness + tie_break * relative torque residual``) with one target per pattern.

Every trial draws its random numbers from its own ``numpy.random.Generator`` seeded with its
seed, in an order that depends only on that trial, and every pattern's resting angle depends
only on that pattern: a trial's result is the same whether it runs alone or with others
(``tests/evolve/test_batched.py``). The random stream differs from pymoo's, so a trial's result
is not pymoo's for the same seed; the test there holds the distribution of results over seeds
to pymoo's.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from synergysim.errors import InputError
from synergysim.evolve.objective import (
    EvolveTarget,
    StaticRestingAngle,
    TorqueFunction,
    check_search_size,
    paper_loss,
    rescale_max_gene,
    torque_channels,
)
from synergysim.evolve.result import EvolveResult
from synergysim.schema import default

#: pymoo's defaults (pymoo.operators.crossover.sbx.SBX, pymoo.operators.mutation.pm.PM, core.crossover).
CROSSOVER_PROBABILITY = 0.9
CROSSOVER_GENE_PROBABILITY = 0.5
CROSSOVER_ETA = 15.0
CROSSOVER_EXCHANGE_PROBABILITY = 0.5
MUTATION_PROBABILITY = 0.9
MUTATION_ETA = 20.0
MAX_MATING_ROUNDS = 100


def mutation_gene_probability(n_channels: int) -> float:
    """pymoo's PM probability of mutating each gene: ``min(0.5, 1 / n)`` (1/7 for the knee)."""
    return min(0.5, 1 / n_channels)


def evolve_trials_batched(
    torque_function: TorqueFunction,
    targets: Sequence[EvolveTarget],
    *,
    generations: int = default("evolve", "generations"),
    population: int = default("evolve", "population"),
    seeds,
    max_gene: bool = True,
    tie_break: float = 1e-6,
    evaluator: StaticRestingAngle | None = None,
) -> list[EvolveResult]:
    """Evolve one activation pattern per target with the paper's GA, all trials batched.

    Parameters
    ----------
    torque_function : TorqueFunction
        The joint (e.g. :func:`synergysim.protocol.knee_torque_function`); its ``channels`` are
        the genes.
    targets : sequence of EvolveTarget
        One per trial (:func:`synergysim.evolve.make_target` of the same torque function); they
        may differ in angle and torque.
    generations : int, default=20
        Number of generations including the initial one (the paper: "around 20").
    population : int, default=50
        Population size (and offspring per generation) of every trial.
    seeds : sequence of int
        One non-negative seed per target; trial ``i`` uses ``numpy.random.default_rng(seeds[i])``.
    max_gene : bool, default=True
        The paper's rule that every pattern's largest activation is 1 (a repair after creation
        and variation).
    tie_break : float, default=1e-6
        Weight of the relative torque residual in the loss (see :class:`RestingAngleObjective`).
    evaluator : StaticRestingAngle, optional
        The resting-angle evaluator (default: ``StaticRestingAngle(torque_function)``).

    Returns
    -------
    list of EvolveResult
        In the order of ``targets``; ``solver`` is ``"ga"``, ``info["batched"]`` is True.

    Examples
    --------
    >>> from synergysim.evolve import LinearKneeTorque, make_target
    >>> knee = LinearKneeTorque()
    >>> targets = [make_target(knee, angle_deg=a, target_torque_nm=100.0) for a in (30.0, 60.0)]
    >>> results = evolve_trials_batched(knee, targets, seeds=[1, 2])
    >>> [bool(r.torque_error < 0.05) for r in results], [float(r.activations.max()) for r in results]
    ([True, True], [1.0, 1.0])
    """
    targets = list(targets)
    if not targets or not all(isinstance(t, EvolveTarget) for t in targets):
        raise InputError("targets", "expected a non-empty sequence of EvolveTarget (from synergysim.evolve.make_target)")
    channels = torque_channels(torque_function)
    other = next((t.channels for t in targets if tuple(t.channels) != channels), None)
    if other is not None:
        raise InputError("targets", f"a target's channels {' '.join(other)} are not the torque function's {' '.join(channels)}")
    seeds = _check_seeds(seeds, len(targets))
    check_search_size(generations, population)
    generations, population = int(generations), int(population)
    if not isinstance(tie_break, (int, float, np.floating, np.integer)) or not np.isfinite(tie_break) or tie_break < 0:
        raise InputError("tie_break", f"must be a finite number >= 0, got {tie_break!r}")
    if not isinstance(max_gene, (bool, np.bool_)):
        raise InputError("max_gene", f"must be True or False, got {max_gene!r}")
    resting = StaticRestingAngle(torque_function) if evaluator is None else evaluator
    if not hasattr(resting, "resting_angles"):
        raise InputError("evaluator", "the batched GA needs an evaluator with resting_angles() (StaticRestingAngle)")
    batch = _Batch(torque_function, targets, resting, bool(max_gene), float(tie_break), len(channels))
    rngs = [np.random.default_rng(seed) for seed in seeds]
    return batch.run(rngs, seeds, generations, population)


def _check_seeds(seeds, n_targets: int) -> list[int]:
    try:
        values = [s for s in seeds]
    except TypeError:
        raise InputError("seeds", f"expected one integer seed per target ({n_targets}), got {seeds!r}") from None
    if len(values) != n_targets:
        raise InputError("seeds", f"expected one seed per target ({n_targets}), got {len(values)}")
    out = []
    for s in values:
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0:
            raise InputError("seeds", f"every seed must be a non-negative integer, got {s!r}")
        out.append(int(s))
    return out


class _Batch:
    """The trials' fixed data and the batched fitness evaluation."""

    def __init__(self, torque_function, targets, resting, max_gene, tie_break, n_channels):
        self.torque_function = torque_function
        self.n_channels = n_channels
        self.targets = targets
        self.resting = resting
        self.max_gene = max_gene
        self.tie_break = tie_break
        self.angle = np.array([t.angle_deg for t in targets], dtype=float)
        self.counter = np.array([t.counter_torque_nm for t in targets], dtype=float)
        self.torque = np.array([t.target_torque_nm for t in targets], dtype=float)
        # a StaticRestingAngle of this torque function (its resting_angles not replaced) gives the
        # muscle torque at the start angle with the resting angles
        self._with_torque = (isinstance(resting, StaticRestingAngle) and resting.torque_function is torque_function
                             and type(resting).resting_angles is StaticRestingAngle.resting_angles)
        self._repeated = None  # each trial's angle, counter torque and target torque, once per pattern

    def prepare(self, X):
        X = np.clip(np.asarray(X, dtype=float), 0.0, 1.0)
        return rescale_max_gene(X) if self.max_gene else X

    def evaluate(self, X, *, prepared: bool = False):
        """Loss, fitness, resting angle and torque of patterns X (trials, m, n), one batched call.

        ``prepared``: X as the GA makes them, in [0, 1] and, with ``max_gene``, rescaled so each
        pattern's largest gene is 1; :meth:`prepare` would return them unchanged (clipping
        changes nothing, and a pattern whose largest gene is 1 is divided by 1), so it is skipped."""
        A = np.asarray(X, dtype=float) if prepared else self.prepare(X)
        k, n, _ = A.shape
        flat = A.reshape(k * n, self.n_channels)
        if self._repeated is None or self._repeated[0].size != k * n:
            self._repeated = tuple(np.repeat(v, n) for v in (self.angle, self.counter, self.torque))
        angle, counter, target_torque = self._repeated
        if self._with_torque:  # the evaluator's muscle torque at the start angle: the trial's angle
            resting, torque = self.resting.resting_angles_and_torque(flat, start_angle_deg=angle, counter_torque_nm=counter)
        else:
            resting = self.resting.resting_angles(flat, start_angle_deg=angle, counter_torque_nm=counter)
            torque = self.torque_function.muscle_torque(angle, flat)
        resting, torque = np.asarray(resting, dtype=float), np.asarray(torque, dtype=float)
        loss, fitness = paper_loss(resting, torque, target_angle_deg=angle, target_torque_nm=target_torque,
                                   tie_break=self.tie_break)
        return {"activations": A, "loss": loss.reshape(k, n), "fitness": fitness.reshape(k, n),
                "resting_angle_deg": resting.reshape(k, n), "knee_torque_nm": torque.reshape(k, n)}

    def run(self, rngs, seeds, generations, population):
        k = len(rngs)
        X = np.stack([g.random((population, self.n_channels)) for g in rngs])
        if self.max_gene:
            X = rescale_max_gene(X)
        values = self.evaluate(X, prepared=True)
        n_eval = population
        histories = [[] for _ in range(k)]
        self._record(histories, values, 1, n_eval)
        rows = np.arange(k)[:, None]
        for generation in range(2, generations + 1):
            offspring = _offspring(X, values["loss"], rngs, population, self.max_gene)
            new = self.evaluate(offspring, prepared=True)
            n_eval += population
            merged = {key: np.concatenate([values[key], new[key]], axis=1) for key in values}
            merged_X = np.concatenate([X, offspring], axis=1)
            order = np.argsort(merged["loss"], axis=1, kind="stable")[:, :population]  # elitist survival
            values = {key: value[rows, order] for key, value in merged.items()}
            X = merged_X[rows, order]
            self._record(histories, values, generation, n_eval)
        results = []
        for i, target in enumerate(self.targets):
            best = int(np.argmin(values["loss"][i]))
            activations = values["activations"][i, best].copy()
            results.append(EvolveResult(
                solver="ga",
                target=target,
                activations=activations,
                knee_torque_nm=float(values["knee_torque_nm"][i, best]),
                resting_angle_deg=float(values["resting_angle_deg"][i, best]),
                fitness=float(values["fitness"][i, best]),
                history=histories[i],
                population=values["activations"][i].copy(),
                seed=int(seeds[i]),
                n_evaluations=int(n_eval),
                info={"evaluator": getattr(self.resting, "name", "custom"), "max_gene": self.max_gene,
                      "tie_break": self.tie_break, "batched": True,
                      "equilibrium_stable": _stable(self.torque_function, target, activations)},
            ))
        return results

    @staticmethod
    def _record(histories, values, generation, n_eval):
        best_now = values["fitness"].max(axis=1)
        mean_now = values["fitness"].mean(axis=1)
        for history, best, mean in zip(histories, best_now, mean_now):
            best = float(best)
            if history:
                best = max(best, history[-1]["best_fitness"])
            history.append({"generation": generation, "best_fitness": best, "mean_fitness": float(mean), "n_evaluations": n_eval})


def _stable(torque_function, target, activations) -> bool:
    from synergysim.evolve.search import equilibrium_is_stable

    return equilibrium_is_stable(torque_function, target, activations)


# ----------------------------------------------------------------------------- operators
# Every operator takes arrays whose first axis is the trial and one Generator per trial; each
# trial's draws are made from its own Generator with shapes that depend only on that trial.


def _offspring(X, loss, rngs, n_offspring, max_gene):
    """``n_offspring`` new, distinct patterns per trial: tournament, SBX, PM, repair, no duplicates."""
    k, population, n_channels = X.shape
    n_matings = math.ceil(n_offspring / 2)
    kept = np.empty((k, n_offspring, n_channels))
    count = np.zeros(k, dtype=int)  # offspring kept so far per trial
    slots = np.arange(n_offspring)
    active = np.arange(k)
    for _ in range(MAX_MATING_ROUNDS):
        subset = [rngs[i] for i in active]
        parents = _tournament(loss[active], subset, n_matings)
        rows = np.arange(active.size)[:, None]
        here = X[active]
        first, second = here[rows, parents[..., 0]], here[rows, parents[..., 1]]
        children = _mutate(_sbx(first, second, subset), subset)
        if max_gene:
            children = rescale_max_gene(children)
        so_far = count[active]
        existing = np.concatenate([here, kept[active]], axis=1)
        valid = np.concatenate([np.ones((active.size, population), bool), slots[None, :] < so_far[:, None]], axis=1)
        fresh = _fresh(children, existing, valid)
        rank = np.cumsum(fresh, axis=1)  # 1 for a trial's first fresh candidate, 2 for its second, ...
        take = fresh & (rank <= (n_offspring - so_far)[:, None])
        trial, candidate = np.nonzero(take)
        kept[active[trial], so_far[trial] + rank[trial, candidate] - 1] = children[trial, candidate]
        count[active] = so_far + take.sum(axis=1)
        active = active[count[active] < n_offspring]
        if not active.size:
            break
    for i in active:  # no distinct offspring within the rounds (a collapsed population): repeat parents
        short = n_offspring - count[i]
        kept[i, count[i]:] = X[i][np.arange(short) % population]
    return kept


def _fresh(candidates, existing, valid):
    """Which ``candidates`` (trials, c, n) are equal to none of the ``existing`` rows (trials, e,
    n) marked ``valid`` (trials, e) nor to an earlier candidate of their trial (rows compared by
    their bytes, -0.0 made 0.0 first, so equal exactly as ``==`` is): (trials, c) booleans."""
    fresh = np.ones(candidates.shape[:2], bool)
    keys, known = _row_bytes(candidates), _row_bytes(existing)
    for trial, (rows, old, ok) in enumerate(zip(keys, known, valid.tolist())):
        seen = {key for key, use in zip(old, ok) if use}
        for index, key in enumerate(rows):
            if key in seen:
                fresh[trial, index] = False
            else:
                seen.add(key)
    return fresh


def _row_bytes(rows):
    """Each row of ``rows`` (trials, m, n) as bytes, -0.0 made 0.0: nested lists (trials, m)."""
    rows = np.ascontiguousarray(rows + 0.0)
    return rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[-1]))).reshape(rows.shape[:-1]).tolist()


def _drop_duplicates(candidates, existing):
    """Candidates (c, n) equal to none of ``existing`` (e, n) nor to an earlier candidate, in
    order (:func:`_fresh` of one trial)."""
    candidates, existing = np.asarray(candidates, dtype=float), np.asarray(existing, dtype=float)
    return candidates[_fresh(candidates[None], existing[None], np.ones((1, existing.shape[0]), bool))[0]]


def _tournament(loss, rngs, n_matings):
    """Binary tournament on ``loss`` (k, population): parent indices (k, n_matings, 2)."""
    k, population = loss.shape
    n_random = n_matings * 2 * 2
    n_perms = math.ceil(n_random / population)
    keys, coin = np.empty((k, n_perms, population)), np.empty((k, n_matings * 2))
    for g, key, toss in zip(rngs, keys, coin):  # each trial's draws into its rows, in its own order
        g.random(out=key)
        g.random(out=toss)
    P = np.argsort(keys, axis=-1).reshape(k, -1)[:, :n_random].reshape(k, n_matings * 2, 2)  # random permutations
    coin = coin < 0.5
    rows = np.arange(k)[:, None]
    a, b = P[..., 0], P[..., 1]
    la, lb = loss[rows, a], loss[rows, b]
    winner = np.where(la < lb, a, np.where(lb < la, b, np.where(coin, a, b)))
    return winner.reshape(k, n_matings, 2)


def _sbx_betaq(beta, u, eta):
    alpha = 2.0 - np.power(beta, -(eta + 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        low = np.power(u * alpha, 1.0 / (eta + 1.0))
        high = np.power(1.0 / (2.0 - u * alpha), 1.0 / (eta + 1.0))
    return np.where(u <= 1.0 / alpha, low, high)


def _sbx(first, second, rngs):
    """Simulated binary crossover on [0, 1] genes (pymoo's SBX): children (k, 2 * m, n)."""
    k, m, n_var = first.shape
    mating, draws = np.empty((k, m)), np.empty((k, 3, m, n_var))  # draws: gene crossed, spread, exchange
    for g, mate, draw in zip(rngs, mating, draws):
        g.random(out=mate)
        g.random(out=draw)
    mating = mating < CROSSOVER_PROBABILITY
    cross = (draws[:, 0] < CROSSOVER_GENE_PROBABILITY) & (np.abs(first - second) > 1e-14) & mating[..., None]
    u = draws[:, 1]
    smaller = first < second
    y1, y2 = np.minimum(first, second), np.maximum(first, second)
    delta = np.where(cross, y2 - y1, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c1 = 0.5 * ((y1 + y2) - _sbx_betaq(1.0 + 2.0 * y1 / delta, u, CROSSOVER_ETA) * delta)
        c2 = 0.5 * ((y1 + y2) + _sbx_betaq(1.0 + 2.0 * (1.0 - y2) / delta, u, CROSSOVER_ETA) * delta)
    child1, child2 = np.where(smaller, c1, c2), np.where(smaller, c2, c1)
    exchange = (draws[:, 2] < CROSSOVER_EXCHANGE_PROBABILITY) ^ (first > second)
    child1, child2 = np.where(exchange, child2, child1), np.where(exchange, child1, child2)
    out1 = np.clip(np.where(cross, child1, first), 0.0, 1.0)
    out2 = np.clip(np.where(cross, child2, second), 0.0, 1.0)
    return np.concatenate([out1, out2], axis=1)


def _mutate(X, rngs):
    """Polynomial mutation on [0, 1] genes (pymoo's PM)."""
    k, n, n_var = X.shape
    draws, individual = np.empty((k, 2, n, n_var)), np.empty((k, n))  # draws: gene mutated, spread
    for g, draw, one in zip(rngs, draws, individual):
        g.random(out=draw)
        g.random(out=one)
    individual = individual <= MUTATION_PROBABILITY
    mutate = (draws[:, 0] < mutation_gene_probability(n_var)) & individual[..., None]
    u = draws[:, 1]
    power = 1.0 / (MUTATION_ETA + 1.0)
    with np.errstate(invalid="ignore"):
        down = np.power(2.0 * u + (1.0 - 2.0 * u) * np.power(1.0 - X, MUTATION_ETA + 1.0), power) - 1.0
        up = 1.0 - np.power(2.0 * (1.0 - u) + 2.0 * (u - 0.5) * np.power(X, MUTATION_ETA + 1.0), power)
    delta = np.where(u <= 0.5, down, up)
    return np.where(mutate, np.clip(X + delta, 0.0, 1.0), X)
