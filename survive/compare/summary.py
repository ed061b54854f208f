"""What a comparison's report says about one algorithm: its runs and, per run, steps, failures and seconds to solve.

Both :mod:`survive.compare.report` (which computes these) and :mod:`survive.compare.figures` (which draws them)
read it; it imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class AlgoSummary:
    """What the report says about one algorithm; every array is (runs,), one value per finished run."""

    algo: str
    runs: list[dict[str, Any]]  # finished without error
    failed: list[dict[str, Any]]
    steps: np.ndarray  # steps-to-solve per finished run, inf when unsolved
    budget: int
    stable: np.ndarray  # the first of two evaluations in a row at the threshold, inf when none
    failures_to_solve: np.ndarray  # training failures up to the solving step, inf when unsolved
    failures_total: np.ndarray  # training failures in the whole run
    train_s_to_solve: np.ndarray  # training seconds (evaluations excluded) to the solving step, inf if unsolved
    max_episode_steps: int | None = None

    @property
    def solved(self) -> int:
        return int(np.isfinite(self.steps).sum())

    def steps_at_budget(self) -> np.ndarray:
        """Steps-to-solve with unsolved runs counted at the budget (a lower bound for them)."""
        return np.where(np.isfinite(self.steps), self.steps, self.budget)

    def failures_at_budget(self) -> np.ndarray:
        """Failures before solving, an unsolved run's counted over its whole run (a lower bound for it)."""
        return np.where(np.isfinite(self.failures_to_solve), self.failures_to_solve, self.failures_total)

    def train_s_at_budget(self) -> np.ndarray:
        """Training seconds to solve, an unsolved run's its whole training time (a lower bound)."""
        whole = np.array([run["points"][-1]["train_s"] for run in self.runs], dtype=float)
        return np.where(np.isfinite(self.train_s_to_solve), self.train_s_to_solve, whole)
