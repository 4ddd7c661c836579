"""
A new algorithm as a recipe
===========================

Every algorithm of ``reskill train --algo`` is one recipe file in ``recipes/``: a ``Config``
dataclass and a ``train()`` loop composed of TorchRL pieces, sharing the run folder,
evaluations and checkpoints of [`reskill_rl.training.runs`][reskill_rl.training.runs]. A variant
of an algorithm is a copy of its file with the change in it, and ``reskill train --recipe
my_recipe.py`` runs it from wherever it lies: nothing in the package changes. This tutorial:

1. copies the flat PPO recipe (``recipes/ppo.py``) to a new recipe, ``ppo_huber``,
   whose critic loss is TorchRL's smooth L1 (Huber) instead of the squared error;
2. runs both recipes on a tiny budget, the copy through ``--recipe``;
3. compares them with ``reskill compare``: success against env steps, and a table.
"""

# %%
# Copy the recipe and change its loss
# -----------------------------------
# The recipe's loss is built in one line of ``train()``: ``make_loss`` returns TorchRL's
# ``ClipPPOLoss`` (critic loss ``"l2"``) and its ``GAE``. The copy gets a new name, a config
# field for the critic loss (so the run folder's ``config.json`` records it) and sets it on the
# loss. Each edit must match the original exactly once, so a change of ``ppo.py`` that breaks
# this tutorial fails loudly.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import reskill_rl.recipes.ppo
from reskill_rl.cli import main

workdir = Path(tempfile.mkdtemp(prefix="reskill_tutorial_5_"))
source = Path(reskill_rl.recipes.ppo.__file__).read_text()  # recipes/ppo.py of a checkout

edits = [
    (
        '    ALGO = "ppo"\n    algo: str = "ppo"\n',
        '    ALGO = "ppo_huber"\n    algo: str = "ppo_huber"\n    critic_loss: str = "smooth_l1"\n',
    ),
    (
        "    loss, gae = make_loss(agent.actor, agent.critic, config.ppo, agent.action_key, agent.log_prob_key)\n",
        "    loss, gae = make_loss(agent.actor, agent.critic, config.ppo, agent.action_key, agent.log_prob_key)\n"
        "    loss.loss_critic_type = config.critic_loss  # ClipPPOLoss reads it on every call: l2, l1 or smooth_l1\n",
    ),
]
for old, new in edits:
    assert source.count(old) == 1, f"ppo.py changed: {old!r} is not in it once"
    source = source.replace(old, new)
source = source.replace('"""Flat PPO on raw actions', '"""Flat PPO with a Huber critic loss, copied from ppo.py', 1)
recipe_file = workdir / "ppo_huber.py"
recipe_file.write_text(source)

# %%
# Run both on a tiny budget
# -------------------------
# The same settings for both: Slippery Push cut to 50-step episodes, 4 envs, PPO updates on 400
# env steps, an evaluation every 400 env steps on 4 seeded episodes, in one overlay. The copy
# has no shipped yaml (``recipes/configs/ppo_huber/``), so its config starts from its dataclass
# defaults, which are PPO's; its runs are filed under its ``ALGO``. At this budget neither learns
# the task (flat PPO needs millions of steps on it); what differs is the critic's loss.
settings = workdir / "tiny.yaml"
settings.write_text(
    "env_steps: 1200\nnum_envs: 4\nframes_per_batch: 400\nnormalizer_steps: 400\neval_every: 400\n"
    "eval_episodes: 4\nfinal_eval_episodes: 4\ncheckpoint_every: 1200\nenv: {horizon: 50}\n"
)
runs = workdir / "runs"
common = ["--task", "slippery_push", "--seed", "0", "--config", str(settings)]
assert main(["train", "--algo", "ppo", *common, "--out", str(runs / "ppo")]) == 0
assert main(["train", "--recipe", str(recipe_file), *common, "--out", str(runs / "ppo_huber")]) == 0
print((runs / "ppo_huber" / "config.json").read_text())

# %%
# The critic losses, from each run's ``scalars.csv`` (key ``ppo/loss_critic``):
# where the value errors are below 1, as here, the Huber loss is half their square, so the
# ``ppo_huber`` critic's gradients are smaller; on larger errors it grows linearly instead.
from reskill_rl.training.run_logger import read_scalars

for algo in ("ppo", "ppo_huber"):
    _, losses = read_scalars(runs / algo, ["ppo/loss_critic"])["ppo/loss_critic"]
    print(algo, "critic loss per update:", [round(float(loss), 4) for loss in losses])

# %%
# Compare
# -------
# ``reskill compare RUN_DIR ... --out FIGURE`` groups run folders by task and method (read from
# each ``config.json``), draws success against env steps (mean and band over seeds, one panel
# per task) and writes a markdown table beside the figure; ``--recipe`` names the recipe file of
# runs that are not a built-in algorithm's.
compare = ["compare", str(runs / "ppo"), str(runs / "ppo_huber"), "--out", str(workdir / "compare.png")]
assert main([*compare, "--recipe", str(recipe_file)]) == 0
print((workdir / "compare.md").read_text())
fig, ax = plt.subplots(figsize=(8, 4))
ax.imshow(plt.imread(workdir / "compare.png"))
ax.axis("off")
