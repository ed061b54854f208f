"""An agent's random generators: all from one seed, each a stream of its own.

Streams of their own, so that neither evaluating, predicting nor the amortized policy shifts what training
draws (``SeedSequence.spawn(4)``'s first three are ``spawn(3)``'s: the fourth, the policy's, changed no
earlier draw). Survive draws from no global generator: no ``np.random``, ``random`` or ``torch.manual_seed``.
"""

from __future__ import annotations

import numpy as np
import torch


class Generators:
    """The generators of an agent seeded with ``seed``.

    - ``training``: exploration, the planner's samples in training, and the seeds of envs given later;
    - ``predict``: ``predict(deterministic=False)``'s exploration and samples;
    - ``decision_key``: an int that seeds each deterministic decision (with the row's own inputs);
    - ``torch``: the models' initial weights and minibatches;
    - ``policy``: the amortized policy's initial weights and minibatches (``amortized``).

    The torch generators are seeded in place by :meth:`reseed`, since the models hold them.
    :meth:`env_seed` seeds an env's first reset.
    """

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self.torch, self.policy = torch.Generator(), torch.Generator()
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """Every stream from ``seed``; the next env reset is seeded again (:meth:`env_seed`)."""
        self.seed, self.env_seeded = seed, False
        streams = np.random.SeedSequence(seed).spawn(4)
        self.training = np.random.default_rng(streams[0])
        self.predict = np.random.default_rng(streams[1])
        self.decision_key = int(streams[2].generate_state(1)[0])
        self.torch.manual_seed(int(self.training.integers(2**62)))
        self.policy.manual_seed(int(streams[3].generate_state(1, np.uint64)[0] >> np.uint64(2)))

    def env_seed(self, fresh: bool) -> int | None:
        """The seed of an env's next reset: the seed itself for an agent that has not learned yet (``fresh``),
        one drawn from ``training`` for an env given later (after loading, or after :meth:`reseed`), None once
        the env has been seeded (it goes on with its own generator). ``env_seeded = False`` asks for a seed again."""
        if self.env_seeded:
            return None
        self.env_seeded = True
        return self.seed if fresh else int(self.training.integers(2**31))
