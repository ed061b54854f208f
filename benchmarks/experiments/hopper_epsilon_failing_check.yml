# Issue 32, round 17: epsilon_failing = 0.2 stood 8/10 of the tuning seeds (the lead 7/10), so it is
# checked here. The lead stood 6/10 of these seeds, the default 4/10. Stopped after seed 106 at 3/7,
# once it could at best tie the lead (failing02.json summarizes seeds 100-106).
env: Hopper-v5
seeds: 100-109
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_epsilon_failing/check_100-109
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  failing02: {epsilon_failing: 0.2}
