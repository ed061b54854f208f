"""``survive tune``: a search for the SurviveConfig that fails least and solves soonest on one env, with Optuna
(rl-baselines3-zoo's ``train.py --optimize``): a TPE sampler, a median pruner fed after every seed, and a
study kept in a storage that any number of processes, on one machine or many, can share.

The search space is declared once, beside each field's check (:func:`survive.config.tuned_fields`). A trial
trains Survive on each tuning seed in turn for ``steps`` environment steps, evaluating on ``survive
compare``'s schedule and stopping a seed once solved, and scores what this project counts:

    cost = mean over seeds of  F + S / steps_per_failure

F: the training episodes that failed before solving (all of them in the budget where unsolved); S: the
steps to solve (twice the budget where unsolved). With the default ``steps_per_failure`` of 100, a failure
weighs as much as 100 steps, and an unsolved seed always costs more than any solved one with as many
failures. Lower is better. After each seed the mean so far is reported to the pruner, which stops a
trial whose seeds so far cost more than the median of the trials before it at the same seed.

A killed ``survive tune`` continues where it stopped: its finished trials stay in the storage, and a trial
it left running (recorded with the host and PID that ran it) is marked failed by the next ``survive tune``
on that host and asked again with the same fields, keeping the seeds it had finished.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import re
import socket
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from survive.config import SurviveConfig, tuned_fields

STEPS_PER_FAILURE = 100.0
"""How many steps to solve weigh as much as one failure in a trial's cost."""
DEFAULT_SEEDS = tuple(range(10))
"""The tuning seeds: decisions are made on these; 100-109 check them and 300-309 report (benchmarks/README.md)."""
WORKER = "worker"
"""The trial user attribute naming the process that runs it, ``host:pid``."""
RESUMED = "resumed_seeds"
"""The user attribute of a trial asked again for one a killed process left: the seeds that trial finished."""


class TuneError(ValueError):
    """A setting of ``survive tune`` that cannot work (a field, a storage, a study made otherwise)."""


class TrialError(RuntimeError):
    """A trial that cannot run (its drawn fields make no valid config, or a run failed): it fails, the
    study goes on."""


@dataclass(frozen=True)
class TuneSettings:
    """What every trial of a study runs: the env, the seeds, each seed's budget and its evaluations.

    fixed: SurviveConfig fields set for every trial (``--set``); params: the fields searched (None: every
    tuned field that applies to the env). threshold: the mean greedy return that counts as solved.
    """

    env_id: str
    threshold: float
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    steps: int = 3000
    eval_every: int | None = None
    eval_episodes: int = 20
    steps_per_failure: float = STEPS_PER_FAILURE
    fixed: dict[str, Any] = field(default_factory=dict)
    params: tuple[str, ...] | None = None

    def as_study_attrs(self) -> dict[str, Any]:
        """JSON-ready, as the study records them (a study's trials must all run alike)."""
        return json.loads(json.dumps(asdict(self)))  # tuples as lists, as the storage gives them back


def search_space(params: Iterable[str] | None, box: bool, fixed: dict[str, Any] | None = None) -> dict[str, Any]:
    """The fields to search and where: name -> (:class:`~survive.config.Accepts`, :class:`~survive.config.Tune`).

    params: the names to search (None: every tuned field); box: whether the env's actions are a box (fields
    that need one are left out of the default space, and refused by name where asked for without one);
    fixed: the fields set for every trial (a field asked for whose prerequisite is neither searched nor
    fixed True is refused: it would never be drawn).
    """
    space = tuned_fields()
    if params is None:
        return {name: entry for name, entry in space.items() if box or entry[1].needs != "box"}
    chosen = list(params)
    if not chosen:
        raise TuneError(f"--params names no field; the tuned fields are {', '.join(space)}")
    unknown = [name for name in chosen if name not in space]
    if unknown:
        raise TuneError(f"--params: {', '.join(unknown)} cannot be tuned; the tuned fields are {', '.join(space)}")
    boxed = [name for name in chosen if space[name][1].needs == "box" and not box]
    if boxed:
        raise TuneError(f"--params: {', '.join(boxed)} applies only to box action spaces")
    on = {**SurviveConfig().to_dict(), **(fixed or {})}
    idle = [  # neither its prerequisite searched beside it nor on
        f"{name} (needs {tune.needs})"
        for name in chosen
        if (tune := space[name][1]).needs not in chosen and not _applies(tune, on)
    ]
    if idle:
        raise TuneError(
            f"--params: {', '.join(idle)} would never be drawn: search its prerequisite too, or fix it on "
            "(--set survival_value=true)"
        )
    return {name: space[name] for name in chosen}


def check_fixed_fits(space: dict[str, Any], fixed: dict[str, Any]) -> None:
    """Refuse ``fixed`` fields that make no valid config with some value a searched field may take (each
    choice, each end of a range, the other fields at their defaults), before any trial runs."""
    for name, (accepts, tune) in space.items():
        if accepts.kind == "choice":
            values: list[Any] = list(accepts.choices)
        elif accepts.kind == "bool":
            values = [False, True]
        else:
            cast = int if accepts.kind == "integer" else float
            values = [cast(tune.low), cast(tune.high)]
        for value in values:
            try:
                SurviveConfig(**{**fixed, name: value})
            except ValueError as error:
                raise TuneError(
                    f"the fixed fields do not work with {name}={value!r}, which the search may draw: {error}; "
                    f"change --set, or leave {name} out of --params"
                ) from None


def _applies(tune: Any, values: dict[str, Any]) -> bool:
    """Whether a field searched as ``tune`` matters with these config ``values``: what it needs is True there
    (a "box" field's need is met by the space it was put in)."""
    return tune.needs in (None, "box") or bool(values[tune.needs])


def suggest(trial: Any, space: dict[str, Any], fixed: dict[str, Any]) -> dict[str, Any]:
    """One trial's fields: each searched field drawn by ``trial`` (an ``optuna.Trial``) where what it needs
    holds (a field that needs another bool field is drawn only where that field is True, drawn or fixed)."""
    values = {**SurviveConfig().to_dict(), **fixed}
    drawn: dict[str, Any] = {}
    for name, (accepts, tune) in space.items():
        if not _applies(tune, {**values, **drawn}):
            continue
        if accepts.kind == "choice":
            drawn[name] = trial.suggest_categorical(name, list(accepts.choices))
        elif accepts.kind == "bool":
            drawn[name] = trial.suggest_categorical(name, [False, True])
        elif accepts.kind == "integer":
            drawn[name] = trial.suggest_int(name, int(tune.low), int(tune.high), step=tune.step, log=tune.log)
        else:
            drawn[name] = trial.suggest_float(name, tune.low, tune.high, log=tune.log)
    return drawn


def seed_cost(steps_to_solve: float, failures: int, budget: int, steps_per_failure: float) -> float:
    """One seed's cost (the module's formula): failures + steps / steps_per_failure, an unsolved seed's
    steps counted as twice the budget."""
    steps = steps_to_solve if math.isfinite(steps_to_solve) else 2.0 * budget
    return failures + steps / steps_per_failure


def run_seed(settings: TuneSettings, fields: dict[str, Any], seed: int) -> dict[str, Any]:
    """Train Survive with ``fields`` on one seed as a trial does: -> {seed, solved, steps, failures, cost, wall_s}.

    Raises :class:`TrialError` with the run's own traceback where the run failed (a config the env refuses).
    """
    from survive.compare.runner import EVAL_SEED_OFFSET
    from survive.compare.schedule import eval_schedule
    from survive.compare.stats import failures_before, steps_to_solve
    from survive.compare.task import RunTask, run_task
    from survive.evaluation import step_reward_of

    try:
        step_reward_of(settings.env_id, settings.threshold)
        decide_at: float | None = settings.threshold  # an evaluation stops once it cannot pass
    except ValueError:
        decide_at = None
    task = RunTask(
        algo="survive",
        seed=seed,
        env_id=settings.env_id,
        budget=settings.steps,
        schedule=tuple(eval_schedule(settings.steps, settings.eval_every)),
        eval_episodes=settings.eval_episodes,
        eval_seed=seed + EVAL_SEED_OFFSET,
        hyperparams={"config": SurviveConfig(**{**settings.fixed, **fields}).to_dict()},
        stop_at_return=settings.threshold,
        decide_at=decide_at,
    )
    result = run_task(task)
    if result["status"] != "ok":
        raise TrialError(f"seed {seed}: the run failed:\n{result['error']}")
    steps = steps_to_solve(result["points"], settings.threshold)
    failures = failures_before(result["train_episodes"], steps)
    return {
        "seed": seed,
        "solved": math.isfinite(steps),
        "steps": steps if math.isfinite(steps) else None,
        "failures": failures,
        "cost": seed_cost(steps, failures, settings.steps, settings.steps_per_failure),
        "wall_s": round(float(result["wall_s"]), 1),
    }


def objective(trial: Any, settings: TuneSettings, space: dict[str, Any]) -> float:
    """A trial's cost: its fields drawn, then each seed run in turn (seeds a killed run of the same fields
    had finished are taken as they were), the mean so far reported to the pruner after each."""
    import optuna

    trial.set_user_attr(WORKER, f"{socket.gethostname()}:{os.getpid()}")
    fields = suggest(trial, space, settings.fixed)
    try:
        SurviveConfig(**{**settings.fixed, **fields})
    except ValueError as error:
        trial.set_user_attr("error", str(error))
        raise TrialError(f"trial {trial.number}: {error}") from None
    done: dict[str, Any] = dict(trial.user_attrs.get(RESUMED, {}))
    costs, finished = [], {}
    try:
        for index, seed in enumerate(settings.seeds):
            record = done.get(str(seed)) or {**run_seed(settings, fields, seed), "trial": trial.number}
            finished[f"seed_{seed}"] = record  # kept for the trial asked again, even if Ctrl-C cuts the write
            trial.set_user_attr(f"seed_{seed}", record)
            costs.append(record["cost"])
            mean = sum(costs) / len(costs)
            trial.report(mean, index)
            if index < len(settings.seeds) - 1 and trial.should_prune():  # a trial that ran every seed completes
                raise optuna.TrialPruned(f"mean cost {mean:.2f} after {len(costs)} seed(s)")
    except TrialError as error:
        trial.set_user_attr("error", str(error).strip().splitlines()[-1][:300])
        raise
    except KeyboardInterrupt:  # Optuna marks it failed: ask it again, keeping its finished seeds
        _ask_again(trial.study, trial.params, {**trial.user_attrs, **finished}, trial.number)
        raise
    return sum(costs) / len(costs)


def _ask_again(study: Any, params: dict[str, Any], user_attrs: dict[str, Any], number: int) -> None:
    """Enqueue a trial of these ``params`` that takes over the seeds trial ``number`` had finished."""
    finished = {key[len("seed_") :]: value for key, value in user_attrs.items() if key.startswith("seed_")}
    study.enqueue_trial(params, user_attrs={RESUMED: finished, "retry_of": number})


def open_storage(storage: str) -> Any:
    """An Optuna storage: a database URL Optuna takes (``sqlite:///tune.db``, ``postgresql://...``,
    ``mysql+pymysql://...``) or else a path to a journal file (made with its folder where absent).

    Raises :class:`TuneError` saying what would be accepted where it cannot be opened.
    """
    import optuna

    if "://" in storage:
        try:
            # a trial whose process stopped beating (another machine's, killed) is failed and asked again;
            # Optuna 4.9 renamed the callback's argument
            named = "heartbeat_stale_trial_callback"
            if named not in inspect.signature(optuna.storages.RDBStorage).parameters:
                named = "failed_trial_callback"
            stale: dict[str, Any] = {named: _ask_again_stale}
            return optuna.storages.RDBStorage(storage, heartbeat_interval=60, grace_period=180, **stale)
        except Exception as error:  # sqlalchemy's many kinds: a bad dialect, a server that does not answer
            shown = shown_storage(storage)
            raise TuneError(
                f"--storage {shown!r} cannot be opened ({type(error).__name__}: {error}); give a database URL "
                "Optuna takes (sqlite:///tune.db, postgresql://user:password@host/db) or a journal file's path"
            ) from None
    from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

    path = Path(storage)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # an open(O_EXCL) lock works on any file system; the default symlink lock does not on some
        return optuna.storages.JournalStorage(JournalFileBackend(str(path), lock_obj=JournalFileOpenLock(str(path))))
    except OSError as error:
        raise TuneError(f"--storage {storage!r}: cannot write a journal file there ({error.strerror})") from None


def _ask_again_stale(study: Any, trial: Any) -> None:
    """RDBStorage's ``failed_trial_callback``: a trial whose heartbeat stopped, asked again."""
    _ask_again(study, trial.params, dict(trial.user_attrs), trial.number)


def shown_storage(storage: str) -> str:
    """The storage as it may be printed: a database URL without its password."""
    if "://" not in storage:
        return storage
    try:
        from sqlalchemy.engine import make_url

        return make_url(storage).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - a URL sqlalchemy cannot read shows only its scheme
        return storage.split("://")[0] + "://..."


def default_storage(env_id: str) -> str:
    """``tune/<env id>.journal``, the env id made a file name."""
    return str(Path("tune") / f"{re.sub(r'[^A-Za-z0-9._-]+', '_', env_id)}.journal")


def default_params(space: dict[str, Any], fixed: dict[str, Any]) -> dict[str, Any]:
    """The library default's value of each searched field that applies under it (as :func:`suggest` draws)."""
    default = {**SurviveConfig().to_dict(), **fixed}
    return {name: default[name] for name, (_, tune) in space.items() if _applies(tune, default)}


def open_study(
    settings: TuneSettings, storage: str, name: str, seed: int | None = None, first: dict[str, Any] | None = None
) -> Any:
    """The study ``name`` in ``storage``, made where absent (TPE, the median pruner, minimizing the cost),
    its first trial ``first`` where given (:func:`default_params`: the default, so the study measures
    what it has to beat).

    A study made with other settings is refused (its trials would not compare), and a trial that a killed
    process on this host left running is marked failed and asked again (:func:`requeue_killed`).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        storage=open_storage(storage),
        study_name=name,
        direction="minimize",
        sampler=optuna.samplers.TPESampler(seed=seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0),
        load_if_exists=True,
    )
    wanted = settings.as_study_attrs()
    made = study.user_attrs.get("settings")
    if made is None:
        study.set_user_attr("settings", wanted)
        if first is not None and not study.trials:  # two processes opening a new study enqueue it once
            study.enqueue_trial(first, user_attrs={"note": "the library default"}, skip_if_exists=True)
    elif made != wanted:
        differ = sorted(key for key in wanted if made.get(key) != wanted[key])
        raise TuneError(
            f"study {name!r} in {shown_storage(storage)} was made with other settings ({', '.join(differ)}: "
            f"{', '.join(f'{key}={made.get(key)!r}' for key in differ)}); its trials would not compare with "
            "these: run with the same settings, or name another --study"
        )
    requeue_killed(study)
    return study


def requeue_killed(study: Any) -> list[int]:
    """Mark failed each trial left running by a process of this host that is gone, and ask its fields again
    with the seeds it had finished; -> the numbers of the trials marked."""
    import optuna
    from optuna.trial import TrialState

    host = socket.gethostname()
    marked = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        owner = str(trial.user_attrs.get(WORKER, ""))
        owner_host, _, pid = owner.rpartition(":")
        if owner_host != host or not pid.isdigit() or (int(pid) != os.getpid() and _alive(int(pid))):
            continue  # another machine's, or still running (this process's own PID is a restarted container's)
        try:
            study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue  # another process restarting beside this one marked it first, and asks it again
        _ask_again(study, trial.params, dict(trial.user_attrs), trial.number)
        marked.append(trial.number)
    return marked


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def finished_trials(study: Any) -> list[Any]:
    """The study's trials that count: completed or pruned."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED))


def zoo_snippet(study: Any, settings: TuneSettings, storage: str) -> str:
    """The best trial's fields that differ from the default, as a zoo entry (survive/hyperparams/survive.yml)
    with its comment line; the fixed fields included."""
    import yaml

    best = study.best_trial
    default = SurviveConfig().to_dict()
    fields = SurviveConfig(**{**settings.fixed, **best.params}).to_dict()
    changed = {key: value for key, value in fields.items() if default[key] != value}
    seeds = list(settings.seeds)
    contiguous = seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    named = f"{seeds[0]}-{seeds[-1]}" if contiguous and len(seeds) > 1 else ",".join(map(str, seeds))
    comment = (
        f"# study {study.study_name!r} ({shown_storage(storage)}), trial {best.number} of "
        f"{len(finished_trials(study))}: cost {best.value:.2f} on seeds {named}, {settings.steps} steps each; "
        "held-out result: not yet (check on 100-109)"
    )
    return comment + "\n" + yaml.safe_dump({settings.env_id: changed}, sort_keys=False).rstrip()
