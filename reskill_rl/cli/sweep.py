"""``reskill sweep``: every run of a study (tasks x algorithms x seeds) as a Ray Tune trial, resumable.

A study file (yaml, :class:`Study`; the shipped ones are ``recipes/studies/``) names the tasks, the
algorithms or settings, the seeds, each algorithm's budget, an overlay for every run and the CPUs
of a trial. Each run is one ``reskill train`` into ``DIR/<task>/<setting>/seed<N>/``, the layout of
``benchmarks/results`` (``reskill compare DIR`` reads a sweep), with the command line
``benchmarks/learning_curves.py`` builds (:func:`setting_arguments`). Ray Tune (reskill_rl/sweep.py)
schedules the trials on a local Ray sized to this machine or on a cluster (``--address``), retries
a failed one, and ``--resume DIR`` restores an interrupted sweep: finished runs are skipped, partial
ones continued from their checkpoints. With ``search:`` (:class:`Search`), Optuna picks the
settings of one run's trials instead, the best written as the overlay ``DIR/best.yaml``. The
sweep's own files are in ``DIR/.sweep/`` (the study as started, the overlay, Tune's state).
docs/scaling.md describes it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

SWEEP_DIR = ".sweep"
"""A sweep's own files inside its ``DIR``: ``study.yaml``, ``config.yaml`` (the overlay), ``tune/``."""
STUDY_FILE = "study.yaml"
OVERLAY_FILE = "config.yaml"
BEST_FILE = "best.yaml"
"""A search's best settings, an overlay in ``DIR``."""
SWEEP_INSTALL = 'pip install -e ".[sweep]"'


def add_parser(commands: argparse._SubParsersAction) -> None:
    sweep = commands.add_parser(
        "sweep", help="every run of a study file (tasks x algorithms x seeds) as Ray Tune trials, resumable"
    )
    sweep.add_argument(
        "study",
        metavar="STUDY",
        nargs="?",
        help="a study file (yaml), or the name of a shipped one (recipes/studies/: figure5, pyramid_stack_5m)",
    )
    sweep.add_argument("--out", metavar="DIR", help="the sweep's folder: DIR/<task>/<setting>/seed<N>/ per run")
    sweep.add_argument(
        "--resume", metavar="DIR", help="continue the sweep in DIR (its study as started): finished runs are skipped"
    )
    sweep.add_argument(
        "--address",
        default=None,
        help="an existing Ray cluster (host:port, ray://host:10001 or auto; default $RAY_ADDRESS, else a local Ray)",
    )
    sweep.add_argument(
        "--num-cpus", type=int, default=None, help="CPUs of a local Ray (default: all of this machine's)"
    )
    sweep.set_defaults(run=run)


def setting_arguments(setting: str, workers: int = 1) -> list[str]:
    """``reskill train`` arguments of a setting name ``SKILLS[+OVERLAY...]`` or ``ALGO[+OVERLAY...]``,
    ``--workers`` included where the recipe has collector workers; ``ValueError`` for an overlay
    that is not in ``recipes/overlays/``."""
    from reskill_rl.cli.recipes import ALGOS, recipe
    from reskill_rl.training.config import OVERLAYS_DIR

    first, *overlays = setting.split("+")
    if first in ALGOS:
        has_workers = "workers" in {f.name for f in dataclasses.fields(recipe(first).Config)}
        arguments = ["--algo", first, *(["--workers", str(workers)] if has_workers else [])]
    else:
        arguments = ["--skills", first, "--workers", str(workers)]
    for name in overlays:
        path = OVERLAYS_DIR / f"{name}.yaml"
        if not path.is_file():
            raise ValueError(f"setting {setting!r}: no overlay {path}")
        arguments += ["--config", str(path)]
    return arguments


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a study: ``reskill train`` of ``setting`` on ``task`` with ``seed``, to ``env_steps``."""

    task: str
    setting: str
    seed: int
    env_steps: int

    @property
    def name(self) -> str:
        return f"{self.task}/{self.setting}/seed{self.seed}"

    def folder(self, root: Path) -> Path:
        return root / self.task / self.setting / f"seed{self.seed}"


SEARCH_KINDS = ("uniform", "loguniform", "randint", "choice")
"""How a search parameter is drawn: ``uniform`` or ``loguniform`` over ``[low, high]``, ``randint``
over the whole numbers ``[low, high]`` (both included), ``choice`` of a list."""
SEARCH_METRICS = ("auc", "success_rate")
"""What a search maximises: the mean success over a run's evaluations (the area under its curve),
or its success (the final evaluation's once it finished)."""


@dataclasses.dataclass(frozen=True)
class Search:
    """A study's ``search:``, Optuna through Ray Tune over Config fields of its one run.

    Attributes:
        parameters: Config field (dotted for a section's: ``env.horizon``) -> ``{KIND: VALUES}``,
            one of :data:`SEARCH_KINDS`.
        metric: one of :data:`SEARCH_METRICS`.
        trials: how many settings are tried.
        grace_env_steps: env steps before the median stopping rule may stop a trial (default: half
            the budget).
        seed: the sampler's seed.
    """

    parameters: Mapping[str, Mapping[str, list]]
    metric: str = "auc"
    trials: int = 4
    grace_env_steps: int | None = None
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.parameters, Mapping) or not self.parameters:
            raise ValueError("search.parameters must map Config fields to a range, e.g. lr: {loguniform: [1e-4, 1e-2]}")
        for name, spec in self.parameters.items():
            _check_parameter(name, spec)
        if self.metric not in SEARCH_METRICS:
            raise ValueError(f"unknown search.metric {self.metric!r}; metrics: {', '.join(SEARCH_METRICS)}")
        _check_count(self.trials, "search.trials", 1)
        _check_count(self.seed, "search.seed", 0)
        if self.grace_env_steps is not None:
            _check_count(self.grace_env_steps, "search.grace_env_steps", 0)

    def space(self) -> dict[str, tuple[str, list]]:
        """Parameter -> ``(kind, values)``."""
        return {name: next(iter(spec.items())) for name, spec in self.parameters.items()}

    def settings(self, budget: int) -> dict:
        """What reskill_rl/sweep.py's ``search_tuner`` reads, the grace period resolved."""
        grace = budget // 2 if self.grace_env_steps is None else self.grace_env_steps
        return {"metric": self.metric, "trials": self.trials, "seed": self.seed, "grace_env_steps": grace}


def _check_parameter(name: str, spec) -> None:
    """``spec`` is ``{KIND: VALUES}`` with a kind of :data:`SEARCH_KINDS` and values that fit it."""
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in SEARCH_KINDS:
        raise ValueError(f"search parameter {name!r}: give one of {', '.join(SEARCH_KINDS)}, e.g. {{uniform: [0, 1]}}")
    ((kind, values),) = spec.items()
    if not isinstance(values, list) or not values or (kind != "choice" and len(values) != 2):
        raise ValueError(f"search parameter {name!r}: {kind} takes {'a list' if kind == 'choice' else '[low, high]'}")
    if kind != "choice" and not values[0] < values[1]:
        raise ValueError(f"search parameter {name!r}: {kind} needs low < high, got {values}")


@dataclasses.dataclass(frozen=True)
class Study:
    """A study file's contents; ``ValueError`` in one line naming an unknown task, algorithm, overlay or key.

    Attributes:
        tasks: names of ``reskill train --task``.
        algos: algorithms of ``reskill train --algo`` or settings ``ALGO[+OVERLAY...]`` /
            ``SKILLS[+OVERLAY...]`` (``benchmarks/learning_curves.py``'s), each a folder of its runs.
        seeds: the seeds of every task and algorithm.
        env_steps: the budget of every run, or a mapping from a setting or its algorithm (or skill
            model) to its budget, with ``default`` for the others.
        config: an overlay of Config fields for every run (as a ``--config`` yaml).
        workers: CPUs of a trial (Ray's resource request), and the collector processes of a
            ReSkill run (``--workers``).
        retries: how often a failed trial is started again (Ray Tune's ``max_failures``).
        exclude: ``task/setting`` pairs left out (Figure 5 has no behaviour prior on Complex Hook).
        search: instead of one run per seed, a search over Config fields (:class:`Search`) of the
            study's one task, setting and seed; the best trial's settings are written as an overlay.
    """

    tasks: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: tuple[int, ...]
    env_steps: int | Mapping[str, int]
    config: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    workers: int = 1
    retries: int = 2
    exclude: tuple[str, ...] = ()
    search: Search | None = None

    def __post_init__(self):
        _check_names(self.tasks, "tasks", str)
        _check_names(self.algos, "algos", str)
        _check_names(self.seeds, "seeds", int)
        _check_names(self.exclude, "exclude", str, empty=True)
        _check_count(self.workers, "workers", 1)
        _check_count(self.retries, "retries", 0)
        if not isinstance(self.config, Mapping):
            raise ValueError(f"config must be a mapping of Config fields, got {type(self.config).__name__}")
        _check_tasks(self.tasks)
        for setting in self.algos:
            _check_setting(setting)
        self._check_budgets()
        self._check_exclude()
        if self.search is not None and (len(self.tasks), len(self.algos), len(self.seeds)) != (1, 1, 1):
            raise ValueError("a search tunes one run: give one task, one setting in algos and one seed")

    def budget(self, setting: str) -> int:
        """The env steps of ``setting``'s runs."""
        if isinstance(self.env_steps, int):
            return self.env_steps
        for key in (setting, setting.split("+")[0], "default"):
            if key in self.env_steps:
                return self.env_steps[key]
        raise ValueError(f"env_steps has no budget for {setting!r}: give env_steps.{setting} or env_steps.default")

    def runs(self) -> list[Run]:
        """Every run but the excluded pairs', in the order their trials start: setting by setting
        as ``algos`` lists them (the slowest first ends a sweep soonest), then task by task, then seed."""
        return [
            Run(task, setting, seed, self.budget(setting))
            for setting in self.algos
            for task in self.tasks
            if f"{task}/{setting}" not in self.exclude
            for seed in self.seeds
        ]

    def _check_budgets(self) -> None:
        budgets = [self.env_steps] if isinstance(self.env_steps, int) else None
        if budgets is None:
            if not isinstance(self.env_steps, Mapping):
                raise ValueError(f"env_steps must be a number or a mapping, got {self.env_steps!r}")
            known = {"default", *self.algos, *(setting.split("+")[0] for setting in self.algos)}
            unknown = sorted(set(self.env_steps) - known)
            if unknown:
                raise ValueError(f"env_steps names {unknown[0]!r}, not an algorithm of the study; algos: {self.algos}")
            budgets = [self.budget(setting) for setting in self.algos]
        for budget in budgets:
            if isinstance(budget, bool) or not isinstance(budget, int) or budget <= 0:
                raise ValueError(f"an env_steps budget is a whole number > 0, got {budget!r}")

    def _check_exclude(self) -> None:
        pairs = {f"{task}/{setting}" for task in self.tasks for setting in self.algos}
        for pair in self.exclude:
            if pair not in pairs:
                raise ValueError(f"exclude names {pair!r}, not a TASK/SETTING pair of the study's tasks and algos")


def _check_names(values, key: str, kind: type, empty: bool = False) -> None:
    """``values`` is a list (a tuple here) of ``kind``, not empty unless ``empty``, without repeats."""
    if not isinstance(values, tuple) or not all(isinstance(v, kind) and not isinstance(v, bool) for v in values):
        raise ValueError(f"{key} must be a list of {kind.__name__}s, got {values!r}")
    if not values and not empty:
        raise ValueError(f"{key} is empty")
    if len(set(values)) < len(values):
        raise ValueError(f"{key} lists a value twice: {list(values)}")


def _check_count(value, key: str, least: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ValueError(f"{key} must be a whole number >= {least}, got {value!r}")


def _check_tasks(tasks: tuple[str, ...]) -> None:
    from reskill_rl.envs.registration import task_names

    for task in tasks:
        if task not in task_names():
            raise ValueError(f"unknown task {task!r}; tasks: {', '.join(task_names())}")


def _check_setting(setting: str) -> None:
    """``setting`` starts with an algorithm of ``reskill train --algo`` or a shipped skill model, and
    its overlays are in ``recipes/overlays/``."""
    from reskill_rl.cli.recipes import ALGOS
    from reskill_rl.shipped import SHIPPED
    from reskill_rl.training.config import OVERLAYS_DIR

    first, *overlays = setting.split("+")
    if first not in ALGOS and first not in SHIPPED:
        raise ValueError(
            f"unknown algorithm {first!r}; algorithms: {', '.join(ALGOS)}; "
            f"or a shipped skill model: {', '.join(SHIPPED)}"
        )
    for name in overlays:
        if not (OVERLAYS_DIR / f"{name}.yaml").is_file():
            raise ValueError(f"setting {setting!r}: no overlay {name!r} in {OVERLAYS_DIR}")


def study_from_dict(values: Any) -> Study:
    """A :class:`Study` from a study file's mapping; ``ValueError`` for an unknown or missing key."""
    if not isinstance(values, dict):
        raise ValueError(f"a study is a mapping of keys, got {type(values).__name__}")
    fields = {field.name: field for field in dataclasses.fields(Study)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r}; keys: {', '.join(fields)}")
    required = [name for name, field in fields.items() if field.default is field.default_factory is dataclasses.MISSING]
    missing = [name for name in required if name not in values]
    if missing:
        raise ValueError(f"no {missing[0]!r} (every study gives {', '.join(required)})")
    as_tuples = {key: tuple(value) if isinstance(value, list) else value for key, value in values.items()}
    if "search" in values:
        as_tuples["search"] = search_from_dict(values["search"])
    return Study(**as_tuples)


def search_from_dict(values: Any) -> Search:
    """A :class:`Search` from a study's ``search:`` mapping; ``ValueError`` for an unknown key."""
    if not isinstance(values, dict):
        raise ValueError(f"search is a mapping of keys, got {type(values).__name__}")
    fields = [field.name for field in dataclasses.fields(Search)]
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"unknown key search.{unknown[0]}; keys: {', '.join(fields)}")
    if "parameters" not in values:
        raise ValueError("search has no 'parameters'")
    return Search(**values)


def read_study(path: str | Path) -> Study:
    """The study file ``path``, or the shipped study of that name (``recipes/studies/NAME.yaml``);
    errors name the file."""
    path = study_path(path)
    try:
        values = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: not yaml ({' '.join(str(error).split())})") from error
    try:
        return study_from_dict(values)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None


def study_path(name: str | Path) -> Path:
    """``name`` as a file, else the shipped study ``recipes/studies/<name>.yaml``."""
    from reskill_rl.training.config import RECIPES_DIR

    path = Path(name)
    if path.is_file():
        return path
    shipped = RECIPES_DIR / "studies" / f"{name}.yaml"
    if shipped.is_file():
        return shipped
    known = sorted(p.stem for p in (RECIPES_DIR / "studies").glob("*.yaml"))
    raise FileNotFoundError(f"no study file {path}, nor a shipped study of that name ({', '.join(known)})")


def trial_of(run: Run, root: Path, study: Study) -> dict:
    """What the trial of ``run`` gets (reskill_rl/sweep.py's ``train_run``): its name, folder,
    budget, and the arguments of ``reskill train`` that start it, all but ``--out`` and the budget."""
    arguments = ["--task", run.task, "--seed", str(run.seed), *setting_arguments(run.setting, study.workers)]
    if study.config:
        arguments += ["--config", str((root / SWEEP_DIR / OVERLAY_FILE).resolve())]
    return {
        "name": run.name,
        "folder": str(run.folder(root).resolve()),
        "env_steps": run.env_steps,
        "arguments": arguments,
    }


def check_configs(trials: list[dict], search: Search | None) -> None:
    """Every (task, setting)'s config built from its arguments as ``reskill train`` builds it (a
    search's with each parameter at its first value), so that a setting the recipe does not have
    stops the sweep before any trial."""
    import tempfile

    from reskill_rl.cli import build_parser
    from reskill_rl.cli.train import config_from_args
    from reskill_rl.sweep import nested

    parser = build_parser()
    with tempfile.TemporaryDirectory() as folder:
        probe = []
        if search is not None:
            first = {name: values[0] for name, (_, values) in search.space().items()}
            (Path(folder) / "probe.yaml").write_text(yaml.safe_dump(nested(first)))
            probe = ["--config", str(Path(folder) / "probe.yaml")]
        for arguments in {tuple(trial["arguments"]) for trial in trials}:
            config_from_args(parser.parse_args(["train", *arguments, *probe, "--out", folder]))


def open_sweep(args: argparse.Namespace) -> tuple[Path, Study]:
    """The sweep's folder and study: a new sweep writes its study and overlay into ``DIR/.sweep/``;
    ``--resume DIR`` reads them back."""
    if args.resume:
        if args.study or args.out:
            raise ValueError("--resume DIR continues the sweep with its own study: give no STUDY and no --out")
        root = Path(args.resume)
        started = root / SWEEP_DIR / STUDY_FILE
        if not started.is_file():
            raise FileNotFoundError(
                f"{root} holds no sweep (no {started}); start one with `reskill sweep STUDY --out {root}`"
            )
        return root, read_study(started)
    if not args.study or not args.out:
        raise ValueError("give STUDY and --out DIR (or --resume DIR)")
    root, study = Path(args.out), read_study(args.study)
    own = root / SWEEP_DIR
    if (own / STUDY_FILE).is_file():
        raise FileExistsError(f"{root} holds a sweep already: continue it with `reskill sweep --resume {root}`")
    own.mkdir(parents=True, exist_ok=True)
    (own / STUDY_FILE).write_text(study_path(args.study).read_text())
    if study.config:
        (own / OVERLAY_FILE).write_text(yaml.safe_dump(dict(study.config), sort_keys=False))
    return root, study


def summary_rows(study: Study, root: Path) -> list[list[str]]:
    """One row per run: its name, how far it got, and its final and best success once finished."""
    from reskill_rl.sweep import evaluations, summary_of

    rows = []
    for run in study.runs():
        folder = run.folder(root)
        summary = summary_of(folder)
        if summary is not None and summary["env_steps"] >= run.env_steps:
            final, best = f"{summary['final_success_rate']:.2f}", f"{summary['best_success_rate']:.2f}"
            rows.append([run.name, "finished", str(summary["env_steps"]), final, best])
        else:
            done = evaluations(folder)
            rows.append([run.name, "partial" if done else "not started", str(done[-1][0] if done else 0), "", ""])
    return rows


def table(header: list[str], rows: list[list[str]]) -> str:
    """``rows`` under ``header`` as a markdown table."""
    lines = [header, ["---"] * len(header), *rows]
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def search_run(trial: dict) -> dict:
    """A search's run: the study's one run, its trials in ``<task>/<setting>/search/<trial id>/``."""
    folder = Path(trial["folder"]).parent / "search"
    return {**trial, "name": trial["name"].rsplit("/", 1)[0] + "/search", "folder": str(folder)}


def write_best(root: Path, results, search: Search) -> str:
    """The best finished trial's settings as an overlay, ``DIR/best.yaml``; says which, or why none."""
    from reskill_rl.sweep import best_trial

    best = best_trial(results, search.metric)
    if best is None:
        return "no search trial finished: no best.yaml written"
    params, value, name = best
    path = root / BEST_FILE
    header = f"# The best of {len(results)} search trials by {search.metric}: {name}, {value:.3f}.\n"
    path.write_text(header + f"#   reskill train --config {path} ...\n" + yaml.safe_dump(params, sort_keys=False))
    return f"best: {name} ({search.metric} {value:.3f}), its settings in {path}"


def search_rows(results, metric: str) -> list[list[str]]:
    """One row per search trial: its name, settings, how it ended, its env steps and ``metric``."""
    rows = []
    for result in results:
        metrics = result.metrics or {}
        state = "failed" if result.error else "finished" if metrics.get("finished") else "stopped"
        value = f"{metrics[metric]:.3f}" if metric in metrics else ""
        params = ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.config["params"].items()
        )
        name = f"{result.config['run']['name']}/{metrics.get('trial_id', '?')}"
        rows.append([name, params, state, str(metrics.get("env_steps", 0)), value])
    return rows


def import_sweep():
    """reskill_rl/sweep.py, or one line naming the extra to install when Ray Tune is missing."""
    from reskill_rl.ray_backend import RayUnavailableError

    try:
        from reskill_rl import sweep
    except ImportError as error:
        raise RayUnavailableError(
            f"reskill sweep needs Ray Tune, which is not installed ({error}); install it with `{SWEEP_INSTALL}`"
        ) from error
    return sweep


def run(args: argparse.Namespace) -> int:
    root, study = open_sweep(args)
    trials = [trial_of(one, root, study) for one in study.runs()]
    check_configs(trials, study.search)
    sweep = import_sweep()
    from reskill_rl.ray_backend import connect

    storage = root / SWEEP_DIR
    with connect(args.address, args.num_cpus) as ray:
        cpus = ray.cluster_resources().get("CPU", 0)
        if cpus < study.workers:
            raise ValueError(f"a trial asks for {study.workers} CPUs (workers), and the Ray cluster has {cpus:g}")
        if args.resume and sweep.can_restore(storage):
            tuner = sweep.restored_tuner(storage, study.workers)
        elif study.search is not None:  # a new search, or one killed before Tune first saved its state
            settings = study.search.settings(trials[0]["env_steps"])
            space = study.search.space()
            tuner = sweep.search_tuner(search_run(trials[0]), space, settings, storage, study.workers, study.retries)
        else:  # a new sweep, or one killed before Tune first saved its state: the run folders hold the progress
            tuner = sweep.grid_tuner(trials, storage, study.workers, study.retries)
        results = sweep.fit(tuner)
    if study.search is not None:
        header = ["trial", "settings", "state", "env steps", study.search.metric]
        print(table(header, search_rows(results, study.search.metric)))
        print(write_best(root, results, study.search))
        return 0
    rows = summary_rows(study, root)
    print(table(["run", "state", "env steps", "final success", "best success"], rows))
    unfinished = sum(row[1] != "finished" for row in rows)
    if unfinished:
        print(
            f"reskill sweep: {unfinished} of {len(rows)} runs did not finish; continue with "
            f"`reskill sweep --resume {root}`",
            file=sys.stderr,
        )
        return 1
    return 0
