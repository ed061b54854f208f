# Issue 32, round 16: ensembles against the Hopper lead's collapse (greedy planner, 125 candidates, the
# survival value: 7/10 on these seeds in round 15, results/hopper_greedy5_value/tuning_0-9/). Pessimism
# where the transition models disagree, optimism in training (tried in learn, judged worst in predict),
# and the same with an ensemble of values, whose members disagree where no data says what follows.
env: Hopper-v5
seeds: 0-9
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_ensemble/tuning_0-9
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  transition5_worst: {transition_ensemble: 5, plan_ensemble: worst}
  transition5_best_worst: {transition_ensemble: 5, plan_ensemble: worst, plan_ensemble_training: best}
  value5_best_worst: {value_ensemble: 5, plan_ensemble: worst, plan_ensemble_training: best}
  value5_worst: {value_ensemble: 5, plan_ensemble: worst}
