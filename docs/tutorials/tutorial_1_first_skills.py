"""
Your first skills
=================

ReSkill starts from cheap demonstrations: scripted controllers, perturbed by smooth noise, act in
a data-collection scene, and a skill model learns from them what a 10-step piece of behaviour
looks like. This tutorial does that whole pipeline on a tiny budget (a few seconds instead of the
hours the shipped models took) and looks at the skills it learned:

1. collect a few hundred demonstrations with [`reskill_rl.data`][reskill_rl.data];
2. cut them into H-step skill windows ([`reskill_rl.data.SkillDataset`][reskill_rl.data.dataset.SkillDataset]);
3. train a small skill model, the VAE and its state-conditioned prior
   ([`reskill_rl.training.train_skills`][reskill_rl.training.skills.train_skills], what ``reskill train-skills`` runs);
4. decode skills: reconstruct held-out windows, sample new skills from the prior, and save the
   figures.

The same steps at full size are ``reskill collect`` and ``reskill train-skills``
(see [Demonstrations](../../demonstrations.md) and [Skill models](../../skills.md)).
"""

# %%
# Collect demonstrations
# ----------------------
# A [`CollectConfig`][reskill_rl.data.collect.CollectConfig] says what a dataset is made of: the collection env,
# the scripted controllers (each episode picks one), the number of episodes and the seed. Two
# runs with the same config make the same data. The shipped block model was trained on 40,000
# episodes; 300 are enough to see the pipeline work.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import torch

from reskill_rl.data import CollectConfig, SkillDataset, collect

torch.manual_seed(0)
workdir = Path(tempfile.mkdtemp(prefix="reskill_tutorial_1_"))

config = CollectConfig(
    env_id="reskill/FetchBlockSkills-v0",  # one block on an empty table, random block and goal
    controllers=("push", "pick_place"),  # scripted, with Perlin noise on the position actions
    episodes=300,
    seed=0,
    shard_size=100,  # shards are the unit of --resume
)
manifest = collect(config, workdir / "data", progress=False)
counts = manifest["counts"]
print(f"{counts['kept']} of {counts['attempted']} episodes kept, {counts['steps']} steps")
print({name: c["successes"] for name, c in counts["controllers"].items()}, "successes per controller")

# %%
# Skill windows
# -------------
# A skill is ``H = 10`` consecutive steps of a demonstration. [`SkillDataset`][reskill_rl.data.dataset.SkillDataset]
# samples such windows uniformly from one split of the trajectories (a few are held out for
# validation). A batch is a TensorDict: ``states [B, H, S]`` and ``actions [B, H, A]``, with
# ``S = 22`` for the block scene (gripper, fingers, block, goal: ``reskill_rl.envs.layout``) and
# ``A = 4`` (``dx, dy, dz, gripper`` in ``[-1, 1]``).
train_data, val_data = SkillDataset.splits(workdir / "data", horizon=10, val_fraction=0.05)
batch = train_data.sample(8, torch.Generator().manual_seed(0))
print(f"{len(train_data)} training windows, {len(val_data)} held out")
print(batch)

# %%
# Train a skill model
# -------------------
# [`train_skills`][reskill_rl.training.skills.train_skills] is the loop of ``reskill train-skills``: the skill
# VAE (LSTM encoder ``q(z | s, a)``, closed-loop decoder ``p(a_t | z, s_t)``) and its real NVP
# prior ``p(z | s_0)``, trained jointly with [`SkillPriorLoss`][reskill_rl.objectives.skill_loss.SkillPriorLoss]. The
# paper trains 20,000 steps at learning rate 1e-4; here 400 steps at 1e-3 on batches of 64 give
# a rough model in seconds. ``rollout_episodes`` runs the prior's skills closed loop in the
# collection env at the end and records their success (an untrained-looking 0 is expected at
# this budget).
from reskill_rl.analysis.skill_plots import draw_skill_pictures
from reskill_rl.training import SkillTrainingConfig, train_skills

training = SkillTrainingConfig(
    steps=400,
    batch_size=64,
    lr=1e-3,
    val_fraction=0.05,
    val_every=100,
    val_windows=256,
    log_every=50,
    checkpoint_every=400,
    rollout_every=400,
    rollout_episodes=4,
    seed=0,
)
metrics = train_skills(training, workdir / "data", workdir / "skills", progress=False, draw=draw_skill_pictures)
print({name: round(value, 4) for name, value in metrics.items()})

# %%
# The run folder holds ``skills.pt`` (state_dict + config + normalisation statistics, loads with
# ``weights_only=True``), ``metrics.csv`` and two pictures. Training really happened: the
# reconstruction error on held-out windows falls from its first validation to its last.
import csv

with open(workdir / "skills" / "metrics.csv") as f:
    rows = list(csv.DictReader(f))  # one row per validation: step, loss_reconstruction, prior_nll, ...
first, last = float(rows[0]["loss_reconstruction"]), float(rows[-1]["loss_reconstruction"])
print(f"held-out reconstruction MSE: {first:.4f} at step {rows[0]['step']} -> {last:.4f} at step {rows[-1]['step']}")
assert last < first, "the skill model did not learn"

# %%
# Decoded skills
# --------------
# Load the model back ([`load_skill_model`][reskill_rl.modules.skill_model.load_skill_model], eval mode) and decode by
# hand: encode a held-out window to its posterior mean ``z``, decode ``z`` closed loop on the
# window's states, and compare with the demonstrated actions; then sample new skills from the
# prior at the window's first state, ``z = f^-1(g, s_0)`` with ``g ~ N(0, I)``, and decode them on
# the same states. Prior skills differ from each other and from the demonstration.
from reskill_rl.modules import load_skill_model

model, extra = load_skill_model(workdir / "skills" / "skills.pt")
window = val_data.sample(1, torch.Generator().manual_seed(1))
states, actions = window["states"], window["actions"]  # [1, 10, 22], [1, 10, 4]
with torch.no_grad():
    z_loc, z_scale = model.encoder(states, actions)  # [1, 4] each
    decoded = model.decoder(z_loc, states)  # [1, 10, 4]
    prior_z = model.prior.sample(states[:, 0].expand(5, -1), torch.Generator().manual_seed(0))  # [5, 4]
    prior_actions = model.decoder(prior_z, states.expand(5, -1, -1))  # [5, 10, 4]
print("posterior mean z:", z_loc.squeeze().numpy().round(2))
print(f"decoded vs demonstrated action MSE: {float(((decoded - actions) ** 2).mean()):.4f}")

fig, axes = plt.subplots(1, 4, figsize=(12, 2.8), sharey=True)
for i, (ax, name) in enumerate(zip(axes, ("dx", "dy", "dz", "gripper"), strict=True)):
    ax.plot(actions[0, :, i], "k-o", ms=3, label="demonstrated")
    ax.plot(decoded[0, :, i], "--s", color="tab:orange", ms=3, label="decoded")
    ax.plot(prior_actions[..., i].T, color="tab:blue", alpha=0.3, lw=1)
    ax.set_title(name)
    ax.set_xlabel("step of the skill")
axes[0].legend(fontsize=7)
fig.suptitle("One held-out window: demonstrated, reconstructed, and 5 prior skills (blue)")
fig.tight_layout()

# %%
# ``train_skills`` also drew (``draw=``, as ``reskill train-skills`` does) the two pictures of
# [`reskill_rl.analysis.skill_plots`][reskill_rl.analysis.skill_plots] into the run folder:
# held-out windows as gripper paths (demonstrated vs decoded), and prior skills run closed loop
# in the env from four start states. Good skills head for the block and differ from each other;
# compare with the shipped model's ([Skill models](../../skills.md)).
for picture in ("reconstruction.png", "prior_skills.png"):
    fig, ax = plt.subplots(figsize=(12, 4))
    ax.imshow(plt.imread(workdir / "skills" / picture))
    ax.axis("off")
