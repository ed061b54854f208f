# Issue 32, round 16: a first look at Walker2d-v5 with this round's two Hopper variants (round 15: the
# default and the Hopper lead stood on neither of these seeds in 10,000 steps; results/walker_default/,
# results/walker_greedy5_value/). Two tuning seeds only: a look, not a decision.
env: Walker2d-v5
seeds: 0-1
budget: 10000
eval_every: 2000
threshold: 950
out: walker_round16/tuning_0-1
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  value5_best_worst: {value_ensemble: 5, plan_ensemble: worst, plan_ensemble_training: best}
  value_gamma99: {value_gamma: 0.99}
