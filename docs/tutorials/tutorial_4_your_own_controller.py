"""
Bring your own controller
=========================

The skills ReSkill composes are only as varied as the demonstrations they come from. To teach
the robot a new behaviour, write a scripted controller for it, collect with it, train skills, and
run ReSkill with them. This tutorial does so for a small new task, *lift the block 10 cm off the
table and hold it*, on the block collection scene:

1. a [`Controller`][reskill_rl.controllers.base.Controller] for the new task, and its own success test;
2. its success rate, clean and with the Perlin noise that collection adds;
3. collection with it (``reskill collect --controllers lift`` once it is registered);
4. a skill model trained on its demonstrations; does the prior lift?
5. ReSkill on Pyramid Stack (balancing the red block on the blue one needs a lift), a few
   updates with these skills instead of the shipped ones.

Everything runs on a tiny budget; the shipped models used 40,000 episodes and 20,000 steps.
"""

# %%
# A controller
# ------------
# A controller is a reactive map from the flat state (numpy ``[S]``, laid out as
# [`reskill_rl.envs.BLOCK_LAYOUT`][reskill_rl.envs.layout.BLOCK_LAYOUT] says) to an unclipped action
# ``[dx, dy, dz, gripper]``, one position unit being 5 cm.
# [`Controller`][reskill_rl.controllers.base.Controller] gives ``part`` (a named slice of the state)
# and ``move_to`` (a proportional step towards a target).
# Controllers keep no memory, so one object serves any number of episodes.
import tempfile
from pathlib import Path

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import torch

from reskill_rl.controllers import CONTROLLERS, Controller
from reskill_rl.controllers.base import CLOSE, OPEN
from reskill_rl.envs import BLOCK_LAYOUT
from reskill_rl.envs.scene import BLOCK_HALF, TABLE_TOP_Z

torch.manual_seed(0)
workdir = Path(tempfile.mkdtemp(prefix="reskill_tutorial_4_"))
LIFT = 0.10
"""How far (m) the block's bottom is to rise above the table."""


class LiftController(Controller):
    """Grasp the block from above and lift it ``LIFT`` off the table, then hold it there."""

    name = "lift"
    layout = BLOCK_LAYOUT
    hover = 0.06

    def act(self, state: np.ndarray) -> np.ndarray:
        grip, block = self.part(state, "grip_pos"), self.part(state, "object_pos")
        closed = self.part(state, "fingers").sum() < 2 * BLOCK_HALF + 0.002  # fingers stopped on the block
        offset = block - grip
        between = np.linalg.norm(offset[:2]) < 0.012 and abs(offset[2]) < 0.012
        if between and closed:  # grasped: up to the lift height
            return self.move_to(grip, np.array([*grip[:2], TABLE_TOP_Z + BLOCK_HALF + LIFT]), CLOSE)
        if between:  # around the block: close
            return np.array([0.0, 0.0, 0.0, CLOSE])
        if np.linalg.norm(offset[:2]) < 0.01:  # above it: go down, open
            return self.move_to(grip, block, OPEN)
        return self.move_to(grip, block + np.array([0.0, 0.0, self.hover]), OPEN)


def lifted(state: np.ndarray) -> bool:
    """The new task's success test: the block's bottom at least ``0.8 * LIFT`` above the table."""
    return bool(state[BLOCK_LAYOUT.slice("object_pos")][2] - BLOCK_HALF - TABLE_TOP_Z > 0.8 * LIFT)


# %%
# How good is it?
# ---------------
# [`run_episode`][reskill_rl.data.episodes.run_episode] runs a controller for one episode (the block scene's 50
# steps), optionally with [`PerlinNoise`][reskill_rl.controllers.noise.PerlinNoise] on the position actions:
# the smooth noise collection adds so that demonstrations cover more than one way of doing the
# task. Measure the controller clean and noisy before collecting with it.
from reskill_rl.controllers import PerlinNoise, PerlinNoiseConfig
from reskill_rl.data import episode_rng, run_episode

env = gym.make("reskill/FetchBlockSkills-v0")
controller = LiftController()
rates = {}
for label, noisy in (("clean", False), ("noisy", True)):
    results = []
    for e in range(20):
        rng = episode_rng(0, e)
        noise = PerlinNoise(env.spec.max_episode_steps, rng, PerlinNoiseConfig()) if noisy else None
        episode = run_episode(env, controller, reset_seed=e, noise=noise, stop_on_success=False)
        results.append(lifted(episode.states[-1]))
    rates[label] = float(np.mean(results))
print("lift success over 20 episodes:", rates)
assert rates["clean"] >= 0.8, "the controller should lift the block"

# %%
# Collect with it
# ---------------
# [`reskill_rl.controllers.CONTROLLERS`][reskill_rl.controllers.CONTROLLERS] is the registry that
# ``reskill collect`` and [`CollectConfig`][reskill_rl.data.collect.CollectConfig] read controllers
# from; a controller registered there is collected like the shipped ones, with the same seeding,
# shards and resume (to use it from the ``reskill`` command, add it to the registry in
# ``reskill_rl/controllers/__init__.py``).
# ``workers=1`` collects in this process, which is where the registration lives.
from reskill_rl.data import CollectConfig, collect

CONTROLLERS["lift"] = LiftController
manifest = collect(
    CollectConfig("reskill/FetchBlockSkills-v0", ("lift",), episodes=200, seed=0, shard_size=100),
    workdir / "data",
    workers=1,
    progress=False,
)
print({k: manifest["counts"][k] for k in ("attempted", "kept", "steps")})

# %%
# Train skills on it
# ------------------
# The same loop as in the first tutorial. Then run the prior's skills closed loop from fresh
# start states, each episode five skills chained, ``z = f^-1(g, s)`` with ``g ~ N(0, I)``:
# the share of episodes that end with the block lifted says whether the new behaviour made it
# into the skills. [`SkillEnv`][reskill_rl.agent.skill_env.SkillEnv] runs the skills; its policy here is
# [`PriorLatentPolicy`][reskill_rl.agent.skill_check.PriorLatentPolicy] (``g`` drawn from ``N(0, I)``).
from reskill_rl.agent import SkillEnv
from reskill_rl.agent.skill_check import PriorLatentPolicy
from reskill_rl.modules import load_skill_model
from reskill_rl.training import SkillTrainingConfig, train_skills

train_skills(
    SkillTrainingConfig(
        steps=400,
        batch_size=64,
        lr=1e-3,
        val_fraction=0.05,
        val_every=200,
        val_windows=256,
        log_every=100,
        checkpoint_every=400,
        rollout_episodes=0,
        seed=0,
    ),
    workdir / "data",
    workdir / "skills",
    progress=False,
)
model, _ = load_skill_model(workdir / "skills" / "skills.pt")
skill_env = SkillEnv("reskill/FetchBlockSkills-v0", model, num_envs=8, seed=100)
with torch.no_grad():
    rollout = skill_env.rollout(5, PriorLatentPolicy(model.z_dim, latent_std=1.0, seed=0))
final_states = rollout["next", "state"][:, -1].numpy()
heights = final_states[:, BLOCK_LAYOUT.slice("object_pos")][:, 2] - BLOCK_HALF - TABLE_TOP_Z
print(
    f"prior skills lifted the block in {np.mean([lifted(s) for s in final_states]):.0%} of 8 episodes; "
    f"block heights (cm): {np.round(100 * heights, 1)}"
)
skill_env.close()

fig, ax = plt.subplots(figsize=(6, 3))
inner = rollout["next", "inner", "next_state"].reshape(8, -1, model.state_dim)
ax.plot(100 * (inner[..., BLOCK_LAYOUT.slice("object_pos")][..., 2] - BLOCK_HALF - TABLE_TOP_Z).T.numpy(), lw=1)
ax.axhline(100 * LIFT, color="black", ls="--", lw=1, label="target")
ax.set_xlabel("env step (5 prior skills of 10 steps)")
ax.set_ylabel("block height above table (cm)")
ax.legend()
fig.tight_layout()

# %%
# ReSkill with the new skills
# ---------------------------
# A recipe takes any skill checkpoint of the task's state size through ``skills`` (a path, or a
# shipped name): ``reskill train --task pyramid_stack --config overlay.yaml`` with
# ``skills: path/to/skills.pt`` in the overlay does the same from the command line. A few
# updates show it runs end to end; the paper's budget is millions of env steps.
from reskill_rl.recipes.reskill import Config, train

config = Config.for_task(
    "pyramid_stack",
    skills=str(workdir / "skills" / "skills.pt"),
    env_steps=1_200,
    num_envs=4,
    skills_per_batch=40,
    eval_every=400,
    eval_episodes=4,
    final_eval_episodes=4,
    checkpoint_every=1_200,
    hl={"epochs": 2, "minibatches": 2},
    ll={"epochs": 2, "minibatches": 2},
)
summary = train(config, workdir / "reskill", progress_bar=False)
print({k: summary[k] for k in ("task", "env_steps", "updates", "final_success_rate", "best_success_rate")})
print((workdir / "reskill" / "metrics.csv").read_text())
env.close()
del CONTROLLERS["lift"]  # leave the registry as it was
