# Issue 34, round 17: the ceiling as a failure. The bird's ceiling costs -0.5 a frame and ends nothing,
# so the danger map never learns it, and birds that flap often (epsilon_failing, bird_epsilon_failing.yml)
# fly into it and then into the upper pipe. failure_event='negative_reward' makes every touch of the
# ceiling (and the crash's -1) a failure the map learns from while the episode goes on. 10,000 steps.
env: survive.games:FlappyBird-v0
env_kwargs: {use_lidar: false, max_episode_steps: 2000}
seeds: 0-2
budget: 10000
eval_every: 2000
threshold: 50
out: bird_ceiling/tuning_0-2
variants:
  default: {}
  ceiling: {failure_event: negative_reward}
  ceiling_failing01: {failure_event: negative_reward, epsilon_failing: 0.1}
