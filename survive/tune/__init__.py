"""``survive tune``: Optuna's search for the SurviveConfig that fails least and solves soonest on one env
(:mod:`survive.tune.study`), and its command (:mod:`survive.tune.cli`). Needs the ``tune`` extra (optuna)."""

from survive.tune.study import STEPS_PER_FAILURE, TuneError, TuneSettings, open_study, search_space, seed_cost

__all__ = ["STEPS_PER_FAILURE", "TuneError", "TuneSettings", "open_study", "search_space", "seed_cost"]
