# Issue 34, round 17: highway-fast-v0, first measured. A collision (info["crashed"]) is the failure;
# the env cuts an episode at 30 steps (1 Hz meta-actions), a time limit, not a failure. Solved = a mean
# greedy return of 17.7, 90% of the 19.7 that highway-env's own SB3 DQN script reaches after 20,000
# steps in its maintainer's rerun (anchors.md); crash rates are read from the kept agents afterwards
# (50 episodes). The default config, 5,000 steps, tuning seeds 0-2.
env: survive.games:highway-fast-v0
seeds: 0-2
budget: 5000
eval_every: 1000
threshold: 17.7
out: highway_first_look/tuning_0-2
variants:
  default: {failure: "info:crashed"}
