# Issue 32, round 17: exploration that returns while training keeps failing (epsilon_failing), on round
# 15's lead. The lead's collapsed seeds (3, 4, 7) fall 36-140 times with exploration gone after 1,000
# steps; epsilon_failing keeps random actions coming in proportion to the last ten episodes' falls.
# The lead stood 7/10 of these seeds; a variant is checked on 100-109 only if it beats that.
env: Hopper-v5
seeds: 0-9
budget: 5000
eval_every: 1000
threshold: 950
out: hopper_epsilon_failing/tuning_0-9
base: {planner: greedy, action_levels: 5, survival_value: true}
variants:
  failing01: {epsilon_failing: 0.1}
  failing02: {epsilon_failing: 0.2}
  failing03: {epsilon_failing: 0.3}  # added once 0.2 stood 8/10: does more help?
  # added after a look at the collapsed agents: they keep the torso upright and sink, a joint bending
  # over about 100 steps, beyond what the value sees at gamma 0.95 (about 20 steps); value_gamma 0.99
  # sees about 100 (7/10 alone, hopper_value_gamma.yml)
  failing03_vg99: {epsilon_failing: 0.3, value_gamma: 0.99}
