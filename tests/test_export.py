"""``reskill export`` and :mod:`reskill_rl.deploy`: the exported program acts as the in-process
policy does (1,000 recorded states of each headline run and of a fresh tiny run, and of the
ablations), its evaluation succeeds as the run folder's on the same seeded episodes, it runs in a
process that imports nothing of the training stack, and bad inputs are refused in one line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.agent.networks import GaussianHead
from reskill_rl.cli import main
from reskill_rl.deploy import Controller, evaluate, load_policy
from reskill_rl.modules import load_skill_model
from reskill_rl.shipped import resolve_skills
from reskill_rl.training.export import export_run, policy_module, task_env, to_program
from reskill_rl.training.reskill import Agent, evaluator, load_agent, make_skill_env
from reskill_rl.training.reskill_config import ReSkillConfig

ROOT = Path(__file__).resolve().parents[1]
HEADLINE = [
    "slippery_push/block/seed0",
    "table_cleanup/block/seed0",
    "pyramid_stack/block/seed0",
    "complex_hook/hook/seed0",
]
"""The committed runs of ``benchmarks/results`` (one per Figure 5 task), read-only."""
TINY = {
    "env": {"horizon": 50},
    "num_envs": 2,
    "eval_every": 200,
    "eval_episodes": 2,
    "final_eval_episodes": 2,
    "checkpoint_every": 200,
    "skills_per_batch": 20,
    "gate_center": 100,  # w = 0.51 at its 200 env steps: the residual moves the actions
}
STATES = 1_000
ATOL = 1e-5


def headline(run: str):
    folder = ROOT / "benchmarks" / "results" / run
    marks = pytest.mark.skipif(not folder.is_dir(), reason=f"{folder} absent (benchmarks/results not checked out)")
    return pytest.param(folder, id=run.split("/")[0], marks=marks)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A fresh ReSkill run folder on Slippery Push, 200 env steps (about 10 s)."""
    root = tmp_path_factory.mktemp("tiny")
    (root / "tiny.yaml").write_text(json.dumps(TINY))
    out = root / "run"
    argv = ["train", "--task", "slippery_push", "--out", str(out), "--config", str(root / "tiny.yaml")]
    assert main([*argv, "--env-steps", "200", "--workers", "1"]) == 0
    return out


@pytest.fixture(scope="module", params=["tiny", *(headline(run) for run in HEADLINE)])
def exported(request, tiny_run, tmp_path_factory):
    """``(run folder, its program's path)``: the tiny run and each headline run, exported."""
    run_dir = tiny_run if request.param == "tiny" else request.param
    path, _ = export_run(run_dir, tmp_path_factory.mktemp("program") / "policy.pt2")
    return run_dir, path


@torch.no_grad()
def recorded_steps(agent: Agent, skill_model, config, seed: int, states: int = STATES) -> dict[str, torch.Tensor]:
    """At least ``states`` inner steps of the in-process policy's deterministic rollout (4 sub-envs
    of the run's skill env, seeded ``seed``), flattened: ``state``, ``step_in_skill``, ``z``, ``action``,
    and ``first`` (sub-env 0's first two skills in order, ``[2 H]``, for the clock)."""
    env = make_skill_env(config, skill_model, agent.residual, seed, num_envs=4)
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = env.rollout(-(-states // (4 * env.horizon)) + 1, agent.policy, break_when_any_done=False)
    finally:
        env.close()
    inner = rollout.get(("next", keys.INNER))  # [N, T, H]
    valid = inner.get(keys.VALID).squeeze(-1)
    step = torch.arange(inner.shape[-1]).expand(valid.shape)
    picked = {name: inner.get(key)[valid] for name, key in (("state", keys.STATE), ("z", keys.SKILL_Z))}
    picked["action"] = inner.get(keys.ACTION)[valid]
    picked["step_in_skill"] = step[valid]
    picked["first"] = inner[0, :2].reshape(-1)
    assert len(picked["state"]) >= states and bool(picked["first"].get(keys.VALID).all())
    return picked


def assert_acts_as_recorded(act, steps: dict[str, torch.Tensor]) -> None:
    """``act`` (the program's) on every recorded state at once gives the recorded actions, and at a
    skill's first step the recorded ``z`` (its ``z`` input there is garbage: it must not be read)."""
    fresh = (steps["step_in_skill"] == 0).unsqueeze(-1)
    z_in = torch.where(fresh, torch.full_like(steps["z"], 1e3), steps["z"])
    with torch.inference_mode():
        action, z = act(steps["state"], steps["step_in_skill"], z_in)
    torch.testing.assert_close(action, steps["action"], atol=ATOL, rtol=0)
    torch.testing.assert_close(z, steps["z"], atol=ATOL, rtol=0)


def test_the_program_acts_as_the_in_process_policy(exported):
    run_dir, path = exported
    agent, skill_model, config, _ = load_agent(run_dir)
    policy = load_policy(path)
    steps = recorded_steps(agent, skill_model, config, seed=31)
    assert_acts_as_recorded(policy.act, steps)

    controller = Controller(policy)  # batch 1, the clock kept by the runner: sub-env 0's first two skills
    first = steps["first"]
    for t in range(len(first)):
        action = controller.act(first.get(keys.STATE)[t : t + 1])
        torch.testing.assert_close(action[0], first.get(keys.ACTION)[t], atol=ATOL, rtol=0)
        torch.testing.assert_close(controller.z[0], first.get(keys.SKILL_Z)[t], atol=ATOL, rtol=0)
    assert policy.metadata["residual_weight"] == agent.residual.gate.weight()


@pytest.fixture(scope="module")
def block_skills():
    return load_skill_model(resolve_skills("block", "reskill/SlipperyPush-v0"))[0]


@pytest.mark.parametrize(
    "switches", [{"prior": False}, {"residual": False}], ids=["reskill_no_prior", "reskill_no_residual"]
)
def test_the_ablations_export_as_they_act(switches, block_skills):
    """The ablations' programs: no flow (``z = g``), no residual network (``w = 0``). Untrained
    agents, the residual (where there is one) fully on."""
    torch.manual_seed(0)
    config = ReSkillConfig.for_task("slippery_push", skills="block", env={"horizon": 50}, **switches)
    agent = Agent(block_skills, config)
    agent.residual.gate.set_env_steps(10**9)
    module = policy_module(agent, block_skills, config)
    assert (module.prior is None) == (not config.prior) and (module.residual is None) == (not config.residual)
    sizes = (block_skills.state_dim, block_skills.z_dim, block_skills.action_dim)
    program = to_program(module, sizes, stochastic=False).module()
    assert_acts_as_recorded(program, recorded_steps(agent, block_skills, config, seed=5, states=200))


def test_the_stochastic_program_is_the_sampling_policy(tiny_run, tmp_path):
    """With noise given, the high level's ``g = loc + scale * g_noise`` and the residual's ``delta =
    loc + scale * residual_noise`` as the agent's own modules compute them; zero noise is the
    deterministic program; the runner samples only from a stochastic program."""
    agent, skill_model, config, _ = load_agent(tiny_run)
    path, record = export_run(tiny_run, tmp_path / "sampling.pt2", stochastic=True)
    policy, deterministic = load_policy(path), load_policy(export_run(tiny_run, tmp_path / "mode.pt2")[0])
    assert policy.stochastic and record["signature"].count("noise") == 2
    generator = torch.Generator().manual_seed(3)
    state = torch.randn(6, skill_model.state_dim, generator=generator) * 0.1 + skill_model.normalizer.loc
    step = torch.tensor([0, 0, 0, 1, 5, 9])
    z = torch.randn(6, skill_model.z_dim, generator=generator)
    g_noise, residual_noise = torch.randn(6, skill_model.z_dim), torch.randn(6, skill_model.action_dim)
    with torch.no_grad():
        (head,) = [module for module in agent.hl_actor.modules() if isinstance(module, GaussianHead)]
        loc, scale = head(state)
        fresh = (step == 0).unsqueeze(-1)
        expected_z = torch.where(fresh, skill_model.prior.inverse(loc + scale * g_noise, state), z)
        decoded = skill_model.decoder(expected_z, state)
        weight = agent.residual.gate.weight()
        delta, _ = agent.residual.sample(state, expected_z, decoded, noise=residual_noise)
        expected = (decoded + weight * delta).clip(-1, 1)
        action, new_z = policy.act(state, step, z, g_noise, residual_noise)
        torch.testing.assert_close(new_z, expected_z, atol=ATOL, rtol=0)
        torch.testing.assert_close(action, expected, atol=ATOL, rtol=0)
        zeros = policy.act(state, step, z, torch.zeros_like(g_noise), torch.zeros_like(residual_noise))
        for got, want in zip(zeros, deterministic.act(state, step, z), strict=True):
            torch.testing.assert_close(got, want, atol=ATOL, rtol=0)
    with pytest.raises(ValueError, match="deterministic program"):
        Controller(deterministic, sample=True)
    with pytest.raises(ValueError, match="takes g_noise and residual_noise"):
        policy.act(state, step, z)


def test_the_runner_correlates_the_residual_noise_over_a_skill(tiny_run, tmp_path):
    """``residual_noise_correlation`` beta: ``eps_t = beta eps_{t-1} + sqrt(1 - beta^2) xi_t`` within
    a skill, a fresh ``xi`` where one starts (the draws of one generator: ``g_noise`` then ``xi``)."""
    policy = load_policy(export_run(tiny_run, tmp_path / "sampling.pt2", stochastic=True)[0])
    policy.metadata["residual_noise_correlation"] = 0.6
    controller = Controller(policy, batch=2, sample=True, generator=torch.Generator().manual_seed(9))
    replay = torch.Generator().manual_seed(9)
    state = torch.zeros(2, policy.state_dim) + 0.5
    previous = None
    for t in range(policy.skill_length + 3):
        controller.act(state)
        torch.randn(2, policy.z_dim, generator=replay)
        fresh = torch.randn(2, policy.action_dim, generator=replay)
        previous = fresh if t % policy.skill_length == 0 else 0.6 * previous + 0.8 * fresh
        torch.testing.assert_close(controller._residual_noise, previous)


def test_the_exported_evaluation_succeeds_as_the_run_folders(exported, tiny_run):
    """The same seeded episodes (the run folder's evaluation, batched over its ``num_envs`` sub-envs,
    against the runner's one env): the same successes. The two compute each action to float32 rounding
    (about 1e-6 apart), which contacts can amplify over an episode, so a rewarded step may come one
    step sooner or later: the mean returns agree within one reward unit."""
    run_dir, path = exported
    agent, _, config, _ = load_agent(run_dir)
    episodes, seed = (4, 2_000_003) if run_dir == tiny_run else (3, 17)
    expected = evaluator(config, agent.state_dict())(episodes, seed, ExplorationType.DETERMINISTIC)
    policy = load_policy(path)
    task = task_env(config.task, dict(config.env))
    try:
        result = evaluate(policy, task, episodes, seed)
    finally:
        task.close()
    assert round(result["success_rate"] * episodes) == round(expected["success_rate"] * episodes)  # float32 there
    assert result["episode_return"] == pytest.approx(expected["episode_return"], abs=1.0)


def test_the_commands_export_and_evaluate_the_program(tiny_run, tmp_path, capsys):
    program = tmp_path / "out" / "policy.pt2"
    assert main(["export", str(tiny_run), "--out", str(program)]) == 0
    assert str(program) in capsys.readouterr().out and program.is_file()
    found = {}
    for name, argv in (("run", [str(tiny_run)]), ("program", ["--policy", str(program), "--task", "slippery_push"])):
        assert main(["evaluate", *argv, "--episodes", "3", "--seed", "41"]) == 0
        found[name] = re.search(r"success (\S+), return \S+ over 3 episodes", capsys.readouterr().out).group(1)
    assert found["program"] == found["run"]


def test_the_program_runs_without_the_training_stack(tiny_run, tmp_path):
    """A fresh interpreter loads the program and steps it on a gymnasium env of its own: of
    ``reskill_rl`` it imports only ``reskill_rl.deploy`` and what ``import reskill_rl`` brings
    (the task ids' registration, gymnasium only); no TorchRL, TensorDict or MuJoCo."""
    path, _ = export_run(tiny_run, tmp_path / "policy.pt2")
    script = textwrap.dedent(
        """
        import json, sys
        import gymnasium as gym
        import numpy as np
        from reskill_rl.deploy import Controller, flat_state, load_policy

        class Toy(gym.Env):
            def __init__(self, state_dim):
                box = lambda n: gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
                self.observation_space = gym.spaces.Dict({"observation": box(state_dim - 3), "desired_goal": box(3)})
                self.action_space = box(4)

            def reset(self, seed=None, options=None):
                super().reset(seed=seed)
                return self.observation_space.sample(), {}

            def step(self, action):
                assert action.shape == (4,) and np.all(np.abs(action) <= 1)
                return self.observation_space.sample(), 0.0, False, False, {}

        policy = load_policy(sys.argv[1])
        env, controller = Toy(policy.state_dim), Controller(policy)
        obs, _ = env.reset(seed=0)
        for _ in range(2 * policy.skill_length + 1):
            obs, *_ = env.step(controller.act(flat_state(obs)[None])[0].numpy())
        print(json.dumps(sorted(name for name in sys.modules if name.split(".")[0] in PACKAGES)))
        """
    ).replace("PACKAGES", repr(("reskill_rl", "torchrl", "tensordict", "mujoco", "torch")))

    def imported(code: str, *args: str) -> set[str]:
        done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
        return set(json.loads(done.stdout.strip().splitlines()[-1]))

    package = imported("import json, sys, reskill_rl; print(json.dumps(sorted(sys.modules)))")
    assert "torch" not in package  # the package's __init__ stays light
    loaded = imported(script, str(path))
    outside = {name for name in loaded if name.startswith("reskill_rl") and not name.startswith("reskill_rl.deploy")}
    assert outside <= package, sorted(outside - package)
    assert not {name.split(".")[0] for name in loaded} & {"torchrl", "tensordict", "mujoco"}


def refusal(capfd, argv: list[str]) -> str:
    """The one line of stderr ``reskill ARGV`` refuses with (exit status 2: bad input)."""
    assert main(argv) == 2
    err = capfd.readouterr().err.strip()
    assert "\n" not in err, err
    assert err.startswith(f"reskill {argv[0]}: error: "), err
    return err


def test_bad_inputs_are_refused_in_one_line_naming_them(tiny_run, tmp_path, capfd):
    nowhere = tmp_path / "nowhere"
    assert str(nowhere) in refusal(capfd, ["export", str(nowhere), "--out", str(tmp_path / "p.pt2")])
    other = tmp_path / "ppo_run"
    other.mkdir()
    (other / "config.json").write_text(json.dumps({"algo": "ppo", "task": "slippery_push"}))
    assert "is a ppo run" in refusal(capfd, ["export", str(other), "--out", str(tmp_path / "p.pt2")])
    assert "is a folder" in refusal(capfd, ["export", str(tiny_run), "--out", str(tmp_path)])

    missing = tmp_path / "missing.pt2"
    assert str(missing) in refusal(capfd, ["evaluate", "--policy", str(missing)])
    garbage = tmp_path / "garbage.pt2"
    garbage.write_bytes(bytes(range(256)) * 8)
    assert f"{garbage} is not a torch.export program" in refusal(capfd, ["evaluate", "--policy", str(garbage)])
    bare = tmp_path / "bare.pt2"
    torch.export.save(torch.export.export(torch.nn.Linear(2, 2), (torch.zeros(1, 2),)), bare)
    assert "without reskill_rl's record" in refusal(capfd, ["evaluate", "--policy", str(bare)])

    program = tmp_path / "policy.pt2"
    assert main(["export", str(tiny_run), "--out", str(program)]) == 0
    capfd.readouterr()
    sizes = refusal(capfd, ["evaluate", "--policy", str(program), "--task", "complex_hook", "--episodes", "1"])
    assert "states of size 22" in sizes and "states of size 43" in sizes and str(program) in sizes
    assert "export it with --stochastic" in refusal(capfd, ["evaluate", "--policy", str(program), "--sample"])
    assert "one thing to evaluate" in refusal(capfd, ["evaluate"])
    assert "one thing to evaluate" in refusal(capfd, ["evaluate", str(tiny_run), "--policy", str(program)])
    assert "--task goes with --policy" in refusal(capfd, ["evaluate", str(tiny_run), "--task", "slippery_push"])
