"""Randomness per row of a batch, so that a batch of decisions equals the same decisions made one by one.

A greedy decision draws its samples from a generator seeded by the agent's seed and the row's own inputs
(its observation and plan). :class:`RowGenerators` keeps one such generator per row and answers the
planners' batch-shaped draws ``(batch, ...)`` by stacking each row's draw of ``(...)``: a row gets the
numbers it would get alone, whatever else is in the batch. That is what lets an evaluation step twenty
episodes through one ``predict`` call and score the actions a user's one-at-a-time loop takes (up to
float rounding of batched products, which could only flip a near-tie).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class RowGenerators:
    """Draws of shape (batch, ...), row i from ``generators[i]``; the subset of Generator planners use."""

    def __init__(self, generators: Sequence[np.random.Generator]) -> None:
        self.generators = list(generators)

    def _stack(self, size: Any, draw: Any) -> np.ndarray:
        shape = tuple(np.atleast_1d(size))
        if not shape or shape[0] != len(self.generators):
            raise ValueError(f"a draw for {len(self.generators)} rows must have shape (rows, ...), got {shape}")
        if len(self.generators) == 1:  # predict's one row: the same numbers without np.stack's cost
            return draw(self.generators[0], shape[1:])[None]
        return np.stack([draw(generator, shape[1:]) for generator in self.generators])

    def rows(self, mask: np.ndarray) -> RowGenerators:
        """The generators of the rows where ``mask`` (batch,) bool holds, for a draw on those rows alone."""
        return RowGenerators([g for g, keep in zip(self.generators, mask) if keep])

    def random(self, size: Any) -> np.ndarray:
        return self._stack(size, lambda g, rest: g.random(rest))

    def integers(self, low: int, high: int, size: Any) -> np.ndarray:
        return self._stack(size, lambda g, rest: g.integers(low, high, size=rest))

    def uniform(self, low: float, high: float, size: Any) -> np.ndarray:
        return self._stack(size, lambda g, rest: g.uniform(low, high, size=rest))

    def standard_normal(self, size: Any) -> np.ndarray:
        return self._stack(size, lambda g, rest: g.standard_normal(rest))


Random = np.random.Generator | RowGenerators
"""What a planner draws from: one generator for the whole batch (training), or one per row (greedy)."""
