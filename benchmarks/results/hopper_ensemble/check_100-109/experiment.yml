# Issue 32, round 16: the value ensemble with optimism in training (value5_best_worst of
# hopper_ensembles.yml) on the check seeds, beside the lead's 6/10 and the default's 5/10 on them
# (round 15: results/hopper_greedy5_value/check_100-109/, results/sample_efficiency_Hopper-v5/).
env: Hopper-v5
seeds: 100-109
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_ensemble/check_100-109
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  value5_best_worst: {value_ensemble: 5, plan_ensemble: worst, plan_ensemble_training: best}
