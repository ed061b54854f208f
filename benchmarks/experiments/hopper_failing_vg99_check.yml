# Issue 32, round 17: epsilon_failing 0.3 with value_gamma 0.99 on the check seeds (started when it stood
# 7/7 of the tuning seeds run, already at or past the lead's 7/10; kept only if the tuning seeds end
# above 7/10). The lead stood 6/10 of these seeds, the default 4/10; epsilon_failing 0.2 alone 3/7,
# stopped once it could at best tie.
env: Hopper-v5
seeds: 100-109
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_epsilon_failing/check_100-109_vg99
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  failing03_vg99: {epsilon_failing: 0.3, value_gamma: 0.99}
