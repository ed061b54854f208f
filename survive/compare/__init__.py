"""``survive compare``: Survive against Stable-Baselines3's PPO, DQN, A2C and sb3-contrib's TRPO, over many seeds.

algos: the algorithms, one entry each (build, train, settings per env). schedule: when runs are evaluated.
recorder: the learning curve of a run, recorded from inside its training by the same code for every
algorithm. plan: the runs a command asks for. task: one run (train, evaluate on the shared schedule).
runner: running tasks locally or on Ray. results: the results folder (resumable). stats: IQMs,
bootstrap CIs, probability of improvement, paired differences. versions: what a result depends on.
summary: what the report says about each algorithm. report: figures and report.md. cli: the ``compare``
and ``report`` subcommands.
"""
