"""The baseline recipes (reskill train --algo): flat PPO and SAC, the ReSkill ablations."""

import json
import pickle
import shutil
from pathlib import Path

import pytest
import torch
from run_files import checkpoint_digest
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Bounded, Composite, LazyTensorStorage, TensorDictReplayBuffer, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type
from torchrl.modules import TanhNormal
from torchrl.objectives import SoftUpdate

from reskill_rl import keys
from reskill_rl.cli import main, recipes
from reskill_rl.recipes import behaviour_prior, ppo, sac, spirl
from reskill_rl.training import checkpoints
from reskill_rl.training.checkpoints import read_checkpoint
from reskill_rl.training.config import PPOConfig
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET
from reskill_rl.training.flat import flat_evaluator
from reskill_rl.training.ppo import make_loss, make_optimizer, ppo_update
from reskill_rl.training.run_logger import read_scalars

TINY = {
    "env": {"horizon": 20},
    "env_steps": 400,
    "num_envs": 2,
    "eval_every": 200,
    "eval_episodes": 2,
    "final_eval_episodes": 2,
    "checkpoint_every": 200,
}
TINY_ALGO = {
    "ppo": {"frames_per_batch": 200, "normalizer_steps": 40},
    "behaviour_prior": {"frames_per_batch": 200},
    "sac": {
        "num_envs": 1,
        "frames_per_batch": 20,
        "init_random_frames": 100,
        "update_after": 100,
        "batch_size": 32,
        "buffer_size": 1000,
        "hidden": [32, 32],
        "normalizer_steps": 40,
    },
    "spirl": {"frames_per_batch": 4, "update_after": 100, "batch_size": 16, "buffer_size": 1000, "hidden": [32, 32]},
    "hac": {
        "frames_per_batch": 20,
        "update_after": 100,
        "batch_size": 32,
        "buffer_size": 1000,
        "updates_per_batch": 5,
        "hidden": [32, 32],
        "normalizer_steps": 40,
    },
}


class PointReach(EnvBase):
    """A dense-reward sanity task: a point in the plane moves by ``0.1 * action`` toward a fixed goal,
    reward ``-|position - goal|`` per step, 20-step episodes from random starts. ``state`` is
    ``(position, goal)`` ``[4]``, ``action`` ``[2]`` in ``[-1, 1]``."""

    def __init__(self, num_envs: int = 4, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]))
        n = num_envs
        self.observation_spec = Composite({keys.STATE: Unbounded((n, 4))}, shape=(n,))
        self.action_spec = Bounded(-1.0, 1.0, (n, 2))
        self.reward_spec = Unbounded((n, 1))
        self.goal = torch.tensor([0.5, -0.5])
        self.rng = torch.Generator().manual_seed(seed)

    def _reset(self, tensordict=None):
        n = self.batch_size[0]
        self.pos = torch.rand(n, 2, generator=self.rng) * 2 - 1
        self.t = torch.zeros(n, dtype=torch.long)
        return TensorDict(
            {keys.STATE: self._state(), **self._flags(torch.zeros(n, 1, dtype=torch.bool))}, self.batch_size
        )

    def _step(self, tensordict):
        self.pos = (self.pos + 0.1 * tensordict["action"].clamp(-1, 1)).clamp(-1, 1)
        self.t += 1
        reward = -(self.pos - self.goal).norm(dim=-1, keepdim=True)
        truncated = (self.t >= 20).unsqueeze(-1)
        return TensorDict({keys.STATE: self._state(), "reward": reward, **self._flags(truncated)}, self.batch_size)

    def _state(self):
        return torch.cat([self.pos, self.goal.expand_as(self.pos)], -1)

    def _flags(self, truncated):
        return {"done": truncated.clone(), "terminated": torch.zeros_like(truncated), "truncated": truncated}

    def _set_seed(self, seed):
        self.rng.manual_seed(seed)


def overlay(tmp_path, algo):
    path = tmp_path / f"{algo}.yaml"
    path.write_text(json.dumps({**TINY, **TINY_ALGO[algo]}))  # json is yaml
    return str(path)


def buffer_folder(run):
    """The (first) replay buffer's folder in ``run``'s checkpoint (HAC has two)."""
    records = json.loads((run / "checkpoint" / "manifest.json").read_text())["components"]
    return run / "checkpoint" / min(r["path"] for name, r in records.items() if name.startswith("replay_buffer"))


def rows(run):
    return [int(line.split(",")[0]) for line in (run / "metrics.csv").read_text().splitlines()[1:]]


@pytest.mark.parametrize("algo", list(TINY_ALGO))
def test_a_baseline_runs_end_to_end_and_resumes(tmp_path, capsys, algo):
    run = tmp_path / "run"
    argv = ["train", "--algo", algo, "--task", "slippery_push", "--out", str(run), "--config", overlay(tmp_path, algo)]
    assert main(argv) == 0
    header = (run / "metrics.csv").read_text().splitlines()[0].split(",")
    assert header == ["env_steps", "success_rate", "episode_return", "wall_time_s"]
    assert rows(run) == [0, 200, 400]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["algo"] == algo and summary["env_steps"] == 400 and summary["updates"] > 0
    assert {"task", "final_success_rate", "best_success_rate", "wall_time_s", "seed"} <= set(summary)
    payload = read_checkpoint(run)
    # the checkpoint's policy, evaluated on seed 0's evaluation episodes, gives the run's last evaluation
    last = (run / "metrics.csv").read_text().splitlines()[-1].split(",")
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "2", "--seed", str(EVAL_SEED_OFFSET)]) == 0
    assert (
        f"{algo} at 400 env steps, deterministic policy: success {float(last[1]):.2f}, return {float(last[2]):.1f} "
        "over 2 episodes"
    ) in capsys.readouterr().out
    assert (
        main(["evaluate", str(run), "--episodes", "2", "--sample"]) == 0 and "sampled policy" in capsys.readouterr().out
    )
    assert (
        main(["evaluate", str(run), "--outcomes"]) == 2
        and f"read ReSkill runs; {run} is a {algo} run" in capsys.readouterr().err
    )
    assert main(argv) == 2 and "already holds" in capsys.readouterr().err
    assert main(["train", "--resume", str(run), "--env-steps", "600"]) == 0  # the algo comes from config.json
    assert rows(run) == [0, 200, 400, 600]
    resumed = read_checkpoint(run)
    assert resumed["progress"]["env_steps"] == 600 and resumed["progress"]["updates"] > payload["progress"]["updates"]
    # the weights went on from the checkpoint's: the fitted normaliser is the same, the actor has moved
    state = {k: v for k, v in resumed["agent"].items() if k.startswith("normalizer.")}
    for name, value in state.items():
        torch.testing.assert_close(value, payload["agent"][name])
    actor = [
        k for k in payload["agent"] if k.startswith(("actor.", "low.actor.", "high.actor.")) and "normalizer" not in k
    ]
    assert any(not torch.equal(payload["agent"][k], resumed["agent"][k]) for k in actor)


@pytest.mark.parametrize("exploration", [ExplorationType.DETERMINISTIC, ExplorationType.RANDOM])
def test_an_evaluator_runs_its_policy_deterministic_or_sampling_on_seeded_episodes(exploration):
    config = recipes.config_for("ppo", "slippery_push", **TINY)
    seen = []

    def policy(td):  # records the exploration type each call runs under
        seen.append(exploration_type())
        return td.set("action", torch.zeros(*td.batch_size, 4))

    result = flat_evaluator(config, policy)(3, 7, exploration)  # 3 episodes on 2 envs: 2 rounds of 2, 1 dropped
    assert seen == [exploration] * (2 * config.episode_steps)
    assert set(result) == {"success_rate", "episode_return"} and 0.0 <= result["success_rate"] <= 1.0


def test_evaluate_seeds_the_noise_it_samples(tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--algo",
                "ppo",
                "--task",
                "slippery_push",
                "--out",
                str(run),
                "--config",
                overlay(tmp_path, "ppo"),
                "--env-steps",
                "200",
            ]
        )
        == 0
    )

    def noisy_evaluator(config, agent_state):  # a stand-in whose numbers are draws of torch's generator
        return lambda episodes, seed, exploration: {
            "success_rate": float(torch.rand(())),
            "episode_return": float(torch.randn(())),
        }

    monkeypatch.setattr(ppo, "evaluator", noisy_evaluator)
    printed = []
    for seed in (5, 5, 6):
        capsys.readouterr()
        assert main(["evaluate", str(run), "--sample", "--seed", str(seed)]) == 0
        printed.append(capsys.readouterr().out)
    assert printed[0] == printed[1] != printed[2]


@pytest.mark.parametrize("algo", list(TINY_ALGO))
def test_a_baseline_run_has_no_dead_ends(tmp_path, capsys, algo):
    """docs/reliability.md for every recipe (runs.RunFolder): an --out that is a file and a bad task
    override are refused before anything is written; a folder without a checkpoint (a run killed
    before its first) starts from the beginning, its stale logs and .tmp files dropped; the summary
    counts the episodes a simulator blow-up cut short."""
    config = overlay(tmp_path, algo)
    (tmp_path / "a_file").write_text("x")
    argv = ["train", "--algo", algo, "--task", "slippery_push", "--config", config, "--out"]
    assert main([*argv, str(tmp_path / "a_file")]) == 2 and "is a file, not a" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(json.dumps({**json.loads(Path(config).read_text()), "env": {"horizon": 20, "fricton": 0.1}}))
    assert (
        main(["train", "--algo", algo, "--task", "slippery_push", "--config", str(bad), "--out", str(tmp_path / "bad")])
        == 2
    )
    assert "fricton" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    run = tmp_path / "run"
    assert main([*argv, str(run)]) == 0
    shutil.rmtree(run / "checkpoint")  # as if killed before its first checkpoint, inside its save
    (run / ".checkpoint.stage-0123").mkdir()
    capsys.readouterr()
    assert main(["train", "--resume", str(run)]) == 0
    assert "starting from the beginning" in capsys.readouterr().err
    assert rows(run) == [0, 200, 400] and not list(run.glob("*.tmp")) and not list(run.glob(".checkpoint.*"))
    for key, (steps, _) in read_scalars(run).items():  # each step once
        assert list(steps) == sorted(set(steps)), key
    assert json.loads((run / "summary.json").read_text())["unstable_episodes"] == 0


@pytest.mark.parametrize("algo", ["sac", "spirl", "hac"])
def test_an_off_policy_resume_without_its_replay_buffer_is_refused_or_goes_on_empty(tmp_path, capsys, algo):
    """The replay buffer is git-ignored, so a checkout elsewhere has none: the resume is refused,
    naming it, with nothing changed; ``--missing-replay-buffer empty`` goes on, warned, the restart
    recorded in the summary, and updates wait ``update_after`` env steps for the buffer to refill."""
    run = tmp_path / "run"
    assert (
        main(
            ["train", "--algo", algo, "--task", "slippery_push", "--out", str(run), "--config", overlay(tmp_path, algo)]
        )
        == 0
    )
    buffer = buffer_folder(run)
    assert buffer.is_dir()
    shutil.rmtree(buffer)
    before = checkpoint_digest(run)
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--env-steps", "600"]) == 2
    error = capsys.readouterr().err
    assert "replay_buffer" in error and "is missing" in error and "--missing-replay-buffer empty" in error
    updates_before = read_checkpoint(run)["progress"]["updates"]
    assert checkpoint_digest(run) == before and rows(run) == [0, 200, 400]
    with pytest.warns(UserWarning, match="resuming at 400 env steps with empty buffers"):
        assert main(["train", "--resume", str(run), "--env-steps", "600", "--missing-replay-buffer", "empty"]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert (
        summary["env_steps"] == 600 and summary["replay_buffer_restarts"] == [400] and rows(run) == [0, 200, 400, 600]
    )
    assert buffer_folder(run).is_dir()  # saved again with the new checkpoint
    if algo == "sac":  # 20-step batches after 400: updates wait for 100 env steps, i.e. start at 500
        assert read_checkpoint(run)["progress"]["updates"] - updates_before == len(range(500, 601, 20))


class TouchWhenUnpickled:
    """Unpickling this creates the file ``path``: a stand-in for a pickle that runs code."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return Path.touch, (self.path,)


def test_an_off_policy_resume_refuses_a_replay_buffer_that_would_run_code_or_cannot_be_read(tmp_path, capsys):
    """TorchRL's ``ReplayBuffer.loads`` unpickles ``prefetch.pkl``: one that refers to a function is
    refused unread (the function never runs), and so is a buffer cut short, each naming the file or
    folder, the checkpoint and metrics unchanged."""
    run = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--algo",
                "sac",
                "--task",
                "slippery_push",
                "--out",
                str(run),
                "--config",
                overlay(tmp_path, "sac"),
            ]
        )
        == 0
    )
    prefetch = buffer_folder(run) / "prefetch.pkl"
    plain = prefetch.read_bytes()
    ran = tmp_path / "ran"
    payload = pickle.dumps(TouchWhenUnpickled(ran))
    pickle.loads(payload)  # the payload is live: unpickled, it runs Path.touch
    assert ran.exists()
    ran.unlink()
    prefetch.write_bytes(payload)
    before = checkpoint_digest(run)  # as edited: a refused resume changes nothing on disk
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--env-steps", "600"]) == 2
    error = " ".join(capsys.readouterr().err.split())
    assert (
        f"{prefetch} is not a pickle of plain data" in error
        and "pathlib" in error
        and "--missing-replay-buffer empty" in error
    )
    assert not ran.exists() and checkpoint_digest(run) == before and rows(run) == [0, 200, 400]

    prefetch.write_bytes(plain)
    state = buffer_folder(run) / "storage" / "state.memmap"
    full = state.read_bytes()
    state.write_bytes(full[:100])  # a copy cut short: TorchRL would read zeros for the rest
    before = checkpoint_digest(run)
    assert main(["train", "--resume", str(run), "--env-steps", "600"]) == 2
    error = " ".join(capsys.readouterr().err.split())
    assert f"{state} is 100 bytes, where" in error and f"makes it {len(full)} bytes" in error and "incomplete" in error
    assert checkpoint_digest(run) == before and rows(run) == [0, 200, 400]

    state.write_bytes(full)  # restored, the run goes on with its buffer
    assert main(["train", "--resume", str(run), "--env-steps", "600"]) == 0 and rows(run) == [0, 200, 400, 600]
    assert "replay_buffer_restarts" not in json.loads((run / "summary.json").read_text())


def test_a_save_cut_between_torchrls_two_renames_is_recovered(tmp_path):
    """TorchRL publishes a save by moving ``checkpoint/`` aside and renaming the staged save in; a kill
    between the two leaves no ``checkpoint/``. The next start renames the staged one in (its
    manifest written: it is whole) and clears the moved-aside one, so the newer save is resumed;
    a stage cut short, without its manifest, is only cleared."""

    def transitions(n):
        return TensorDict({"x": torch.arange(n, dtype=torch.float32)}, [n])

    def save(out, buffer, steps):
        progress = {"env_steps": steps}
        checkpoints.save_checkpoint(out, torch.nn.Linear(1, 1), {}, {}, progress, {"": buffer})

    def restored(out):  # (env steps, buffer length) of a resume into fresh objects
        fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
        progress = checkpoints.restore_checkpoint(out, torch.nn.Linear(1, 1), {}, {"": fresh}, what="SAC")
        return progress["env_steps"], len(fresh)

    live = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
    live.extend(transitions(10))
    save(tmp_path, live, 10)
    live.extend(transitions(5))
    staged = tmp_path / "staged"
    save(staged, live, 15)
    (tmp_path / "checkpoint").rename(tmp_path / ".checkpoint.backup-1")  # TorchRL's first rename, then a kill
    (staged / "checkpoint").rename(tmp_path / ".checkpoint.stage-2")
    (tmp_path / ".checkpoint.stage-3").mkdir()  # a later save cut short: no manifest
    checkpoints.recover_interrupted_save(tmp_path)
    assert restored(tmp_path) == (15, 15) and sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint", "staged"]
    (tmp_path / "checkpoint").rename(tmp_path / ".checkpoint.backup-4")  # killed with only the old one aside
    checkpoints.recover_interrupted_save(tmp_path)
    assert restored(tmp_path) == (15, 15)


def test_a_run_folder_of_format_1_resumes_and_moves_to_torchrls_checkpoint(tmp_path, capsys):
    """``tests/data/run_folders_v1``: a SAC and a ReSkill run written by commit 9886ad4 (one
    ``checkpoint.pt``, the buffer in ``replay_buffer/``), 200 env steps each. Both evaluate and
    resume to 400 with their weights, optimisers, progress and buffer; the resume's first save
    replaces the old files with ``checkpoint/``."""
    old = Path(__file__).parent / "data" / "run_folders_v1"
    for algo in ("sac", "reskill"):
        run = tmp_path / algo
        shutil.copytree(old / algo, run)
        payload = read_checkpoint(run)
        assert payload["progress"]["env_steps"] == 200 and payload["config"]["algo"] == algo
        capsys.readouterr()
        assert main(["evaluate", str(run), "--episodes", "2"]) == 0
        assert "at 200 env steps" in capsys.readouterr().out
        assert main(["train", "--resume", str(run), "--env-steps", "400"]) == 0
        assert rows(run) == [0, 200, 400]
        resumed = read_checkpoint(run)
        assert resumed["progress"]["evaluations"][:2] == payload["progress"]["evaluations"]
        assert resumed["progress"]["updates"] > payload["progress"]["updates"]
        assert not (run / "checkpoint.pt").exists() and not (run / "replay_buffer").exists()
        assert "replay_buffer_restarts" not in json.loads((run / "summary.json").read_text())
        assert set(resumed["agent"]) == set(payload["agent"])


def test_missing_replay_buffer_is_only_for_resuming_an_off_policy_run(tmp_path, capsys):
    run = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--algo",
                "ppo",
                "--task",
                "slippery_push",
                "--out",
                str(run),
                "--config",
                overlay(tmp_path, "ppo"),
                "--missing-replay-buffer",
                "empty",
            ]
        )
        == 2
    )
    assert "is for --resume DIR" in capsys.readouterr().err and not run.exists()
    assert (
        main(
            [
                "train",
                "--algo",
                "ppo",
                "--task",
                "slippery_push",
                "--out",
                str(run),
                "--config",
                overlay(tmp_path, "ppo"),
            ]
        )
        == 0
    )
    assert main(["train", "--resume", str(run), "--env-steps", "600", "--missing-replay-buffer", "empty"]) == 2
    assert "ppo keeps no replay buffer" in capsys.readouterr().err and rows(run) == [0, 200, 400]


def test_a_recipe_refuses_settings_it_does_not_have(tmp_path, capsys):
    assert (
        main(["train", "--algo", "ppo", "--task", "slippery_push", "--out", str(tmp_path / "r"), "--no-residual"]) == 2
    )
    assert "the ppo recipe: unknown settings ['residual']" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    with pytest.raises(ValueError, match=r"unknown settings \['workers'\]"):
        recipes.config_for("spirl", "slippery_push", skills="block", workers=2)  # SPiRL has skills, not workers


@pytest.mark.parametrize(
    "config, bad, message",
    [
        (sac.SACRecipeConfig, {"tau": 0.0}, "bad SAC config"),
        (
            sac.SACRecipeConfig,
            {"num_envs": 2, "frames_per_batch": 3},
            r"frames_per_batch \(3\) must be a positive multiple of num_envs \(2\)",
        ),
        (sac.SACRecipeConfig, {"init_random_frames": -1}, "init_random_frames must be >= 0"),
        (spirl.SPiRLConfig, {"buffer_size": 8, "batch_size": 16}, "bad SPiRL config"),
        (spirl.SPiRLConfig, {"gamma": 1.5}, "bad SPiRL config"),
        (spirl.SPiRLConfig, {"max_divergence": 0.0}, "max_divergence must be > 0"),
    ],
)
def test_sac_and_spirl_refuse_settings_out_of_range_naming_the_recipe(config, bad, message):
    config()  # the defaults are valid
    with pytest.raises(ValueError, match=message):
        config(**bad)


def test_spirl_keeps_its_own_sac_defaults():
    """SPiRL's high level shares SAC's settings but acts per skill: its defaults are SPiRL's own."""
    flat, skills = sac.SACRecipeConfig(), spirl.SPiRLConfig()
    assert (skills.frames_per_batch, skills.buffer_size, skills.update_after, skills.alpha_init) == (
        8,
        100_000,
        5_000,
        0.1,
    )
    assert (flat.frames_per_batch, flat.buffer_size, flat.update_after, flat.alpha_init) == (50, 1_000_000, 1_000, 1.0)


def test_ppo_critic_loss_falls_on_a_dense_reward_task():
    torch.manual_seed(0)
    cfg = PPOConfig()
    env = PointReach(num_envs=4, seed=0)
    agent = ppo.PPOAgent(ppo.PPORecipeConfig(ppo=cfg), 4, 2)
    agent.normalizer.fit(torch.rand(100, 4) * 2 - 1)
    loss, gae = make_loss(agent.actor, agent.critic, cfg, "action", ppo.ACTION_LOG_PROB)
    optimizer = make_optimizer(agent.actor, agent.critic, cfg)
    critic = []
    for data in Collector(
        env, agent.actor, frames_per_batch=400, total_frames=400 * 12, auto_register_policy_transforms=False
    ):
        with torch.no_grad():
            gae(data)
        critic.append(ppo_update(loss, optimizer, data, cfg)["loss_critic"])
    assert sum(critic[-3:]) < 0.4 * sum(critic[:3]), critic  # measured: 202 -> 50


def test_sac_critic_loss_falls_on_a_dense_reward_task():
    torch.manual_seed(0)
    config = sac.SACRecipeConfig(hidden=[64, 64], gamma=0.9)
    env = PointReach(num_envs=4, seed=0)
    agent = sac.SACAgent(4, 2, config)
    agent.normalizer.fit(torch.rand(100, 4) * 2 - 1)
    loss = agent.make_loss(config)
    optimizer, target = sac.make_optimizer(loss, 1e-3), SoftUpdate(loss, tau=0.01)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(4000), batch_size=128)
    critic = []
    for data in Collector(
        env, agent.actor, frames_per_batch=80, total_frames=80 * 20, auto_register_policy_transforms=False
    ):
        buffer.extend(data.select(*sac.TRANSITION_KEYS).reshape(-1))
        critic.append(sac.sac_update(loss, optimizer, target, buffer, 20)["loss_qvalue"])
    assert sum(critic[-4:]) < 0.5 * sum(critic[:4]), critic  # measured: 0.38 -> 0.14


def test_without_the_prior_the_high_level_action_is_the_skill_latent():
    from reskill_rl.agent.skill_env import SkillEnv
    from reskill_rl.shipped import load_shipped_skills

    model = load_shipped_skills("block")[0]
    g = torch.randn(2, model.z_dim)
    for use_prior in (True, False):
        env = SkillEnv("reskill/SlipperyPush-v0", model, None, num_envs=2, seed=0, use_prior=use_prior)
        td = env.reset().set(keys.HL_ACTION, g)
        z = env.step(td)["next", keys.INNER, keys.SKILL_Z][:, 0]
        expected = g if not use_prior else model.prior.inverse(g, td[keys.STATE])
        torch.testing.assert_close(z, expected)
    assert not torch.allclose(model.prior.inverse(g, td[keys.STATE]), g)


@pytest.mark.parametrize(
    "algo, switches",
    [
        ("reskill_no_prior", {"prior": False, "residual": True}),
        ("reskill_no_residual", {"prior": True, "residual": False}),
    ],
)
def test_the_reskill_ablations_are_named_algorithms(tmp_path, algo, switches):
    run = tmp_path / "run"
    tiny = {
        "env_steps": 200,
        "num_envs": 2,
        "skills_per_batch": 20,
        "eval_every": 200,
        "eval_episodes": 2,
        "final_eval_episodes": 2,
        "checkpoint_every": 200,
        "env": {"horizon": 50},
        "workers": 1,
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(json.dumps(tiny))
    assert main(["train", "--algo", algo, "--task", "slippery_push", "--out", str(run), "--config", str(path)]) == 0
    config = json.loads((run / "config.json").read_text())
    assert {k: config[k] for k in switches} == switches and recipes.config_from_run(run).method == algo
    assert rows(run) == [0, 200]
    assert main(["train", "--resume", str(run), "--env-steps", "400"]) == 0
    assert rows(run) == [0, 200, 400]


@pytest.fixture(scope="module")
def spirl_batch():
    """Skill transitions from the decoded skills of random latents (2 envs x 4 skills) on Slippery Push."""
    from reskill_rl.agent.skill_env import SkillEnv
    from reskill_rl.shipped import load_shipped_skills

    model = load_shipped_skills("block")[0]
    torch.manual_seed(0)
    env = SkillEnv("reskill/SlipperyPush-v0", model, None, num_envs=2, seed=0, use_prior=False)
    return model, env.rollout(4, break_when_any_done=False).select(*spirl.TRANSITION_KEYS).reshape(-1)


def log_ratio(dist, model, z, state):
    """``log pi(z|s) - log p(z|s)`` summed over the latent's dimensions, from the policy's own
    tanh-Gaussian density (TorchRL's ``TanhNormal``) rather than through the recipe's override."""
    return TanhNormal.log_prob(dist, z) - model.prior.log_prob(z, state)


def test_spirl_log_prob_is_the_divergence_to_the_skill_prior_per_latent_dimension(spirl_batch):
    model, batch = spirl_batch
    agent = spirl.SPiRLAgent(model, spirl.SPiRLConfig(hidden=[32, 32]))
    dist = agent.actor.get_dist(batch)
    z = dist.sample()
    assert z.abs().max() < 2.0  # z = 2 tanh(u), SPiRL's max_action_range
    state = batch[keys.STATE]
    torch.testing.assert_close(dist.log_prob(z), log_ratio(dist, model, z, state) / model.z_dim)  # SPiRL's kl.mean(-1)
    z_reparam, divergence = dist.rsample_and_log_prob()  # what SACLoss calls
    torch.testing.assert_close(divergence, log_ratio(dist, model, z_reparam, state) / model.z_dim, rtol=1e-4, atol=1e-4)
    tight = spirl.SPiRLAgent(model, spirl.SPiRLConfig(hidden=[32, 32], max_divergence=0.5)).actor.get_dist(batch)
    assert tight.log_prob(z).abs().max() <= 0.5
    wide = spirl.SPiRLAgent(model, spirl.SPiRLConfig(hidden=[32, 32], latent_range=5.0)).actor.get_dist(batch)
    assert wide.rsample().abs().max() < 5.0


def test_spirl_clamps_the_divergence_but_passes_its_gradient(spirl_batch):
    """A policy whose samples lie where the prior has almost no density: the divergence is
    clamped, as SPiRL clamps it, while its gradient is the unclamped one, so a step down it moves
    the policy back toward the prior (SPiRL's torch.clamp would pass none)."""
    model, batch = spirl_batch
    state = batch[keys.STATE]
    scale = torch.full((len(batch), model.z_dim), 0.01)
    torch.manual_seed(0)
    noise = torch.randn_like(scale)

    def divergence(loc, clamped=True):
        dist = spirl.PriorRatioTanhNormal(loc, scale, state, model.prior_forward_module(), max_divergence=1.0)
        z = dist.transforms[0](loc + scale * noise)  # the reparameterised sample SAC draws
        return dist.log_prob(z) if clamped else log_ratio(dist, model, z, state) / model.z_dim

    far = torch.full((len(batch), model.z_dim), 2.0)  # z near the range's corner, 1.9 in every dimension
    loc, reference = far.clone().requires_grad_(True), far.clone().requires_grad_(True)
    clamped, unclamped = divergence(loc), divergence(reference, clamped=False)
    assert (unclamped > 1.0).all()
    torch.testing.assert_close(clamped, unclamped.clamp(-1.0, 1.0))
    clamped.sum().backward()
    unclamped.sum().backward()
    assert loc.grad.abs().max() > 0
    torch.testing.assert_close(loc.grad, reference.grad)
    with torch.no_grad():
        assert divergence(far - 1e-2 * loc.grad, clamped=False).mean() < unclamped.mean()


def test_spirl_stops_its_target_at_the_time_limit_as_spirls_sampler_does():
    """A rollout through Slippery Push's time limit (10 skills): the TD(0) target of the last skill
    is its reward alone; with the option off (TorchRL's convention) it bootstraps."""
    from reskill_rl.agent.skill_env import SkillEnv
    from reskill_rl.shipped import load_shipped_skills

    model = load_shipped_skills("block")[0]
    torch.manual_seed(0)
    env = SkillEnv("reskill/SlipperyPush-v0", model, None, num_envs=1, seed=0, use_prior=False)
    rollout = env.rollout(10, break_when_any_done=False)
    truncated = rollout.get(("next", "truncated")).reshape(-1)
    data = rollout.select(*spirl.TRANSITION_KEYS).reshape(-1)  # what the replay buffer stores
    assert truncated[-1] and not truncated[:-1].any() and not data.get(("next", "terminated")).any()
    reward = data.get(("next", "reward")).reshape(-1)

    # SACLoss's TD(0), every next skill's soft value at 100 as SACLoss sets it
    estimator = spirl.SPiRLAgent(model, spirl.SPiRLConfig(hidden=[32, 32])).loss.value_estimator
    rows = data.clone()
    rows.set(("next", estimator.tensor_keys.value), torch.full_like(rows.get(("next", "reward")), 100.0))
    targets = estimator.value_estimate(rows).reshape(-1)
    torch.testing.assert_close(targets, torch.where(truncated, reward, reward + 0.99 * 100.0))


def test_a_superseded_setting_of_an_older_run_is_dropped_at_its_kept_value_and_refused_at_another():
    """SPiRL's ``divergence_per_dim`` and ``timeout_is_terminal`` are gone: an older ``config.json``
    with the value every run now has loads; one that reproduced the superseded recipe is refused."""
    config = spirl.SPiRLConfig.from_dict({"divergence_per_dim": True, "timeout_is_terminal": True})
    assert config == spirl.SPiRLConfig()
    with pytest.raises(ValueError, match=r"\{'timeout_is_terminal': False\} reproduced a superseded version"):
        spirl.SPiRLConfig.from_dict({"timeout_is_terminal": False}, source="old/config.json")
    stored = Path(__file__).resolve().parents[1] / "benchmarks/results/slippery_push/spirl/seed0"
    if stored.is_dir():  # a committed run that wrote both settings, at the values kept
        assert recipes.config_from_run(stored).target_divergence == 5.0


@pytest.mark.parametrize("offset, direction", [(-3.0, 1.0), (3.0, -1.0)])
def test_spirl_temperature_rises_above_the_target_divergence_and_falls_below(spirl_batch, offset, direction):
    """The target is set 3 nats below (above) the batch's KL estimate: one step on alpha's loss raises
    (lowers) alpha."""
    model, batch = spirl_batch
    torch.manual_seed(0)
    agent = spirl.SPiRLAgent(model, spirl.SPiRLConfig(hidden=[32, 32]))
    torch.manual_seed(1)
    kl = -float(agent.loss(batch.clone())["entropy"])
    agent.loss.target_entropy.fill_(-(kl + offset))  # target_entropy = -target_divergence
    optimizer = torch.optim.SGD([agent.loss.log_alpha], lr=0.1)
    before = float(agent.loss.log_alpha.detach())
    torch.manual_seed(1)  # the same z: the same KL estimate
    agent.loss(batch.clone())["loss_alpha"].backward()
    optimizer.step()
    # d loss_alpha / d log_alpha = -(KL - target) = offset: SGD moves log_alpha by -lr * offset
    assert float(agent.loss.log_alpha.detach()) - before == pytest.approx(0.1 * 3.0 * direction, rel=1e-3)


def test_the_behaviour_prior_policy_executes_the_priors_actions():
    from reskill_rl.shipped import load_shipped_behaviour_prior

    config = recipes.config_for("behaviour_prior", "slippery_push")
    agent = behaviour_prior.BehaviourPriorAgent(config, 22, 4)
    prior = load_shipped_behaviour_prior("behaviour_block")[0]
    torch.manual_seed(0)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # as the collector runs it
        td = agent.policy(TensorDict({keys.STATE: torch.randn(16, 22) * 0.1 + prior.normalizer.loc}, [16]))
        torch.testing.assert_close(td["action"], prior.action(td["g"], td[keys.STATE]).clamp(-1, 1))
    assert td["g"].std() == pytest.approx(1.0, abs=0.2)  # the untrained policy samples g ~ N(0, I)
