# Issue 32, round 16: the Hopper lead (greedy planner, 125 candidates, the survival value; 7/10 of these
# seeds in round 15) with a value that sees farther. At the labels' gamma 0.95 a failure 100 steps ahead
# reads as 0.006, which no candidate's value tells from another's; 0.99 makes it 0.37.
env: Hopper-v5
seeds: 0-9
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_value_gamma/tuning_0-9
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  value_gamma99: {value_gamma: 0.99}
