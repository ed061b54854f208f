# Issue 32, round 18: a second check of Hopper's zoo entry against the default, on fresh seeds 110-119
# (no decision has used them). The entry beat the default on the check seeds 100-109 (7/10 against 4/10)
# and lost to it on the report seeds 300-309 (5/10 against 6/10 stateless, 8/10 passed; falls >= 30
# against >= 10.5); this says whether it is kept another round. Run with round 18's code (losing plans
# stop early: the same plans, a default evaluation about 4x cheaper on Hopper).
env: Hopper-v5
seeds: 110-119
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_zoo_check2/check_110-119
variants:
  default: {}
  zoo: {planner: greedy, action_levels: 5, survival_value: true, epsilon_failing: 0.3, value_gamma: 0.99}
