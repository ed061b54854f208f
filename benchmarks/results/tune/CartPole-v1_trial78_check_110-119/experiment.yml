# Issue 31, round 16: the CartPole study's best trial so far (trial 78, cost 10.27 on the tuning seeds
# 0-9; the default 29.82, trial 37 13.44) on seeds 110-119, which no decision of the study has used
# (trial 37 was checked on 100-109 and reported on 300-309). The default on these seeds, the same
# protocol: results/compiled_check/CartPole-v1_110_compiled_training.json (9/10 passed, 8/10 stateless).
env: CartPole-v1
seeds: 110-119
budget: 3000
decide_early: true
out: tune/CartPole-v1_trial78_check_110-119
variants:
  trial78:
    reverse_horizon: 23
    gamma: 0.8717138302629741
    planner: shooting
    plan_horizon: 49
    plan_sequences: 17
    plan_score: max
    plan_discount: 0.9919990758694252
    plan_greedy_rollouts: true
    epsilon_start: 0.12162685787535556
    transition_lr: 0.0016932263328819756
    danger_lr: 0.00041409059970540685
    transition_gradient_steps: 311
    danger_gradient_steps: 92
    danger_bootstrap: false
    survival_value: false
