# Issue 32, round 17: the report, once, on seeds 300-309 (no decision has used them). Hopper's zoo entry
# (round 15's lead with epsilon_failing 0.3 and value_gamma 0.99: 10/10 tuning seeds, 7/10 check seeds
# against the default's 4/10, median falls 8 against 14.5) beside the library default on the same seeds.
env: Hopper-v5
seeds: 300-309
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_zoo_report/report_300-309
variants:
  default: {}
  zoo: {planner: greedy, action_levels: 5, survival_value: true, epsilon_failing: 0.3, value_gamma: 0.99}
