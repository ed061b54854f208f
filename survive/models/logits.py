"""Dangers as logits: the sigmoid that turns a danger model's output into D, and the logs of D and 1 - D.

NumPy, no PyTorch: the models' snapshot and the planners both use them, so they stand below both.
"""

from __future__ import annotations

import numpy as np


def sigmoid(x: np.ndarray) -> np.ndarray:
    """The danger D = 1 / (1 + exp(-x)) of logits x, written with tanh so that large |x| does not overflow."""
    return 0.5 + 0.5 * np.tanh(0.5 * x)


def log_danger(logits: np.ndarray) -> np.ndarray:
    """log sigmoid(logits), computed without overflow: log D in (-inf, 0]."""
    return -np.logaddexp(0.0, -logits)


def log_survival(logits: np.ndarray) -> np.ndarray:
    """-log(1 - sigmoid(logits)) = log(1 + exp(logits)), computed without overflow: minus the log chance of
    not failing, in [0, inf)."""
    return np.logaddexp(0.0, logits)
