"""Runs of ``reskill train`` as Ray Tune trials, the engine of ``reskill sweep`` (reskill_rl/cli/sweep.py).

A trial is one run folder, its budget and the ``reskill train`` arguments of a new run, built by the
CLI (:func:`commands` adds ``--out`` or makes the ``--resume``). :func:`train_run`, the trainable,
skips a folder whose ``summary.json`` has the budget, continues a started one by the folder's own
``reskill train --resume`` (from its checkpoint; a folder killed before its first starts afresh
there, as with ``--out``) and starts the others, as ``recipes/reproduce_figure5.sh`` does; so a
retried trial (Tune's ``FailureConfig``) or a restored experiment (``Tuner.restore``) loses at most
what the run did since its last checkpoint. A trial's process imports nothing of reskill_rl but
this module, and so no torch: under load, importing ``reskill_rl.training`` took 23 s. While the
run trains, each new row of its ``metrics.csv`` is reported (env steps, success, the area under the
curve so far); :class:`TrialLines` prints one line per trial event, Tune's own output being off.
This module needs ``ray[tune]`` (the ``sweep`` extra).
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import json
import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import yaml
from ray import train, tune

EXPERIMENT = "tune"
"""The Tune experiment's folder name under its storage path."""
POLL_S = 2.0
"""How often a trial reads its run's ``metrics.csv`` while the run trains."""
PR_SET_PDEATHSIG = 1
"""Linux ``prctl`` option: the signal a process gets when its parent dies."""


class TrialFailed(RuntimeError):
    """A trial's ``reskill train`` exited with an error (its log names it)."""


def summary_of(folder: Path) -> dict | None:
    """The run's ``summary.json``, or ``None`` before it finished."""
    path = folder / "summary.json"
    return json.loads(path.read_text()) if path.is_file() else None


def is_finished(folder: Path, env_steps: int) -> bool:
    """Whether the run in ``folder`` finished with at least ``env_steps``."""
    summary = summary_of(folder)
    return summary is not None and summary["env_steps"] >= env_steps


def evaluations(folder: Path) -> list[tuple[int, float]]:
    """``(env steps, success rate)`` of every complete row of the run's ``metrics.csv`` (a row
    being written is left for the next read)."""
    path = folder / "metrics.csv"
    if not path.is_file():
        return []
    text = path.read_text()
    complete = text[: text.rfind("\n") + 1]
    rows = []
    for row in csv.DictReader(complete.splitlines()):
        with contextlib.suppress(KeyError, TypeError, ValueError):
            rows.append((int(float(row["env_steps"])), float(row["success_rate"])))
    return rows


def progress(rows: list[tuple[int, float]]) -> dict:
    """What a trial reports after the evaluations ``rows``: the last one's env steps and success,
    and ``auc``, the mean success over them (the area under the curve, per evaluation)."""
    env_steps, success = rows[-1]
    return {"env_steps": env_steps, "success_rate": success, "auc": sum(s for _, s in rows) / len(rows)}


def final_result(folder: Path) -> dict:
    """What a trial reports at its end: ``success_rate`` is the final evaluation's, ``auc`` as
    :func:`progress` over every evaluation, and the summary's best success."""
    summary = summary_of(folder)
    rows = evaluations(folder) or [(summary["env_steps"], summary["final_success_rate"])]
    return {
        **progress(rows),
        "env_steps": summary["env_steps"],
        "success_rate": summary["final_success_rate"],
        "best_success_rate": summary["best_success_rate"],
        "finished": True,
    }


def _die_with_parent() -> None:
    """In the child, before it runs: SIGKILL when the trial's process dies, so that a killed
    trial leaves no ``reskill train`` behind holding the run folder's lock."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _start(command: list[str], log_path: Path) -> subprocess.Popen:
    """``command`` started with its output appended to ``log_path``, one torch thread."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a") as log:
        return subprocess.Popen(
            command,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=dict(os.environ, OMP_NUM_THREADS="1"),
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )


def _exit_status(process: subprocess.Popen) -> int | None:
    """``process``'s exit status, waiting up to :data:`POLL_S` for it; ``None`` while it runs."""
    try:
        return process.wait(timeout=POLL_S)
    except subprocess.TimeoutExpired:
        return None


def run_reporting(command: list[str], folder: Path) -> int:
    """Run ``command`` (``reskill train`` into ``folder``), reporting each new evaluation of its
    ``metrics.csv`` as it comes; returns its exit status. A trial stopped while it runs kills it."""
    process = _start(command, Path(f"{folder}.log"))
    reported = 0
    try:
        while (code := _exit_status(process)) is None:
            rows = evaluations(folder)
            if len(rows) > reported:
                reported = len(rows)
                train.report(progress(rows))
        return code
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def commands(run: dict) -> tuple[list[str], list[str]]:
    """The ``reskill train`` arguments that start ``run`` and that continue it, with its budget."""
    budget = ["--env-steps", str(run["env_steps"])]
    return [*run["arguments"], "--out", run["folder"], *budget], ["--resume", run["folder"], *budget]


def searched(run: dict, params: dict, trial_id: str) -> dict:
    """``run`` as the search trial ``trial_id``: its folder ``<run folder>/<trial_id>``, the
    sampled ``params`` (dotted Config fields) written beside it as an overlay and added to its
    arguments."""
    folder = Path(run["folder"]) / trial_id
    overlay = Path(f"{folder}.yaml")
    overlay.parent.mkdir(parents=True, exist_ok=True)
    overlay.write_text(yaml.safe_dump(nested(params), sort_keys=False))
    return {
        **run,
        "name": f"{run['name']}/{trial_id}",
        "folder": str(folder),
        "arguments": [*run["arguments"], "--config", str(overlay)],
    }


def nested(params: dict) -> dict:
    """Dotted names (``env.horizon``) as the nested sections of a Config overlay."""
    tree: dict = {}
    for name, value in params.items():
        *sections, field = name.split(".")
        node = tree
        for section in sections:
            node = node.setdefault(section, {})
        node[field] = value.item() if hasattr(value, "item") else value
    return tree


def train_run(config: dict) -> None:
    """The trainable: one run folder trained (or continued, or skipped when finished) to its
    budget. ``config["run"]`` holds ``name``, ``folder``, ``env_steps`` and ``arguments`` (of a new
    run, all but ``--out`` and the budget); a search trial's ``config["params"]`` are its sampled
    settings (:func:`searched`)."""
    run = config["run"]
    if "params" in config:
        run = searched(run, config["params"], train.get_context().get_trial_id())
    folder = Path(run["folder"])
    if not is_finished(folder, run["env_steps"]):
        start, resume = commands(run)
        arguments = resume if (folder / "config.json").is_file() else start
        code = run_reporting([sys.executable, "-m", "reskill_rl.cli", "train", *arguments], folder)
        if code:
            raise TrialFailed(f"reskill train exited with {code}; see {folder}.log")
    train.report(final_result(folder))


def trial_name(trial) -> str:
    """A trial's name in Tune: its run's (``task/setting/seed0``), a search trial's with its id."""
    name = trial.config["run"]["name"]
    return f"{name}/{trial.trial_id}" if "params" in trial.config else name


def trial_dirname(trial) -> str:
    """A trial's folder name in Tune's experiment folder: its name, with ``-`` for ``/``."""
    return trial_name(trial).replace("/", "-")


def error_line(trial) -> str:
    """The last line of the error a trial raised (Tune keeps its traceback in the trial folder),
    a :class:`TrialFailed`'s without its class name."""
    path = trial.error_file
    text = Path(path).read_text() if path and Path(path).is_file() else ""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        return "(no error recorded)"
    return lines[-1].removeprefix(f"{TrialFailed.__module__}.{TrialFailed.__name__}: ")[:300]


class TrialLines(tune.Callback):
    """One line per trial event on stdout: started, a new evaluation, retried, failed, finished."""

    def __init__(self, retries: int):
        self.retries = retries

    def on_trial_start(self, iteration, trials, trial, **info):
        print(f"{trial_name(trial)}: running", flush=True)

    def on_trial_result(self, iteration, trials, trial, result, **info):
        if not result.get("finished"):
            print(
                f"{trial_name(trial)}: {result['env_steps']} env steps, success {result['success_rate']:.2f}",
                flush=True,
            )

    def on_trial_recover(self, iteration, trials, trial, **info):
        print(
            f"{trial_name(trial)}: failed ({error_line(trial)}); retry {trial.num_failures} of {self.retries}",
            flush=True,
        )

    def on_trial_error(self, iteration, trials, trial, **info):
        print(f"{trial_name(trial)}: failed after {self.retries} retries ({error_line(trial)})", flush=True)

    def on_trial_complete(self, iteration, trials, trial, **info):
        result = trial.last_result
        print(
            f"{trial_name(trial)}: finished, {result.get('env_steps')} env steps, final success "
            f"{result.get('success_rate', float('nan')):.2f}",
            flush=True,
        )


def trainable(cpus: int):
    """:func:`train_run` asking Ray for ``cpus`` CPUs per trial."""
    return tune.with_resources(train_run, {"cpu": cpus})


def _run_config(storage: Path, retries: int) -> train.RunConfig:
    """Where Tune keeps the experiment (``storage/tune``), ``retries`` per trial, its output ours."""
    return train.RunConfig(
        name=EXPERIMENT,
        storage_path=str(storage.resolve()),
        failure_config=train.FailureConfig(max_failures=retries),
        verbose=0,
        callbacks=[TrialLines(retries)],
    )


def grid_tuner(runs: list[dict], storage: Path, cpus: int, retries: int) -> tune.Tuner:
    """A Tune experiment of one trial per run (``runs``: :func:`train_run`'s ``config["run"]``), each
    with ``cpus`` CPUs and up to ``retries`` retries, its state in ``storage/tune``."""
    return tune.Tuner(
        trainable(cpus),
        param_space={"run": tune.grid_search(runs)},
        tune_config=tune.TuneConfig(
            trial_name_creator=trial_name, trial_dirname_creator=trial_dirname, reuse_actors=True
        ),
        run_config=_run_config(storage, retries),
    )


def domain(kind: str, values: list):
    """A Tune search domain: ``uniform`` or ``loguniform`` over ``[low, high]``, ``randint`` over
    the whole numbers ``low`` to ``high`` (both included), or a ``choice`` of ``values``."""
    if kind == "choice":
        return tune.choice(values)
    low, high = values
    if kind == "randint":
        return tune.randint(low, high + 1)
    return {"uniform": tune.uniform, "loguniform": tune.loguniform}[kind](low, high)


def search_tuner(run: dict, space: dict, search: dict, storage: Path, cpus: int, retries: int) -> tune.Tuner:
    """A search over ``space`` (name -> ``(kind, values)``, :func:`domain`) of ``search["trials"]``
    trials of ``run``, each a run with its sampled settings: Optuna's TPE sampler through Tune's
    ``OptunaSearch`` (seeded by ``search["seed"]``) maximising ``search["metric"]``, and Tune's median
    stopping rule, which stops a trial whose metric falls below the median of the others at the
    same env steps once it is past ``search["grace_env_steps"]``."""
    import optuna
    from ray.tune.schedulers import MedianStoppingRule
    from ray.tune.search.optuna import OptunaSearch

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # TrialLines is the output

    return tune.Tuner(
        trainable(cpus),
        param_space={"run": run, "params": {name: domain(*spec) for name, spec in space.items()}},
        tune_config=tune.TuneConfig(
            metric=search["metric"],
            mode="max",
            num_samples=search["trials"],
            search_alg=OptunaSearch(seed=search["seed"]),
            scheduler=MedianStoppingRule(
                time_attr="env_steps",
                grace_period=search["grace_env_steps"],
                min_samples_required=2,
                min_time_slice=float("inf"),  # never paused to yield to others: a paused trial restarts its process
            ),
            trial_name_creator=trial_name,
            trial_dirname_creator=trial_dirname,
            reuse_actors=True,
        ),
        run_config=_run_config(storage, retries),
    )


def best_trial(results: tune.ResultGrid, metric: str) -> tuple[dict, float, str] | None:
    """The sampled settings, ``metric`` and name of the finished search trial with the highest
    ``metric`` (a trial stopped early does not count), or ``None`` when none finished."""
    finished = [result for result in results if result.metrics and result.metrics.get("finished")]
    if not finished:
        return None
    best = max(finished, key=lambda result: result.metrics[metric])
    name = f"{best.config['run']['name']}/{best.metrics['trial_id']}"
    return nested(best.config["params"]), best.metrics[metric], name


QUIET_TUNE = {"RAY_AIR_NEW_OUTPUT": "0"}
"""Tune's setting for :func:`fit`: its old progress reporter, silent at ``verbose=0`` (the new one
still draws the experiment's table)."""


def quiet_tune() -> None:
    """Tune quiet (:data:`QUIET_TUNE`, its INFO logs off): :class:`TrialLines` is the output."""
    os.environ.update(QUIET_TUNE)
    logging.getLogger("ray.tune").setLevel(logging.WARNING)
    # a restored experiment's trials that never started have no results yet, and Tune warns of each
    # (in Tuner.restore, so before fit)
    logging.getLogger("ray.tune.analysis.experiment_analysis").setLevel(logging.ERROR)
    # a failed trial's traceback (about 30 lines) repeats TrialLines' line; the run's own log holds its error
    logging.getLogger("ray.tune.execution.tune_controller").setLevel(logging.CRITICAL)


def fit(tuner: tune.Tuner) -> tune.ResultGrid:
    """``tuner.fit()`` with Tune quiet (:func:`quiet_tune`)."""
    quiet_tune()
    return tuner.fit()


def can_restore(storage: Path) -> bool:
    """Whether ``storage`` holds a Tune experiment's state (written a few seconds into a sweep)."""
    return tune.Tuner.can_restore(str((storage / EXPERIMENT).resolve()))


def restored_tuner(storage: Path, cpus: int) -> tune.Tuner:
    """The experiment in ``storage`` as it was left: finished trials kept, running and failed ones
    started again (each continuing its run folder from its checkpoint)."""
    quiet_tune()
    return tune.Tuner.restore(
        str((storage / EXPERIMENT).resolve()), trainable(cpus), resume_unfinished=True, resume_errored=True
    )
