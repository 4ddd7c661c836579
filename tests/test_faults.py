"""Fault injection: ``reskill collect``, ``train-skills`` and ``train`` killed with SIGKILL at chosen
points, then resumed (docs/reliability.md).

Each kill runs the real command in a subprocess whose chosen library function sends SIGKILL to
its own process just before or just after its n-th call, so the point is exact and the test
seeded: during a shard write, during or right after a checkpoint write, between batches. After
the resume the step counter continues from the last checkpoint, the data equals an uninterrupted
run's, no ``.tmp`` or half-written file remains and the final files load.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from reskill_rl.data import CollectConfig, SkillDataset, collect
from reskill_rl.modules import load_skill_model
from reskill_rl.training import SkillTrainingConfig, train_skills
from reskill_rl.training.checkpoints import has_checkpoint, read_checkpoint
from reskill_rl.training.run_logger import read_scalars

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(
    os.environ,
    PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    OMP_NUM_THREADS="1",
    MUJOCO_GL="egl",
)
BLOCK = "reskill/FetchBlockSkills-v0"

DRIVER = """
import importlib, os, signal, sys
module_name, name, when, where, *argv = sys.argv[1:]
module = importlib.import_module(module_name)
original, calls = getattr(module, name), [0]
def wrapped(*args, **kwargs):
    calls[0] += 1
    if calls[0] == int(when) and where == "before":
        os.kill(os.getpid(), signal.SIGKILL)
    result = original(*args, **kwargs)
    if calls[0] == int(when) and where == "after":
        os.kill(os.getpid(), signal.SIGKILL)
    return result
setattr(module, name, wrapped)
from reskill_rl.cli import main
sys.exit(main(argv))
"""


def killed(target: str, when: int, where: str, argv) -> None:
    """Run ``reskill ARGV``, SIGKILLed ``where`` ("before"/"after") the ``when``-th call of ``target``
    (``module:name``)."""
    module, name = target.split(":")
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER, module, name, str(when), where, *map(str, argv)],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    # the resource tracker cleans up after a killed run: at most tqdm's lock, no longer PPO's buffers' dozens
    assert not re.search(r"There appear to be ([2-9]|\d\d+) leaked semaphore", proc.stderr), proc.stderr[-2000:]


def reskill(argv) -> str:
    """Run ``reskill ARGV`` to the end; its stderr."""
    proc = subprocess.run(
        [sys.executable, "-m", "reskill_rl.cli", *map(str, argv)], env=ENV, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0 and "leaked" not in proc.stderr, proc.stderr[-2000:]
    return proc.stderr


def leftovers(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp") or p.name.startswith((".tmp_", ".checkpoint."))]


# -- collect ---------------------------------------------------------------------------------------
COLLECT = [
    "collect",
    "--env",
    BLOCK,
    "--controllers",
    "push,pick_place",
    "--episodes",
    "6",
    "--shard-size",
    "2",
    "--seed",
    "5",
    "--workers",
    "1",
]


@pytest.fixture(scope="module")
def reference_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "data"
    collect(CollectConfig(BLOCK, ("push", "pick_place"), episodes=6, shard_size=2, seed=5), out, progress=False)
    return SkillDataset(out, val_fraction=0.2)


@pytest.mark.parametrize(
    "kill_before_call, rerun",
    [
        (3, ["--resume"]),  # inside shard 1's write: shard 0 whole, shard 1 half-written
        (2, []),  # inside the first shard's write: nothing finished, the same command starts over
    ],
)
def test_collect_killed_while_writing_a_shard_resumes_to_the_same_data(
    reference_data, tmp_path, kill_before_call, rerun
):
    out = tmp_path / "data"
    # write_json_atomic's calls: the empty manifest, then each shard's shard.json inside its temporary folder
    killed("reskill_rl.data.collect:write_json_atomic", kill_before_call, "before", [*COLLECT, "--out", out])
    assert leftovers(out) and len(list((out / "shards").glob("shard_*"))) == kill_before_call - 2
    err = reskill([*COLLECT, "--out", out, *rerun])
    assert rerun or "collecting from the start" in err
    assert not leftovers(out)
    resumed = SkillDataset(out, val_fraction=0.2)
    for key in ("states", "actions", "raw_actions"):
        assert torch.equal(resumed.steps[key], reference_data.steps[key]), key
    assert torch.equal(resumed.trajectories["reset_seed"], reference_data.trajectories["reset_seed"])


def test_a_killed_collection_worker_ends_the_run_with_a_clear_error_and_resume_finishes(tmp_path):
    out = tmp_path / "data"
    argv = ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "60", "--shard-size", "2", "--out", out]
    proc = subprocess.Popen(
        [sys.executable, "-m", "reskill_rl.cli", *map(str, argv), "--workers", "2"],
        env=ENV,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        while not list((out / "shards").glob("shard_*")) and proc.poll() is None:
            time.sleep(0.05)
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        workers = [
            pid
            for pid in children
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
            and b"resource_tracker" not in Path(f"/proc/{pid}/cmdline").read_bytes()
        ]
        os.kill(int(workers[0]), signal.SIGKILL)
        err = proc.communicate(timeout=120)[1]
    finally:
        proc.kill()
    assert proc.returncode == 1 and "a collection worker died" in err and "--resume" in err, err[-2000:]
    reskill([*argv, "--resume", "--workers", "1"])
    assert not leftovers(out)
    assert SkillDataset(out, val_fraction=0.1).manifest["counts"]["attempted"] == 60


# -- train-skills ---------------------------------------------------------------------------------
TINY_SKILLS = dict(steps=60, batch_size=32, val_every=30, val_windows=64, log_every=10, checkpoint_every=20)


@pytest.fixture(scope="module")
def skills_run(tmp_path_factory):
    """A dataset, the tiny config as yaml, and the model an uninterrupted run trains."""
    root = tmp_path_factory.mktemp("skills")
    collect(CollectConfig(BLOCK, ("push", "pick_place"), episodes=20, shard_size=10), root / "data", progress=False)
    (root / "tiny.yaml").write_text("".join(f"{k}: {v}\n" for k, v in TINY_SKILLS.items()))
    train_skills(SkillTrainingConfig(**TINY_SKILLS), root / "data", root / "whole", progress=False)
    return root, load_skill_model(root / "whole" / "skills.pt")[0]


@pytest.mark.parametrize(
    "target, when, where, step, rerun",
    [
        (
            "torch:save",
            2,
            "after",
            20,
            ["--resume"],
        ),  # inside the step-40 checkpoint's write: its .tmp whole, not renamed
        (
            "reskill_rl.training.skills:validate",
            1,
            "before",
            20,
            ["--resume"],
        ),  # between batches, after the step-20 checkpoint
        (
            "torch:save",
            1,
            "after",
            None,
            [],
        ),  # inside the first checkpoint's write: nothing to continue, the same command starts over
    ],
)
def test_train_skills_killed_resumes_to_the_model_of_an_uninterrupted_run(
    skills_run, tmp_path, target, when, where, step, rerun
):
    root, whole = skills_run
    out = tmp_path / "run"
    argv = ["train-skills", "--data", root / "data", "--config", root / "tiny.yaml", "--out", out]
    killed(target, when, where, argv)
    if step is None:
        assert not (out / "checkpoint.pt").exists()
    else:
        assert torch.load(out / "checkpoint.pt", weights_only=True)["step"] == step
    err = reskill([*argv, *rerun])
    assert step is not None or "starting from the beginning" in err
    assert not leftovers(out)
    resumed, extra = load_skill_model(out / "skills.pt")
    assert extra["steps"] == 60
    for (name, a), (_, b) in zip(whole.state_dict().items(), resumed.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, msg=f"{name} differs after the resume")
    assert [line.split(",")[0] for line in (out / "metrics.csv").read_text().splitlines()[1:]] == ["30", "60"]


# -- train ----------------------------------------------------------------------------------------
TINY_RESKILL = (
    "num_envs: 2\nskills_per_batch: 20\neval_every: 200\neval_episodes: 2\nfinal_eval_episodes: 2\n"
    "checkpoint_every: 400\n"
    "env: {horizon: 50}\n"
)  # 200 env steps per batch, checkpoints at 400 and at the end


@pytest.mark.parametrize(
    "target, when, where, checkpoint",
    [
        ("reskill_rl.recipes.reskill:ppo_update", 5, "before", True),  # between batches 2 and 3 (two updates each)
        ("reskill_rl.training.checkpoints:save_checkpoint", 1, "after", True),  # right after the step-400 checkpoint
        (
            "reskill_rl.training.checkpoints:save_checkpoint",
            2,
            "before",
            True,
        ),  # at the last checkpoint, all of step 600 logged
        ("reskill_rl.recipes.reskill:ppo_update", 1, "before", False),  # before any checkpoint (the dead end)
    ],
)
def test_train_killed_resumes_from_its_last_checkpoint(tmp_path, target, when, where, checkpoint):
    (tmp_path / "tiny.yaml").write_text(TINY_RESKILL)
    out = tmp_path / "run"
    argv = [
        "train",
        "--task",
        "slippery_push",
        "--env-steps",
        "600",
        "--workers",
        "1",
        "--config",
        tmp_path / "tiny.yaml",
        "--out",
        out,
    ]
    killed(target, when, where, argv)
    before = read_checkpoint(out)["progress"] if checkpoint else None
    assert before is None or before["env_steps"] == 400
    err = reskill(["train", "--resume", out])
    assert checkpoint or "starting from the beginning" in err
    assert not leftovers(out)
    progress = read_checkpoint(out)["progress"]
    assert progress["env_steps"] == 600 and progress["updates"] == 3
    assert [row["env_steps"] for row in progress["evaluations"]] == [0, 200, 400, 600]
    if before is not None:  # continued from the checkpoint: its history is kept as it was
        assert progress["evaluations"][:3] == before["evaluations"]
    assert [int(line.split(",")[0]) for line in (out / "metrics.csv").read_text().splitlines()[1:]] == [
        0,
        200,
        400,
        600,
    ]
    for key, (steps, _) in read_scalars(out).items():  # each step once
        assert list(steps) == sorted(set(steps)), key


def test_torchrls_failed_close_of_a_worker_still_reads_as_a_dead_worker():
    """TorchRL's dead-worker check closes the surviving workers 0.1 s after terminating them; on a
    loaded machine ``Process.close`` then raises a ValueError, which is renamed; others pass."""
    from reskill_rl.training.collectors import local_worker_failures

    def batches(error):
        yield 1
        raise error

    with pytest.raises(RuntimeError, match="At least one process failed: a collector worker died"):
        list(
            local_worker_failures(
                batches(
                    ValueError(
                        "Cannot close a process while it is still running. You should first call join() or terminate()."
                    )
                )
            )
        )
    with pytest.raises(ValueError, match="bad shape"):
        list(local_worker_failures(batches(ValueError("bad shape"))))
    assert list(local_worker_failures(iter([1, 2]))) == [1, 2]


def test_a_failing_shutdown_does_not_hide_the_error_that_ended_the_loop():
    from reskill_rl.training.collectors import shut_down

    class Collector:
        def shutdown(self):
            raise ValueError("Cannot close a process while it is still running")

    with pytest.raises(RuntimeError, match="worker 0 died"), pytest.warns(RuntimeWarning, match="shutdown failed too"):
        try:
            raise RuntimeError("worker 0 died")
        finally:
            shut_down(Collector())
    with pytest.raises(ValueError, match="still running"):  # with no error on its way, the shutdown's own is raised
        shut_down(Collector())
    shut_down(None)


def test_a_killed_training_worker_ends_the_run_with_a_clear_error(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY_RESKILL.replace("skills_per_batch: 20", "skills_per_batch: 40"))
    log = tmp_path / "stderr.txt"
    argv = [
        "train",
        "--task",
        "slippery_push",
        "--env-steps",
        "100000",
        "--workers",
        "2",
        "--config",
        tmp_path / "tiny.yaml",
        "--out",
        tmp_path / "run",
    ]
    with log.open("w") as stderr:
        proc = subprocess.Popen([sys.executable, "-m", "reskill_rl.cli", *map(str, argv)], env=ENV, stderr=stderr)
    try:
        while not has_checkpoint(tmp_path / "run") and proc.poll() is None:
            time.sleep(0.1)  # the first checkpoint (400 env steps): both workers run
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        workers = [pid for pid in children if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
        os.kill(int(workers[0]), signal.SIGKILL)
        proc.wait(timeout=200)  # TorchRL notices a dead worker at its next batch or weight sync
    finally:
        proc.kill()
    err = log.read_text()
    assert proc.returncode == 1 and "reskill train: error: RuntimeError: At least one process failed" in err, err[
        -2000:
    ]
