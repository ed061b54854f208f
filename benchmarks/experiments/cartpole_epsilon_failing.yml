# Issue 32/31, round 17: does epsilon_failing (0.2 stood Hopper on 8/10 tuning seeds) cost CartPole-v1?
# CartPole's early episodes all fail, so it keeps exploring at up to 0.2 until the agent stops falling.
# The default beside it on the same seeds, today's code (tuning seeds 0-9, 3,000 steps).
env: CartPole-v1
seeds: 0-9
budget: 3000
decide_early: true
out: cartpole_epsilon_failing/tuning_0-9
variants:
  default: {}
  failing02: {epsilon_failing: 0.2}
