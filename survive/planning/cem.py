"""The cross-entropy method over action sequences (mbrl-lib's ``CEMOptimizer``), and how a plan found at one
step joins the search at the next (the warm start)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic

import numpy as np

from survive.batch_random import Random
from survive.planning.samplers import Fit, Sampler
from survive.planning.scores import pick_least
from survive.planning.world_model import WorldModel


def shifted(previous: np.ndarray) -> np.ndarray:
    """The previous plan moved on by the step just acted on, for the warm start: (batch, horizon[, d]) ->
    (batch, horizon[, d]), its last step repeated to fill the end (mbrl-lib's ``TrajectoryOptimizer``
    rolls its plan the same way; it fills the end with the middle of the action bounds, which discrete
    actions lack)."""
    return np.concatenate([previous[:, 1:], previous[:, -1:]], axis=1)


def join(drawn: np.ndarray, plan: np.ndarray, forced: int) -> np.ndarray:
    """A round's sequences (batch, n, horizon[, d]) with ``plan`` (batch, horizon[, d]), the warm start or
    the best so far, among them: in place of the last random sample, so a round scores as many sequences
    as it draws; where the round drew none (its n sequences are the ``forced`` first actions, one each),
    as one sequence more, so that no first action goes untried."""
    if drawn.shape[1] > forced:
        drawn[:, -1] = plan
        return drawn
    return np.concatenate([drawn, plan[:, None]], axis=1)


class CrossEntropy(Generic[Fit]):
    """The cross-entropy method over action sequences (mbrl-lib's ``CEMOptimizer``).

    Each of ``iterations`` rounds draws ``sequences`` sequences from the sampler's distribution, scores
    them, and refits the distribution to the ``elites`` best (a fraction ``smoothing`` of the way, as the
    sampler does it). The best sequence of any round is the result and joins the next round (elitism,
    :func:`join`), so a round never loses the best so far. One round is random shooting.
    """

    def __init__(
        self, sampler: Sampler[Fit], sequences: int, iterations: int = 1, elites: int = 8, smoothing: float = 0.7
    ) -> None:
        self.sampler, self.sequences, self.iterations = sampler, sequences, iterations
        self.elites, self.smoothing = min(elites, sequences), smoothing

    def optimize(
        self,
        models: WorldModel,
        score: Callable[[np.ndarray], np.ndarray],
        batch: int,
        horizon: int,
        rng: Random,
        first: np.ndarray | None = None,
        best: np.ndarray | None = None,
        least: Callable[[np.ndarray, int], np.ndarray] | None = None,
    ) -> np.ndarray:
        """The best sequence found for each row: (batch, horizon[, d]).

        score: sequences (batch, n, horizon[, d]) -> (batch, n), lower is better. ``first`` (batch, m,
        horizon[, d]): sequences that join the first round only, before its draws; ``best``: a plan that
        joins the first round as the best so far joins the later ones (the warm start). ``least``
        (sequences, how many lead them) -> scores: what the last round scores by, where only each row's
        best counts (no elites follow): :meth:`survive.planning.scores.LeastDanger.least`.
        """
        rows = np.arange(batch)
        fitted = self.sampler.start(models, batch, horizon)
        for iteration in range(self.iterations):
            drawn = self.sampler.draw(rng, models, fitted, (batch, self.sequences, horizon))
            if best is not None:
                drawn = join(drawn, best, models.n_candidates)
            if iteration == 0 and first is not None:
                drawn = np.concatenate([first, drawn], axis=1)
            last = iteration + 1 == self.iterations
            lead = first.shape[1] if iteration == 0 and first is not None else 0
            scores = least(drawn, lead) if last and least is not None else score(drawn)
            best = drawn[rows, pick_least(scores, rng)]
            if not last:
                elite = np.argsort(scores, axis=1, kind="stable")[:, : self.elites]  # (batch, elites)
                index = elite.reshape(*elite.shape, *([1] * (drawn.ndim - 2)))
                fitted = self.sampler.fit(np.take_along_axis(drawn, index, axis=1), fitted, self.smoothing)
        assert best is not None  # iterations >= 1
        return best
