"""The optimisers of a falsification, in the unit cube, minimising the candidates' robustness.

Each asks for a generation (``ask()``: ``population`` points of [0, 1]^d) and is told their
robustness (``tell(points, values)``); the search runs each generation's candidates x seeds as
one call of the campaign engine (lock-step batches). Every one is deterministic for its seed: the
same asks for the same tells, which is how a resumed search replays its journal.

- ``cmaes``: CMA-ES, the maintained ``cma`` package (bounds [0, 1], restarted with the next seed
  when it stops, its popsize the population);
- ``random``: uniform draws (a baseline);
- ``lhs``: a Latin hypercube each generation (``scipy.stats.qmc``; a baseline);
- ``tpe``: optuna's TPE sampler, only where optuna is installed.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import HylosError

NAMES = ("cmaes", "random", "lhs", "tpe")
SIGMA0 = 0.3  # CMA-ES's initial step, in the unit cube


def default_population(d: int) -> int:
    """The generation size: CMA-ES's own default (4 + 3 ln d), at least 8 (a generation x 5 seeds
    then fills the lock-step batches of a few cores). Not from the machine: the search must not
    depend on where it runs."""
    return max(8, 4 + int(3 * math.log(max(d, 1))))


class RandomSearch:
    def __init__(self, d: int, population: int, seed: int):
        self.d, self.population = d, population
        self.rng = np.random.default_rng(seed)

    def ask(self) -> list[np.ndarray]:
        return list(self.rng.random((self.population, self.d)))

    def tell(self, points, values) -> None:
        pass


class LatinHypercube(RandomSearch):
    def __init__(self, d: int, population: int, seed: int):
        from scipy.stats import qmc

        super().__init__(d, population, seed)
        self.sampler = qmc.LatinHypercube(d=d, rng=self.rng)

    def ask(self) -> list[np.ndarray]:
        return list(self.sampler.random(self.population))


class CMAES:
    """CMA-ES on [0, 1]^d from the centre. ``cma`` draws from numpy's global generator, which is
    swapped in for its calls only, so that nothing else moves it (and it moves nothing else). One
    key searched: a second, unused coordinate (``cma`` 4.6 fails to bound a 1-D search)."""

    def __init__(self, d: int, population: int, seed: int):
        import cma

        self.cma, self.d, self.population, self.seed = cma, d, population, seed
        self.restarts = 0
        self._new()

    def _new(self) -> None:
        saved = np.random.get_state()
        try:  # cma's seed 0 means "from the clock": seed + 1, and the restarts after
            self.es = self.cma.CMAEvolutionStrategy(
                [0.5] * max(self.d, 2), SIGMA0,
                {"bounds": [0.0, 1.0], "seed": self.seed * 1000 + self.restarts + 1, "popsize": self.population,
                 "verbose": -9, "verb_log": 0, "verb_disp": 0})
            self.state = np.random.get_state()
        finally:
            np.random.set_state(saved)

    def ask(self) -> list[np.ndarray]:
        if self.es.stop():
            self.restarts += 1
            self._new()
        saved = np.random.get_state()
        np.random.set_state(self.state)
        try:
            self.asked = self.es.ask()
            self.state = np.random.get_state()
        finally:
            np.random.set_state(saved)
        return [np.asarray(x, float)[: self.d] for x in self.asked]

    def tell(self, points, values) -> None:
        finite = [float(v) if math.isfinite(v) else 1e6 for v in values]  # no bound at all: +inf
        saved = np.random.get_state()
        np.random.set_state(self.state)
        try:
            self.es.tell(self.asked, finite)
            self.state = np.random.get_state()
        finally:
            np.random.set_state(saved)


class TPE:
    """optuna's TPE sampler over d floats in [0, 1]."""

    def __init__(self, d: int, population: int, seed: int):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.optuna, self.d, self.population = optuna, d, population
        self.study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
        self.dist = {f"x{i}": optuna.distributions.FloatDistribution(0.0, 1.0) for i in range(d)}
        self.trials: list = []

    def ask(self) -> list[np.ndarray]:
        self.trials = [self.study.ask(self.dist) for _ in range(self.population)]
        return [np.array([t.params[f"x{i}"] for i in range(self.d)]) for t in self.trials]

    def tell(self, points, values) -> None:
        for t, v in zip(self.trials, values):
            self.study.tell(t, float(v) if math.isfinite(v) else 1e6)


def check_optimiser(name: str) -> None:
    """Refuse an unknown optimiser, or one whose package is not installed, in one line."""
    import importlib.util

    if name not in NAMES:
        raise HylosError(f"--optimiser {name}: must be one of {', '.join(NAMES)}")
    need = {"cmaes": "cma", "tpe": "optuna"}.get(name)
    if need and importlib.util.find_spec(need) is None:
        raise HylosError(f"--optimiser {name}: needs the {need} package (pip install {need})")


def make(name: str, d: int, population: int, seed: int):
    check_optimiser(name)
    cls = {"cmaes": CMAES, "random": RandomSearch, "lhs": LatinHypercube, "tpe": TPE}[name]
    return cls(d, population, seed)
