"""The agent's random generators (survive.seeding): one stream each, all fixed by the seed alone."""

import numpy as np
import torch

from survive.seeding import Generators


def _first_draws(generators):
    return (
        int(generators.training.integers(2**31)),
        int(generators.predict.integers(2**31)),
        generators.decision_key,
        int(torch.randint(2**31, (1,), generator=generators.torch)),
        int(torch.randint(2**31, (1,), generator=generators.policy)),
    )


def test_each_stream_is_fixed_by_the_seed_alone():
    # pinned: how each stream comes from the seed decides every run of every seed, and seed-0 runs are
    # pinned in turn by tools/fingerprint.json; a change here is a change of results, for the CHANGELOG
    assert _first_draws(Generators(0)) == (11774667, 1421746522, 3241444873, 1951915282, 1814348986)
    draws = _first_draws(Generators(7))
    assert draws == _first_draws(Generators(7))
    assert len(set(draws)) == len(draws)  # no two streams alike


def test_reseeding_starts_every_stream_again_and_asks_for_an_env_seed_once():
    generators = Generators(3)
    first = _first_draws(generators)
    assert generators.env_seed(fresh=True) == 3
    assert generators.env_seed(fresh=True) is None  # the env goes on with its own generator
    generators.reseed(3)
    assert _first_draws(generators) == first
    generators.reseed(3)  # an env given later (after loading): a seed drawn from the training stream
    expected = np.random.default_rng(np.random.SeedSequence(3).spawn(4)[0])
    expected.integers(2**62)  # the draw that seeded the torch stream
    assert generators.env_seed(fresh=False) == int(expected.integers(2**31))
