# Survive's hyperparameter zoo (rl-baselines3-zoo's layout): per env id, the SurviveConfig fields that
# differ from the library default, only where they beat it on held-out seeds.
#
# How an entry is chosen (docs/tune.md): `survive tune --env ID` on the tuning seeds 0-9; the best
# trial's fields are kept only where they beat the default on the check seeds 100-109, and reported
# once on 300-309, which no decision uses. Each entry's comment names its study, its seeds and its
# held-out result. An env listed as {} runs the default; so does an env not listed.
#
# `survive train --env ID` and `survive compare` use the entry (and say which fields they took);
# --hyperparams PATH reads another file, --no-hyperparams uses the default. In Python, Survive("ID")
# stays on the default and SurviveConfig.for_env("ID") returns the entry.

# the default: it is what the default was measured on (benchmarks/README.md, rounds 2-10). The study
# (survive tune, tune/CartPole-v1.journal, 40 trials) found trial 37 (cost 13.44 against 29.82 on 0-9):
# 10/10 on 100-109 against 8/10, but 8/10 on 300-309 against 9/10 (round 15): not taken. At 98 trials
# its best, trial 78 (cost 10.27), solved 9/10 of fresh seeds 110-119 as the default does, in more
# steps (round 16): not taken
CartPole-v1: {}

# the default: no study yet (round 8's hand screens found no setting that held on seeds 100-104)
survive/CartPoleLongPole-v1: {}

# the default: no study yet (the survival value, the one candidate screened, fell from 9/10 to 5/10
# solved on seeds 100-109; benchmarks/README.md, round 8)
InvertedPendulum-v5: {}

# the default: no study yet. Measured leads, not yet on held-out seeds by this protocol: 3-step plans
# with the survival value (about 440 against 42, round 8); with the simulator as the model, 21 push
# levels, the greedy planner and a fitted value balance it (issue 36, round 11)
InvertedDoublePendulum-v5: {}

# the default: round 17's entry withdrawn in round 18. Chosen by experiment files (the greedy planner over
# 5 push levels per joint with the survival value, value_gamma 0.99, epsilon_failing 0.3), it stood 10/10
# tuning seeds and 7/10 check seeds 100-109 against the default's 4/10, then 5/10 of the report seeds
# 300-309 against the default's 8/10 with the state passed and 6/10 stateless, and on a second set of
# check seeds, 110-119 (experiments/hopper_zoo_check2.yml), 3/10 both ways with median falls before
# standing >= 47, against the default's 8/10 passed, 6/10 stateless and >= 9: it does not beat the default
# on held-out seeds. Standing = 20 greedy episodes averaging >= 950, within 5,000 steps (benchmarks/README.md, rounds 15-18)
Hopper-v5: {}

# the default: no study yet; first measured in round 15 (seeds 0-1, 10,000 steps): neither the default
# nor the Hopper lead stands it
Walker2d-v5: {}
