"""``reskill sweep`` killed and resumed, and its overhead, on a study of tiny PPO runs on a local 2-CPU Ray.

Run: ``nice -n 5 python benchmarks/sweep_resume.py [--out DIR] [--seeds 8] [--kill-after 3]`` (a few
minutes; DIR defaults to a new temporary folder, kept). Four phases:

1. by hand: each run's ``reskill train`` command line (as ``reskill sweep`` builds it, with the study's
   overlay as ``--config``) into ``DIR/alone/``, two at a time, timed. These are the runs made alone.
2. sweep: the study swept without interruption into ``DIR/sweep/``, timed (``--num-cpus 2``, so two
   trials at a time): the overhead is the ratio of the two wall times; ``uptime``'s load average is
   printed at each phase, the machine being shared.
3. kill and resume: the study swept into ``DIR/killed/``, its driver and at once its session (Ray's
   processes) SIGKILLed on the first trial line of 200 env steps once ``--kill-after`` trials finished
   (the folders' state is shown as the kill left them); then ``reskill sweep --resume``, during which
   the ``reskill train`` of a run the first driver had not started is SIGKILLed after its first
   evaluation (its trial must be retried and finish).
4. every run folder of 2 and 3 against the run made alone: ``metrics.csv``'s rows each once and equal
   (wall time left out), ``summary.json``'s task, env steps, final and best success and final
   evaluation equal, and ``config.json`` equal; ``scalars.csv`` (training losses) is shown beside,
   not judged (a run continued from its checkpoint collects afresh from there).

Prints one row per run and a last line, EQUAL or DIFFERENT. The sweeps' outputs are in ``DIR/*.log``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from reskill_rl.cli.sweep import Study, setting_arguments

TINY = {  # tests/test_baselines.py's TINY and TINY_ALGO["ppo"], as tests/test_sweep.py's TINY_STUDY
    "env": {"horizon": 20},
    "env_steps": 400,
    "num_envs": 2,
    "eval_every": 200,
    "eval_episodes": 2,
    "final_eval_episodes": 2,
    "checkpoint_every": 200,
    "frames_per_batch": 200,
    "normalizer_steps": 40,
}
CPUS = 2
SWEEP = [sys.executable, "-m", "reskill_rl.cli", "sweep", "--num-cpus", str(CPUS)]
TRAIN = [sys.executable, "-m", "reskill_rl.cli", "train"]
SUMMARY_KEYS = ("task", "env_steps", "final_success_rate", "best_success_rate", "final_eval")
FINISHED = re.compile(r"^\S+/seed\d+: finished")
FIRST_EVALUATION = re.compile(r"^\S+/seed\d+: 200 env steps")


def load() -> str:
    """``uptime``'s load averages (1, 5, 15 min)."""
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.split("load average:")[-1].strip()


def by_hand(commands: list[list[str]], logs: Path, parallel: int = CPUS) -> float:
    """Run ``commands`` (``reskill train``), ``parallel`` at a time as a shell user would, each
    with one torch thread as a sweep's trial has; returns the wall time. Every one must succeed."""
    logs.mkdir(parents=True, exist_ok=True)
    pending, running = list(enumerate(commands)), []
    start = time.perf_counter()
    while pending or running:
        while pending and len(running) < parallel:
            index, command = pending.pop(0)
            with open(logs / f"{index}.log", "w") as log:
                env = dict(os.environ, OMP_NUM_THREADS="1")
                running.append(subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env))
        time.sleep(0.1)
        for process in [p for p in running if p.poll() is not None]:
            if process.returncode:
                raise RuntimeError(f"{' '.join(process.args)} exited with {process.returncode}; logs in {logs}")
            running.remove(process)
    return time.perf_counter() - start


def sweep(arguments: list[str], log: Path) -> tuple[int, float]:
    """``reskill sweep ARGUMENTS`` to its end, its output in ``log``; its exit status and wall time."""
    start = time.perf_counter()
    with open(log, "w") as out:
        code = subprocess.run([*SWEEP, *arguments], stdout=out, stderr=subprocess.STDOUT).returncode
    return code, time.perf_counter() - start


def sweep_killed(study: Path, out: Path, kill_after: int, log: Path) -> str:
    """``reskill sweep STUDY --out OUT`` SIGKILLed (its session too) on the first trial line of
    200 env steps after ``kill_after`` trials finished; returns the line it was killed on."""
    driver = subprocess.Popen(
        [*SWEEP, str(study), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    finished, killed_on = 0, "(the sweep ended first)"
    with open(log, "w") as copy:
        for line in driver.stdout:
            copy.write(line)
            finished += bool(FINISHED.match(line))
            if finished >= kill_after and FIRST_EVALUATION.match(line):
                killed_on = line.strip()
                break
    driver.kill()
    with contextlib.suppress(ProcessLookupError):  # and at once Ray's processes, which a killed driver
        os.killpg(driver.pid, signal.SIGKILL)  # leaves behind (the trials' `reskill train` die with them)
    driver.wait()
    return killed_on


def train_process(folder: Path) -> int | None:
    """The pid of a ``reskill train`` process writing ``folder``, if one runs."""
    for entry in Path("/proc").iterdir():
        with contextlib.suppress(OSError):
            command = (entry / "cmdline").read_bytes().split(b"\0")
            if b"train" in command and str(folder).encode() in command:
                return int(entry.name)
    return None


def kill_after_first_evaluation(folder: Path, done: threading.Event, killed: list) -> None:
    """SIGKILL the ``reskill train`` of ``folder`` once its metrics.csv has the 200-env-step row (its
    checkpoint is written with it), unless ``done`` comes first; its pid is added to ``killed``."""
    while not done.is_set():
        metrics, pid = folder / "metrics.csv", train_process(folder)
        if pid is not None and metrics.is_file() and "\n200," in metrics.read_text():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
            return
        time.sleep(0.2)


def state(folder: Path) -> str:
    """How far the run in ``folder`` got: finished, a checkpoint's env steps, started or not."""
    if (folder / "summary.json").is_file():
        return "finished"
    if (folder / "checkpoint" / "manifest.json").is_file():
        return f"checkpoint, rows {'/'.join(row[0] for row in metrics_rows(folder))}"
    return "started" if folder.is_dir() else "not started"


def metrics_rows(run: Path) -> list[list[str]]:
    """metrics.csv's rows without the wall-time column (none before it is written)."""
    if not (run / "metrics.csv").is_file():
        return []
    return [line.split(",")[:3] for line in (run / "metrics.csv").read_text().splitlines()[1:]]


def differences(run: Path, alone: Path) -> list[str]:
    """What of ``run`` is not as in ``alone``, the same run made alone: empty when equal."""
    if not (run / "summary.json").is_file():
        return ["not finished"]
    found = []
    rows = metrics_rows(run)
    steps = [row[0] for row in rows]
    if len(set(steps)) < len(steps):
        found.append(f"metrics rows repeated ({'/'.join(steps)})")
    if rows != metrics_rows(alone):
        found.append("metrics rows")
    summary, reference = (json.loads((path / "summary.json").read_text()) for path in (run, alone))
    found += [f"summary {key}" for key in SUMMARY_KEYS if summary.get(key) != reference.get(key)]
    if (run / "config.json").read_text() != (alone / "config.json").read_text():
        found.append("config.json")
    return found


def scalars_equal(run: Path, alone: Path) -> str:
    """Whether ``scalars.csv`` (every training and evaluation scalar) is the same in both."""
    return "same" if (run / "scalars.csv").read_text() == (alone / "scalars.csv").read_text() else "differs"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="the benchmark's folder (default: a new temporary one)")
    parser.add_argument("--seeds", type=int, default=8, help="runs of the study: PPO on Slippery Push, seeds 0..N-1")
    parser.add_argument("--kill-after", type=int, default=3, help="trials finished before the driver is killed")
    args = parser.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="sweep_resume."))
    root.mkdir(parents=True, exist_ok=True)
    values = {"tasks": ["slippery_push"], "algos": ["ppo"], "seeds": list(range(args.seeds)), "env_steps": 400}
    values.update(config=TINY, workers=1, retries=2)
    study_file, overlay = root / "study.yaml", root / "overlay.yaml"
    study_file.write_text(yaml.safe_dump(values, sort_keys=False))
    overlay.write_text(yaml.safe_dump(TINY, sort_keys=False))
    study = Study(**{key: tuple(value) if isinstance(value, list) else value for key, value in values.items()})
    runs = study.runs()
    print(f"{len(runs)} runs of {values['env_steps']} env steps, {CPUS} at a time, in {root}")

    def command(run, folder: Path) -> list[str]:  # the trial's arguments (reskill_rl/cli/sweep.py's trial_of)
        arguments = ["--task", run.task, "--seed", str(run.seed), *setting_arguments(run.setting, study.workers)]
        return [*TRAIN, *arguments, "--config", str(overlay), "--out", str(folder), "--env-steps", str(run.env_steps)]

    print(f"load before: {load()}", flush=True)
    hand_s = by_hand([command(run, run.folder(root / "alone")) for run in runs], root / "alone-logs")
    print(f"by hand: {hand_s:.1f} s; load {load()}", flush=True)
    code, sweep_s = sweep([str(study_file), "--out", str(root / "sweep")], root / "sweep.log")
    print(f"sweep: {sweep_s:.1f} s, exit {code}; load {load()}", flush=True)
    print(f"overhead: sweep / by hand = {sweep_s / hand_s:.2f}", flush=True)

    killed_root = root / "killed"
    killed_on = sweep_killed(study_file, killed_root, args.kill_after, root / "killed.log")
    left = {run.name: state(run.folder(killed_root)) for run in runs}
    while any(train_process(run.folder(killed_root)) for run in runs):  # the trials' processes die with Ray's
        time.sleep(0.5)
    print(f"driver killed on: {killed_on}", flush=True)
    victim = next((run for run in reversed(runs) if left[run.name] == "not started"), runs[-1])
    done, killed = threading.Event(), []
    watcher = threading.Thread(target=kill_after_first_evaluation, args=(victim.folder(killed_root), done, killed))
    watcher.start()
    resume_code, resume_s = sweep(["--resume", str(killed_root)], root / "resumed.log")
    done.set()
    watcher.join()
    print(f"resumed: {resume_s:.1f} s, exit {resume_code}; load {load()}")
    output = (root / "resumed.log").read_text().splitlines()
    retries = [line for line in output if line.startswith(f"{victim.name}: failed")]
    finished_victim = [line for line in output if line.startswith(f"{victim.name}: finished")]
    print(f"worker of {victim.name} killed: {'pid ' + str(killed[0]) if killed else 'no (it ended first)'}")
    for line in retries + finished_victim:
        print(f"  {line}")

    print()
    print("| run | after the kill | swept vs alone | killed+resumed vs alone | scalars.csv swept / resumed |")
    print("| --- | --- | --- | --- | --- |")
    equal = code == 0 and resume_code == 0
    for run in runs:
        alone = run.folder(root / "alone")
        swept, resumed = run.folder(root / "sweep"), run.folder(killed_root)
        found = [differences(swept, alone), differences(resumed, alone)]
        equal = equal and not any(found)
        shown = [", ".join(f) or "equal" for f in found]
        scalars = f"{scalars_equal(swept, alone)} / {scalars_equal(resumed, alone)}"
        print(f"| {run.name} | {left[run.name]} | {shown[0]} | {shown[1]} | {scalars} |")
    print(f"killed worker's trial retried and finished: {'yes' if killed and retries and finished_victim else 'no'}")
    print("EQUAL" if equal else "DIFFERENT")


if __name__ == "__main__":
    main()
