# Issue 34, round 17: the bird with exploration that returns while it keeps crashing. Round 15 found that
# no training episode passed a pipe once epsilon had decayed (the planner, its plans tied, takes the first
# action, no flap), while random flapping at p = 0.05-0.08 passes the first pipe in 5-10% of episodes:
# epsilon_failing = 0.1 keeps flapping at about that rate (half of the random actions flap) for as long
# as the bird crashes. Solved = a mean return of 50 (about ten pipes) within the 2,000-frame limit.
env: survive.games:FlappyBird-v0
env_kwargs: {use_lidar: false, max_episode_steps: 2000}
seeds: 0-2
budget: 5000
eval_every: 1000
threshold: 50
out: bird_epsilon_failing/tuning_0-2
variants:
  default: {}
  failing01: {epsilon_failing: 0.1}
  failing02: {epsilon_failing: 0.2}
