"""A new task is three things: its env class, its row in the task registry and its yaml.

The throwaway task here is Slippery Push under another name and a 30-step horizon, registered in
this process (``register_task``) with its ``recipes/configs/reskill/<name>.yaml`` written into a
copy of the configs folder. With no other file edited, ``reskill train --task`` accepts it and
trains on it, the configs, results order and shipped-skill resolution see it, and afterwards the
registry is as it was.
"""

import contextlib
import json
import shutil

import gymnasium as gym
import pytest

from reskill_rl.analysis.results import find_runs, task_order
from reskill_rl.cli import build_parser, main
from reskill_rl.envs import (
    TASKS,
    Task,
    env_class,
    figure5_task_names,
    make_env,
    register_task,
    task_named,
    task_names,
)
from reskill_rl.envs.tasks import SlipperyPushEnv
from reskill_rl.shipped import SKILLS_DIR, family_of, resolve_behaviour_prior, resolve_skills
from reskill_rl.training import config as recipe_config
from reskill_rl.training.reskill_config import ReSkillConfig

NAME, ENV_ID, HORIZON = "gentle_push", "reskill/GentlePush-v0", 30
TINY = (
    "env_steps: 200\nnum_envs: 2\nskills_per_batch: 20\neval_every: 200\neval_episodes: 2\nfinal_eval_episodes: 2\n"
    "checkpoint_every: 200\n"
)
"""The task's default settings: one batch of 200 env steps, one evaluation of two episodes."""


class GentlePushEnv(SlipperyPushEnv):
    """The throwaway task's env class: Slippery Push, defined outside ``reskill_rl.envs.tasks``."""


@contextlib.contextmanager
def throwaway_task(configs_dir, monkeypatch):
    """The task registered and its yaml in ``configs_dir`` (a copy of the shipped configs) while
    inside; the registry, gymnasium's ids and the configs folder restored on leaving."""
    shutil.copytree(recipe_config.CONFIGS_DIR, configs_dir)
    (configs_dir / "reskill" / f"{NAME}.yaml").write_text(TINY)
    before = dict(TASKS)
    with monkeypatch.context() as patch:
        patch.setattr(recipe_config, "CONFIGS_DIR", configs_dir)
        try:
            register_task(Task(NAME, ENV_ID, GentlePushEnv, HORIZON, "block", "block", figure5=True))
            yield
        finally:
            TASKS.clear()
            TASKS.update(before)
            gym.registry.pop(ENV_ID, None)


@pytest.fixture
def gentle_push(tmp_path, monkeypatch):
    with throwaway_task(tmp_path / "configs", monkeypatch):
        yield


def test_the_registry_and_gymnasium_see_the_new_task(gentle_push):
    assert task_named(NAME).env_id == ENV_ID and env_class(ENV_ID) is GentlePushEnv
    assert task_names()[-1] == NAME and figure5_task_names()[-1] == NAME
    assert gym.spec(ENV_ID).max_episode_steps == HORIZON
    rollout = make_env(ENV_ID, seed=0).rollout(HORIZON + 5)  # stops at the time limit
    assert rollout.shape == (HORIZON,)
    with pytest.raises(ValueError, match="already registered"):
        register_task(Task(NAME, "reskill/Other-v0", GentlePushEnv, HORIZON, "block", "block"))


def test_configs_results_order_and_shipped_skills_see_the_new_task(gentle_push):
    args = build_parser().parse_args(["train", "--task", NAME, "--out", "unused"])
    assert args.task == NAME
    config = ReSkillConfig.for_task(NAME)
    assert (config.env_id, config.episode_steps, config.env_steps, config.num_envs) == (ENV_ID, HORIZON, 200, 2)
    assert task_order(["aaa", NAME, "complex_hook", "slippery_push"]) == ["slippery_push", "complex_hook", NAME, "aaa"]
    assert family_of(ENV_ID) == "block"
    assert resolve_skills(None, ENV_ID) == SKILLS_DIR / "block.pt"
    assert resolve_behaviour_prior(None, ENV_ID) == SKILLS_DIR / "behaviour_block.pt"
    with pytest.raises(ValueError, match="serves the hook tasks"):
        resolve_skills("hook", ENV_ID)


def test_reskill_train_runs_the_new_task_and_results_file_it_in_order(gentle_push, tmp_path):
    out = tmp_path / "runs" / NAME / "reskill" / "seed0"
    assert main(["train", "--task", NAME, "--workers", "1", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["task"] == NAME
    assert json.loads((out / "summary.json").read_text())["env_steps"] == 200
    for other in ("aaa", "complex_hook"):  # a task the registry does not know, and a Figure 5 task
        (tmp_path / "runs" / other / "reskill" / "seed0").mkdir(parents=True)
        shutil.copy(out / "metrics.csv", tmp_path / "runs" / other / "reskill" / "seed0")
    assert list(find_runs(tmp_path / "runs")) == ["complex_hook", NAME, "aaa"]


def test_the_registry_is_restored_after_the_task(tmp_path, monkeypatch):
    names, ids, configs_dir = task_names(), list(TASKS), recipe_config.CONFIGS_DIR
    with throwaway_task(tmp_path / "configs", monkeypatch):
        assert NAME in task_names()
    assert (task_names(), list(TASKS), recipe_config.CONFIGS_DIR) == (names, ids, configs_dir)
    assert ENV_ID not in gym.registry
    with pytest.raises(ValueError, match=f"unknown task '{NAME}'"):
        ReSkillConfig.for_task(NAME)
