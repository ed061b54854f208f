# Issue 32, round 16: value_gamma 0.99 on the check seeds, started beside its tuning run (resumes per seed;
# taken only if the tuning seeds beat the lead's 7/10). The lead stood 6/10 of these, the default 4/10.
env: Hopper-v5
seeds: 100-109
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_value_gamma/check_100-109
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  value_gamma99: {value_gamma: 0.99}
