"""``survive compare``: Survive against Stable-Baselines3's PPO, DQN, A2C and sb3-contrib's TRPO, over many seeds.

algos: the algorithms and their rl-baselines3-zoo hyperparameters. plan: the runs a command asks for.
task: one run (train, evaluate on the shared schedule). runner: running tasks locally or on Ray.
results: the results folder (resumable). stats: IQMs, bootstrap CIs, probability of improvement.
report: figures and report.md. cli: the ``compare`` and ``report`` subcommands.
"""
