"""``reskill sweep`` (reskill_rl/cli/sweep.py, reskill_rl/sweep.py): study files refused in one line
when they name what does not exist; a study of three tiny PPO runs on a local 2-CPU Ray, its driver
SIGKILLed mid-study, then ``--resume`` with one trial's ``reskill train`` killed on the way, ends
with every run finished once and equal to the same run made alone; a four-trial search writes a
loadable best overlay.

One sweep for the module (each Ray start and each trial's process cost seconds); the Ray tests are
skipped only when Ray Tune is not importable (the dev extra installs it, so CI runs them).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from test_baselines import TINY, TINY_ALGO

from reskill_rl.analysis.results import find_runs
from reskill_rl.cli import main
from reskill_rl.cli.sweep import Study, read_study, study_from_dict, trial_of
from reskill_rl.training.run_logger import read_scalars

ROOT = Path(__file__).resolve().parents[1]
TINY_STUDY = {
    "tasks": ["slippery_push"],
    "algos": ["ppo"],
    "seeds": [0, 1, 2],
    "env_steps": 400,
    "config": {**TINY, **TINY_ALGO["ppo"]},
    "workers": 1,
    "retries": 2,
}
SWEEP = [sys.executable, "-m", "reskill_rl.cli", "sweep", "--num-cpus", "2"]
TRIAL_LINE = re.compile(r"slippery_push/ppo/seed\d: 200 env steps")


def write_study(path: Path, **changes) -> Path:
    path.write_text(yaml.safe_dump({**TINY_STUDY, **changes}))
    return path


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"algos": ["ppo", "dqn"]}, "unknown algorithm 'dqn'"),
        ({"algos": ["block+no_such_overlay"]}, "no overlay 'no_such_overlay'"),
        ({"tasks": ["slipery_push"]}, "unknown task 'slipery_push'"),
        ({"seed": [0]}, "unknown key 'seed'"),
        ({"env_steps": {"default": 400, "sac": 100}}, "env_steps names 'sac'"),
        ({"exclude": ["complex_hook/ppo"]}, "exclude names 'complex_hook/ppo'"),
        ({"workers": 0}, "workers must be a whole number >= 1"),
        ({"search": {"parameters": {"ppo.lr": {"uniform": [0, 1]}}, "trails": 4}}, "unknown key search.trails"),
        ({"search": {"parameters": {"ppo.lr": {"normal": [0, 1]}}}}, "search parameter 'ppo.lr': give one of"),
        ({"search": {"parameters": {"ppo.lr": {"uniform": [0, 1]}}, "metric": "loss"}}, "unknown search.metric"),
        ({"search": {"parameters": {"ppo.lr": {"uniform": [0, 1]}}}}, "a search tunes one run"),
    ],
)
def test_a_study_naming_what_does_not_exist_is_refused_in_one_line(tmp_path, capsys, changes, named):
    study = write_study(tmp_path / "study.yaml", **changes)
    assert main(["sweep", str(study), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert named in error and error.count("\n") == 1 and str(study) in error
    assert not (tmp_path / "out").exists()


def test_a_search_over_a_setting_the_recipe_lacks_is_refused_before_ray_starts(tmp_path, capsys):
    search = {"parameters": {"ppo.lr_typo": {"uniform": [0.001, 0.01]}}}
    study = write_study(tmp_path / "study.yaml", seeds=[0], search=search)
    assert main(["sweep", str(study), "--out", str(tmp_path / "out")]) == 2
    assert "lr_typo" in capsys.readouterr().err


def test_a_sweep_folder_is_continued_only_by_resume(tmp_path, capsys):
    """``--resume`` of a folder without a sweep names how to start one; a new sweep into a sweep's
    folder names ``--resume``."""
    assert main(["sweep", "--resume", str(tmp_path)]) == 2 and "holds no sweep" in capsys.readouterr().err
    study = write_study(tmp_path / "study.yaml")
    (tmp_path / "out" / ".sweep").mkdir(parents=True)
    (tmp_path / "out" / ".sweep" / "study.yaml").write_text(study.read_text())
    assert main(["sweep", str(study), "--out", str(tmp_path / "out")]) == 2
    assert f"continue it with `reskill sweep --resume {tmp_path / 'out'}`" in capsys.readouterr().err


def test_a_study_lacking_a_key_names_it():
    values = {key: value for key, value in TINY_STUDY.items() if key != "seeds"}
    with pytest.raises(ValueError, match="no 'seeds'"):
        study_from_dict(values)


def test_the_figure5_study_has_the_runs_of_the_script():
    """recipes/studies/figure5.yaml holds recipes/reproduce_figure5.sh's methods and budgets."""
    script = (ROOT / "recipes" / "reproduce_figure5.sh").read_text()
    algos = re.search(r'ALGOS=\$\{ALGOS:-"([^"]+)"\}', script).group(1).split()
    study = read_study("figure5")
    assert sorted(study.algos) == sorted(algos) and list(study.seeds) == [0, 1, 2]
    assert {algo: study.budget(algo) for algo in algos} == {
        algo: 300_000 if algo in ("sac", "hac") else 1_000_000 for algo in algos
    }
    runs = study.runs()
    assert len(runs) == 4 * 8 * 3 - 3 and not any(
        r.task == "complex_hook" and r.setting == "behaviour_prior" for r in runs
    )
    (run,) = {r.setting: r for r in read_study("pyramid_stack_5m").runs() if r.seed == 0}.values()
    assert (run.task, run.setting, run.env_steps) == ("pyramid_stack", "block", 5_000_000)


def test_a_trial_runs_the_command_line_of_benchmarks_learning_curves(tmp_path):
    study = Study(tasks=("pyramid_stack",), algos=("block+hl_entropy", "sac"), seeds=(1,), env_steps=1000, workers=2)
    block, sac = (trial_of(run, tmp_path, study) for run in study.runs())
    folder = str((tmp_path / "pyramid_stack" / "block+hl_entropy" / "seed1").resolve())
    start, resume = pytest.importorskip("reskill_rl.sweep").commands(block)
    assert start[:8] == ["--task", "pyramid_stack", "--seed", "1", "--skills", "block", "--workers", "2"]
    assert start[8] == "--config" and Path(start[9]).name == "hl_entropy.yaml"
    assert start[10:] == ["--out", folder, "--env-steps", "1000"]
    assert resume == ["--resume", folder, "--env-steps", "1000"]
    assert "--workers" not in sac["arguments"]  # SAC has no collector workers


def kill_session(process: subprocess.Popen) -> None:
    """SIGKILL the driver, then whatever is left of its session (a killed driver leaves Ray's
    dashboard agent behind)."""
    process.send_signal(signal.SIGKILL)
    process.wait()
    time.sleep(2)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)


def train_process(folder: Path) -> int | None:
    """The pid of the ``reskill train`` process writing ``folder``, if one runs."""
    for entry in Path("/proc").iterdir():
        try:
            command = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"train" in command and str(folder).encode() in command:
            return int(entry.name)
    return None


def kill_after_first_evaluation(folder: Path, done: threading.Event) -> None:
    """Kill the ``reskill train`` of ``folder`` once its metrics.csv has the 200-env-step row (its
    checkpoint is written with it), unless ``done`` comes first."""
    while not done.is_set():
        metrics = folder / "metrics.csv"
        pid = train_process(folder)
        if pid is not None and metrics.is_file() and "\n200," in metrics.read_text():
            os.kill(pid, signal.SIGKILL)
            return
        time.sleep(0.2)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The tiny study swept: its driver SIGKILLed once a trial reported 200 env steps, then
    ``--resume`` with the ``reskill train`` of a run the first driver had not started killed after
    its first evaluation. Returns the folder, the resumed sweep's exit status and output, and that
    run's folder."""
    pytest.importorskip("ray.tune")
    root = tmp_path_factory.mktemp("sweep")
    study, out = write_study(root / "study.yaml"), root / "out"
    first = subprocess.Popen(
        [*SWEEP, str(study), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    for line in first.stdout:
        if TRIAL_LINE.match(line):
            break
    kill_session(first)
    folders = [out / "slippery_push" / "ppo" / f"seed{seed}" for seed in TINY_STUDY["seeds"]]
    victim = next((folder for folder in folders if not folder.is_dir()), folders[-1])
    done = threading.Event()
    watcher = threading.Thread(target=kill_after_first_evaluation, args=(victim, done))
    watcher.start()
    resumed = subprocess.run([*SWEEP, "--resume", str(out)], capture_output=True, text=True, start_new_session=True)
    done.set()
    watcher.join()
    return {"out": out, "code": resumed.returncode, "output": resumed.stdout + resumed.stderr, "victim": victim}


def metrics_steps(run: Path) -> list[int]:
    return [int(line.split(",")[0]) for line in (run / "metrics.csv").read_text().splitlines()[1:]]


def test_a_killed_sweep_resumes_to_every_run_finished_once(swept):
    assert swept["code"] == 0, swept["output"]
    runs = sorted((swept["out"] / "slippery_push" / "ppo").glob("seed?"))
    assert [run.name for run in runs] == ["seed0", "seed1", "seed2"]
    for run in runs:
        assert json.loads((run / "summary.json").read_text())["env_steps"] == 400
        assert metrics_steps(run) == [0, 200, 400], run
        for key, (steps, _) in read_scalars(run).items():
            assert list(steps) == sorted(set(steps)), (run, key)
    for run in runs:
        assert f"| slippery_push/ppo/{run.name} | finished | 400 |" in swept["output"]
    assert {name: len(seeds) for name, seeds in find_runs(swept["out"])["slippery_push"].items()} == {"ppo": 3}


def test_a_trial_whose_process_is_killed_is_retried_and_finishes(swept):
    name = f"slippery_push/ppo/{swept['victim'].name}"
    (line,) = [line for line in swept["output"].splitlines() if line.startswith(f"{name}: failed")]
    assert "reskill train exited with -9" in line and line.endswith("retry 1 of 2"), swept["output"]
    assert metrics_steps(swept["victim"]) == [0, 200, 400]


def test_each_run_equals_the_same_run_made_alone(swept, tmp_path, capsys):
    """The same command line into another folder: the same config, evaluations and summary, and the
    same training scalars up to the first checkpoint (a resumed run's collection restarts there)."""
    from reskill_rl import sweep

    study = study_from_dict(TINY_STUDY)
    for run in study.runs():
        trial = trial_of(run, swept["out"], study)
        alone = tmp_path / run.name
        start, _ = sweep.commands({**trial, "folder": str(alone)})
        assert main(["train", *start]) == 0
        swept_run = Path(trial["folder"])
        assert (swept_run / "config.json").read_text() == (alone / "config.json").read_text()
        assert evaluation_rows(swept_run) == evaluation_rows(alone)
        assert summary_numbers(swept_run) == summary_numbers(alone)
        assert scalars_until(swept_run, 200) == scalars_until(alone, 200)


def evaluation_rows(run: Path) -> list[list[str]]:
    """metrics.csv without its wall-time column."""
    return [line.split(",")[:3] for line in (run / "metrics.csv").read_text().splitlines()]


def summary_numbers(run: Path) -> dict:
    summary = json.loads((run / "summary.json").read_text())
    return {key: value for key, value in summary.items() if key not in ("wall_time_s", "commit")}


def scalars_until(run: Path, env_steps: int) -> dict:
    return {
        key: [(int(s), float(v)) for s, v in zip(steps, values, strict=True) if s <= env_steps]
        for key, (steps, values) in read_scalars(run).items()
    }


def test_a_tiny_search_writes_its_best_settings_as_a_loadable_overlay(tmp_path):
    """Four trials over PPO's learning rate (Optuna through Tune, seeded): each trial trains with
    its sampled rate, and best.yaml is an overlay that ``reskill train --config`` reads."""
    pytest.importorskip("optuna")
    pytest.importorskip("ray.tune")
    from reskill_rl.cli.recipes import config_for

    search = {"parameters": {"ppo.lr": {"loguniform": [0.0001, 0.01]}}, "metric": "auc", "trials": 4}
    study = write_study(tmp_path / "study.yaml", seeds=[0], search=search)
    done = subprocess.run([*SWEEP, str(study), "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    trials = sorted((tmp_path / "out" / "slippery_push" / "ppo" / "search").glob("*.yaml"))
    rates = [yaml.safe_load(path.read_text())["ppo"]["lr"] for path in trials]
    assert len(set(rates)) == 4 and all(0.0001 <= rate <= 0.01 for rate in rates)
    for path, rate in zip(trials, rates, strict=True):
        assert json.loads((path.with_suffix("") / "config.json").read_text())["ppo"]["lr"] == rate
    best = tmp_path / "out" / "best.yaml"
    assert config_for("ppo", "slippery_push", overlays=(best,)).ppo.lr in rates
    assert f"its settings in {best}" in done.stdout
