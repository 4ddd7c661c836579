"""Bad inputs (the catalogue of docs/reliability.md), simulator blow-ups, no dead ends, atomic writes.

Each bad input ends in an error that says what and where: a ``ValueError`` (or the named type)
from the library, and from the CLI one line on stderr with a nonzero exit and nothing written.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from reskill_rl import keys
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.cli import main
from reskill_rl.data import CollectConfig, SkillDataset, collect
from reskill_rl.data.format import MANIFEST, shard_dir
from reskill_rl.envs import make_env
from reskill_rl.files import save_torch_atomic
from reskill_rl.modules import SkillCheckpointError, load_skill_model
from reskill_rl.shipped import SKILLS_DIR, load_shipped_skills
from reskill_rl.training.checkpoints import has_checkpoint, read_checkpoint

BLOCK, HOOK, PUSH = "reskill/FetchBlockSkills-v0", "reskill/FetchHookSkills-v0", "reskill/SlipperyPush-v0"
TINY_RESKILL = (
    "num_envs: 2\nskills_per_batch: 20\neval_every: 200\neval_episodes: 2\nfinal_eval_episodes: 2\n"
    "checkpoint_every: 200\nenv: {horizon: 50}\n"
)


@pytest.fixture(scope="module")
def block_skills():
    return load_shipped_skills("block")[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Bad checkpoints, bad yaml, a file, a tiny ReSkill overlay and two tiny datasets (block, hook), made once."""
    root = tmp_path_factory.mktemp("bad_inputs")
    good = (SKILLS_DIR / "block.pt").read_bytes()
    (root / "truncated.pt").write_bytes(good[: len(good) // 2])
    torch.save({"weights": torch.zeros(3)}, root / "foreign.pt")
    torch.save(torch.nn.Linear(2, 2), root / "pickled.pt")  # a whole module: needs unpickling code
    collect(CollectConfig(BLOCK, ("push",), episodes=4, shard_size=2, seed=1), root / "block", progress=False)
    collect(CollectConfig(HOOK, ("hook",), episodes=2, shard_size=2, seed=1), root / "hook", progress=False)
    (root / "a_file").write_text("not a folder")
    (root / "tiny.yaml").write_text(TINY_RESKILL)
    (root / "unknown_key.yaml").write_text("learning_rate: 0.1\n")
    (root / "unknown_override.yaml").write_text("env: {fricton: 0.1}\n")
    (root / "unknown_kind.yaml").write_text("kind: magic\n")
    return root


def run_cli(argv, capsys) -> tuple[int, str]:
    """The exit code and stderr of a command, after checking that stderr holds no traceback and,
    if the command failed, that its error is one line, the last one (after any progress bar)."""
    code = main([str(arg) for arg in argv])
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    if code:
        errors = [line for line in err.splitlines() if ": error: " in line]
        assert len(errors) == 1 and err.endswith(errors[0]), err
    return code, err


# -- actions into a task env and into the skill env ------------------------------------------------
@pytest.mark.parametrize(
    "action, words",
    [
        (np.zeros(3), "shape \\(4,\\)"),
        (np.array(["0", "0", "0", "1"]), "of numbers"),
        (np.array([np.nan, 0.0, 0.0, 0.0]), "non-finite"),
        (np.array([np.inf, 0.0, 0.0, 0.0]), "non-finite"),
    ],
)
def test_a_bad_action_into_a_task_env_is_refused(action, words):
    env = gym.make(PUSH)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=words):
        env.step(action)
    torchrl_env = make_env(PUSH, seed=0)
    td = torchrl_env.reset()
    if action.dtype.kind == "f":  # TorchRL carries numbers only
        td["action"] = torch.as_tensor(action, dtype=torch.float32)
        with pytest.raises(ValueError, match=words):
            torchrl_env.step(td)


@pytest.mark.parametrize(
    "g, words",
    [
        (torch.zeros(2, 3), "shape"),
        (torch.zeros(2, 4, dtype=torch.int64), "float dtype"),
        (torch.tensor([[0.0, 0.0, 0.0, float("nan")], [0.0] * 4]), "non-finite.*\\[0\\]"),
        (torch.full((2, 4), float("inf")), "non-finite"),
    ],
)
def test_a_bad_skill_action_into_the_skill_env_is_refused(block_skills, g, words):
    env = SkillEnv(PUSH, block_skills, num_envs=2, seed=0)
    td = env.reset()
    td[keys.HL_ACTION] = g
    with pytest.raises(ValueError, match=words):
        env.step(td)


# -- skill models and checkpoints --------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, error, words",
    [
        ("truncated.pt", SkillCheckpointError, "truncated or not a torch file"),
        ("foreign.pt", SkillCheckpointError, "not a skill checkpoint"),
        ("pickled.pt", SkillCheckpointError, "pickled Python objects \\(torch.nn.modules.linear.Linear\\)"),
        ("missing.pt", FileNotFoundError, "missing.pt"),
    ],
)
def test_a_bad_skill_checkpoint_is_named_in_one_line(files, name, error, words):
    with pytest.raises(error, match=words) as raised:
        load_skill_model(files / name)
    assert "\n" not in str(raised.value)


def test_a_behaviour_prior_is_not_taken_for_a_skill_model():
    with pytest.raises(SkillCheckpointError, match="behaviour_prior model, not a skill model"):
        load_skill_model(SKILLS_DIR / "behaviour_block.pt")


@pytest.mark.parametrize(
    "skills, words",
    [
        ("hook", "serves the hook tasks"),  # the shipped model of the other family
        (SKILLS_DIR / "hook.pt", "states of size 43.*gives states of size 22"),  # a path: another state size
        ("{files}/truncated.pt", "truncated or not a torch file"),
        ("{files}/pickled.pt", "pickled Python objects"),
        ("{files}/missing.pt", "no skill model checkpoint at"),
    ],
)
def test_train_refuses_bad_skills_before_writing_anything(files, tmp_path, capsys, skills, words):
    out = tmp_path / "run"
    code, err = run_cli(
        ["train", "--task", "slippery_push", "--skills", str(skills).format(files=files), "--out", out], capsys
    )
    assert code == 2 and "reskill train: error: " in err and re.search(words, err), err
    assert not out.exists()  # checked before anything is written: the corrected command runs


# -- datasets ---------------------------------------------------------------------------------------
def _damaged(files, tmp_path, how: str):
    data = tmp_path / how
    shutil.copytree(files / "block", data)
    manifest = json.loads((data / MANIFEST).read_text())
    if how == "corrupt_shard":
        next(shard_dir(data, 1).rglob("*.memmap")).write_bytes(b"")
    elif how == "missing_shard":
        shutil.rmtree(shard_dir(data, 1))
    elif how == "foreign_shard":  # a hook shard in a block dataset: its own sizes check out
        shutil.rmtree(shard_dir(data, 1))
        shutil.copytree(shard_dir(files / "hook", 0), shard_dir(data, 1))
    elif how == "newer_manifest":
        (data / MANIFEST).write_text(json.dumps({**manifest, "format_version": manifest["format_version"] + 1}))
    return data


@pytest.mark.parametrize(
    "how, error, words",
    [
        ("corrupt_shard", ValueError, "shard_00001.*corrupt"),
        ("missing_shard", FileNotFoundError, "shard_00001.*missing"),
        ("foreign_shard", ValueError, "shard_00001 holds 43-d states"),
        ("newer_manifest", ValueError, "newer than the version 1"),
    ],
)
def test_a_damaged_dataset_is_named(files, tmp_path, how, error, words):
    with pytest.raises(error, match=words):
        SkillDataset(_damaged(files, tmp_path, how))


# -- the command line: unknown names, budgets, folders ---------------------------------------------
@pytest.mark.parametrize(
    "argv, words",
    [
        (["train", "--task", "slippery_push", "--env-steps", "0"], "env_steps must be integers >= 1"),
        (["train", "--task", "slippery_push", "--env-steps", "-5"], "env_steps must be integers >= 1"),
        (
            ["train", "--task", "slippery_push", "--config", "{files}/unknown_key.yaml"],
            "unknown settings \\['learning_rate'\\]",
        ),
        (
            ["train", "--task", "slippery_push", "--config", "{files}/unknown_override.yaml"],
            "unexpected keyword argument 'fricton'; it accepts: .*friction",
        ),
        (["train", "--task", "slippery_push", "--config", "{files}/missing.yaml"], "cannot read the config"),
        (["train", "--resume", "{files}/nowhere"], "nothing to resume.*`reskill train --task TASK --out"),
        (["train-skills", "--data", "{files}/block", "--steps", "0"], "integers >= 1"),
        (
            ["train-skills", "--data", "{files}/block", "--config", "{files}/unknown_kind.yaml"],
            "unknown training kind 'magic'",
        ),
        (
            ["train-skills", "--data", "{files}/block", "--config", "{files}/unknown_key.yaml"],
            "unknown skill-training settings",
        ),
        (["train-skills", "--data", "{files}/nowhere"], "no dataset.*`reskill collect"),
        (["collect", "--env", "reskill/Nowhere-v0", "--controllers", "push"], "unknown env id"),
        (["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "0"], "episodes must be an integer >= 1"),
        (
            ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "2", "--workers", "0"],
            "workers must be an integer >= 1",
        ),
        (["evaluate", "{files}/nowhere"], "no ReSkill checkpoint in"),
    ],
)
def test_bad_arguments_end_in_one_line_and_write_nothing(files, tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    argv = [arg.format(files=files) for arg in argv]
    if argv[0] != "evaluate" and "--resume" not in argv:
        argv += ["--out", str(out)]
    code, err = run_cli(argv, capsys)
    assert code == 2 and re.search(words, err), err
    assert not out.exists()


@pytest.mark.parametrize(
    "error, code, line",
    [
        (
            SkillCheckpointError("PATH is not\n a skill checkpoint"),
            2,
            "reskill envs: error: PATH is not a skill checkpoint",
        ),
        (
            ZeroDivisionError("division by zero"),
            1,
            "reskill envs: error: ZeroDivisionError: division by zero (RESKILL_TRACEBACK=1 shows the traceback)",
        ),
        (KeyboardInterrupt(), 130, "reskill envs: interrupted"),
    ],
)
def test_every_error_of_a_command_is_one_line(monkeypatch, capsys, error, code, line):
    from reskill_rl.cli import envs

    def fail(args):
        raise error

    monkeypatch.setattr(envs, "run", fail)
    assert main(["envs"]) == code and capsys.readouterr().err == line + "\n"
    monkeypatch.setenv("RESKILL_TRACEBACK", "1")
    if code != 130:
        with pytest.raises(type(error)):
            main(["envs"])


def test_an_unknown_task_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as raised:
        main(["train", "--task", "fly", "--out", "x"])
    assert raised.value.code == 2 and "invalid choice: 'fly'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "command",
    [
        ["train", "--task", "slippery_push"],
        ["train-skills", "--data", "{files}/block"],
        ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "2", "--workers", "1"],
    ],
)
def test_an_out_that_is_a_file_is_refused(files, capsys, command):
    code, err = run_cli([*[arg.format(files=files) for arg in command], "--out", files / "a_file"], capsys)
    assert code == 2 and "is a file, not a" in err, err
    assert (files / "a_file").read_text() == "not a folder"


# -- a full disk while writing ----------------------------------------------------------------------
def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_while_writing_a_checkpoint_leaves_the_old_one(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    save_torch_atomic(path, {"step": 1})

    def half_then_full(payload, file):
        with open(file, "wb") as half:
            half.write(b"half")
        _no_space()

    monkeypatch.setattr(torch, "save", half_then_full)
    with pytest.raises(OSError, match=f"cannot write {path}: No space left on device"):
        save_torch_atomic(path, {"step": 2})
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    assert torch.load(path, weights_only=True) == {"step": 1}


def test_a_full_disk_while_collecting_ends_in_one_line_and_no_half_shard(tmp_path, capsys, monkeypatch):
    from tensordict import TensorDict

    monkeypatch.setattr(TensorDict, "memmap", _no_space)
    out = tmp_path / "data"
    code, err = run_cli(
        ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "2", "--workers", "1", "--out", out], capsys
    )
    assert code == 1 and "reskill collect: error: OSError: [Errno 28] cannot write the shard" in err, err
    assert "shard_00000: No space left on device" in err
    assert not list((out / "shards").iterdir())  # no half-written shard


# -- simulator blow-ups ----------------------------------------------------------------------------
def _shove(env, speed: float) -> None:
    """Give the block a velocity of ``speed`` (m/s) along x."""
    sim = env.unwrapped
    joint = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_JOINT, "object0:joint")
    sim.data.qvel[sim.model.jnt_dofadr[joint]] = speed


@pytest.mark.parametrize("speed", [1e5, 1e12, float("nan")])  # huge; beyond MuJoCo's 1e10 (its warning); NaN
def test_a_simulator_blow_up_truncates_the_episode_and_keeps_the_last_sane_state(speed):
    env = gym.make(PUSH)
    obs, info = env.reset(seed=0)
    assert info[keys.UNSTABLE] is False
    _shove(env, speed)
    after, reward, terminated, truncated, info = env.step(np.zeros(4))
    assert truncated and info[keys.UNSTABLE] and not info[keys.SUCCESS] and reward == 0.0
    np.testing.assert_array_equal(after["observation"], obs["observation"])
    obs, info = env.reset(seed=1)
    assert not env.step(np.zeros(4))[4][keys.UNSTABLE]  # a fresh episode is sane again


def test_a_blow_up_in_the_skill_env_is_flagged_and_never_a_nan(block_skills):
    env = SkillEnv(PUSH, block_skills, num_envs=2, seed=0)
    td = env.reset()
    _shove(env.envs[1], float("nan"))
    td[keys.HL_ACTION] = torch.zeros(2, 4)
    out = env.step(td)["next"]
    assert out[keys.UNSTABLE].flatten().tolist() == [False, True]
    assert out["truncated"].flatten().tolist() == [False, True] and out[keys.SKILL_LEN].flatten().tolist() == [
        10.0,
        1.0,
    ]
    for key, value in out.items(include_nested=True, leaves_only=True):
        assert torch.isfinite(value.float()).all(), key


def test_blown_up_episodes_never_reach_a_dataset(tmp_path, monkeypatch):
    from reskill_rl.envs.fetch_base import FetchTaskEnv

    reset, step = FetchTaskEnv.reset, FetchTaskEnv.step
    steps = []  # per episode, the steps taken so far

    def counting_reset(self, *args, **kwargs):
        steps.append(0)
        return reset(self, *args, **kwargs)

    def shoving_step(self, action):  # the 2nd and 4th episodes blow up at their 12th step
        steps[-1] += 1
        if len(steps) % 2 == 0 and steps[-1] == 12:
            _shove(self, 1e12)
        return step(self, action)

    monkeypatch.setattr(FetchTaskEnv, "reset", counting_reset)
    monkeypatch.setattr(FetchTaskEnv, "step", shoving_step)
    manifest = collect(
        CollectConfig(BLOCK, ("push",), episodes=4, shard_size=4, seed=3), tmp_path / "data", progress=False
    )
    assert manifest["counts"]["unstable"] == 2 and manifest["counts"]["kept"] == 2
    data = SkillDataset(tmp_path / "data", val_fraction=0.4)
    assert torch.isfinite(data.steps["states"]).all()
    assert sorted(
        data.trajectories["episode"].tolist()
        + SkillDataset(tmp_path / "data", split="val", val_fraction=0.4).trajectories["episode"].tolist()
    ) == [0, 2]


# -- no dead ends: folders left by a run that stopped before its first checkpoint ---------------------
def test_a_run_folder_without_a_checkpoint_starts_from_the_beginning(files, tmp_path, capsys):
    """The issue's dead end: ``train --skills BROKEN.pt --out DIR`` failed at its start (here: a
    config.json and a stale metrics row left by an older version); the corrected command runs."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text("{}")
    (out / "metrics.csv").write_text("env_steps,success_rate\n0,0.5\n")
    (out / "checkpoint.pt.tmp").write_bytes(b"half")
    code, err = run_cli(
        ["train", "--task", "slippery_push", "--env-steps", "200", "--config", files / "tiny.yaml", "--out", out],
        capsys,
    )
    assert code == 0 and "holds no checkpoint yet" in err and "starting from the beginning" in err, err
    header, *lines = (out / "metrics.csv").read_text().splitlines()
    assert header.split(",")[-2:] == ["residual_weight", "wall_time_s"]  # the stale header went with its rows
    assert [line.split(",")[0] for line in lines] == ["0", "200"]
    assert not list(out.glob("*.tmp"))
    code, err = run_cli(["train", "--task", "slippery_push", "--config", files / "tiny.yaml", "--out", out], capsys)
    assert code == 2 and f"`reskill train --resume {out}`" in err  # now it holds a run: the refusal names the way on


# -- a run asked to stop checkpoints first -------------------------------------------------------------
def _rows(out):
    return [int(line.split(",")[0]) for line in (out / "metrics.csv").read_text().splitlines()[1:]]


def test_a_run_past_its_time_limit_checkpoints_stops_and_resumes_as_if_uninterrupted(tmp_path, capsys):
    """``--time-limit`` (0 s: at the first batch boundary) writes a checkpoint where none was due,
    exits 3 with the way on, writes no summary; the resumed run ends as an uninterrupted one does."""
    overlay = tmp_path / "rare_checkpoints.yaml"
    overlay.write_text(TINY_RESKILL.replace("checkpoint_every: 200", "checkpoint_every: 1000"))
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
        overlay,
        "--out",
        out,
    ]
    code = main([str(arg) for arg in [*argv, "--time-limit", "0"]])  # not an error: no ": error: " line
    err = capsys.readouterr().err
    assert code == 3 and "reskill train: slippery_push stopped at 200 of 600 env steps (time limit of 0 s)" in err, err
    assert f"reskill train --resume {out}" in err and not (out / "summary.json").exists()
    assert read_checkpoint(out)["progress"]["env_steps"] == 200 and _rows(out) == [
        0,
        200,
    ]
    code, err = run_cli(["train", "--resume", out, "--time-limit", "1h"], capsys)
    assert code == 0 and _rows(out) == [0, 200, 400, 600]
    assert json.loads((out / "summary.json").read_text())["env_steps"] == 600
    with pytest.raises(SystemExit) as raised:
        main([str(arg) for arg in [*argv[:-2], "--out", tmp_path / "other", "--time-limit", "soon"]])
    assert raised.value.code == 2 and "not a duration: 'soon'" in capsys.readouterr().err


def test_sigterm_stops_a_training_run_at_its_next_batch_with_a_checkpoint(tmp_path):
    """What a scheduler (or ``kill``) sends: the run checkpoints, says where it stopped, exits 3."""
    (tmp_path / "tiny.yaml").write_text(TINY_RESKILL)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "reskill_rl.cli",
            "train",
            "--task",
            "slippery_push",
            "--env-steps",
            "1000000",
            "--workers",
            "1",
            "--config",
            str(tmp_path / "tiny.yaml"),
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, OMP_NUM_THREADS="1"),
    )
    try:
        deadline = time.monotonic() + 120
        while not has_checkpoint(out) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 3 and "(SIGTERM), checkpoint written" in err, err
    steps = read_checkpoint(out)["progress"]["env_steps"]
    assert 200 <= steps < 1_000_000 and _rows(out)[-1] == steps and not (out / "summary.json").exists()


def test_a_dataset_folder_without_a_shard_is_collected_from_the_start(tmp_path, capsys):
    out = tmp_path / "data"
    (out / "shards" / ".tmp_shard_00000").mkdir(parents=True)
    (out / "manifest.json.tmp").write_text("{")
    argv = ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "2", "--workers", "1", "--out", out]
    code, err = run_cli(argv, capsys)
    assert code == 0 and "collecting from the start" in err, err
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["shard_00000"] and not list(out.glob("*.tmp"))
    code, err = run_cli(argv, capsys)
    assert code == 2 and "the same `reskill collect` command with --resume" in err


# -- determinism, and no semaphores left to leak ---------------------------------------------------
@pytest.fixture(scope="module")
def two_trainings(tmp_path_factory):
    """Two tiny ReSkill runs of one seeded config; the first counts the named semaphores that the
    replay buffers of PPO create (multiprocessing.Value locks, which a killed run leaks)."""
    import multiprocessing.synchronize as synchronize
    import traceback

    from reskill_rl.recipes.reskill import train as train_reskill
    from reskill_rl.training.reskill_config import ReSkillConfig

    config = ReSkillConfig.for_task(
        "slippery_push",
        env_steps=400,
        seed=3,
        num_envs=2,
        skills_per_batch=20,
        eval_every=200,
        eval_episodes=2,
        final_eval_episodes=2,
        checkpoint_every=200,
        env={"horizon": 50},
    )
    root = tmp_path_factory.mktemp("determinism")
    created = []
    init = synchronize.SemLock.__init__

    def counting_init(self, *args, **kwargs):
        created.append(traceback.format_stack())
        init(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(synchronize.SemLock, "__init__", counting_init)
        train_reskill(config, root / "a", progress_bar=False)
    train_reskill(config, root / "b", progress_bar=False)
    return root / "a", root / "b", created


def test_training_creates_no_semaphores_to_leak(two_trainings):
    *_, created = two_trainings
    assert not [stack for stack in created if "replay_buffers" in "".join(stack)]


def test_the_same_seed_gives_the_same_training_metrics(two_trainings):

    a, b, _ = two_trainings

    def without_time(path):
        rows = [line.split(",") for line in (path / "metrics.csv").read_text().splitlines()]
        keep = [i for i, name in enumerate(rows[0]) if name != "wall_time_s"]
        return [[row[i] for i in keep] for row in rows]

    assert without_time(a) == without_time(b) and len(without_time(a)) == 4  # the header, 0, 200, 400
    scalars = (a / "scalars.csv").read_text()
    assert len({line.split(",")[1] for line in scalars.splitlines()[1:]}) > 10  # keys
    assert scalars == (b / "scalars.csv").read_text()
    weights_a, weights_b = (read_checkpoint(run)["agent"] for run in (a, b))
    for key in weights_a:
        assert torch.equal(weights_a[key], weights_b[key]), key
