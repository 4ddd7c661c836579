"""
A new algorithm as a recipe
===========================

Every algorithm of ``reskill train --algo`` is one recipe file in ``reskill_rl/recipes/``: a
``Config`` dataclass and a ``train()`` loop composed of TorchRL pieces, sharing the run folder,
evaluations and checkpoints of [`reskill_rl.training.runs`][reskill_rl.training.runs]. A variant of an algorithm is a
copy of its file with the change in it. This tutorial:

1. copies the flat PPO recipe (``reskill_rl/recipes/ppo.py``) to a new recipe, ``ppo_huber``,
   whose critic loss is TorchRL's smooth L1 (Huber) instead of the squared error;
2. registers it, as an entry of [`reskill_rl.recipes.ALGOS`][reskill_rl.recipes.ALGOS];
3. runs both recipes on a tiny budget;
4. compares them with ``reskill compare``: success against env steps, and a table.

In a checkout you would save the copy as ``reskill_rl/recipes/ppo_huber.py`` (with a
``ppo_huber.yaml`` beside it) and add the line to ``ALGOS``; here the copy goes to a temporary
folder so that the tutorial leaves the package as it found it.
"""

# %%
# Copy the recipe and change its loss
# -----------------------------------
# The recipe's loss is built in one line of ``train()``: ``make_loss`` returns TorchRL's
# ``ClipPPOLoss`` (critic loss ``"l2"``) and its ``GAE``. The copy gets a new name, a config
# field for the critic loss (so the run folder's ``config.json`` records it) and sets it on the
# loss. Each edit must match the original exactly once, so a change of ``ppo.py`` that breaks
# this tutorial fails loudly.
import importlib
import sys
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import torch

import reskill_rl.recipes
from reskill_rl.recipes import ALGOS, config_for, train

torch.manual_seed(0)
workdir = Path(tempfile.mkdtemp(prefix="reskill_tutorial_5_"))
source = (Path(reskill_rl.recipes.__file__).parent / "ppo.py").read_text()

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
    ('recipe_main("ppo")', 'recipe_main("ppo_huber")'),
]
for old, new in edits:
    assert source.count(old) == 1, f"ppo.py changed: {old!r} is not in it once"
    source = source.replace(old, new)
source = source.replace('"""Flat PPO on raw actions', '"""Flat PPO with a Huber critic loss, copied from ppo.py', 1)
recipes_dir = workdir / "my_recipes"
recipes_dir.mkdir()
(recipes_dir / "ppo_huber.py").write_text(source)

# %%
# Register it
# -----------
# [`ALGOS`][reskill_rl.recipes.ALGOS] maps an algorithm's name to its recipe module in
# ``reskill_rl.recipes`` and the settings the name fixes. Adding the temporary folder to the
# package's ``__path__`` makes ``reskill_rl.recipes.ppo_huber`` importable as if the file were
# in the package.
reskill_rl.recipes.__path__.append(str(recipes_dir))
ALGOS["ppo_huber"] = ("ppo_huber", {})
huber = reskill_rl.recipes.recipe("ppo_huber")
print(huber.__name__, "->", huber.__file__)
print("its config:", huber.Config.__name__, "for algo", huber.Config.ALGO)

# %%
# Run both on a tiny budget
# -------------------------
# The same settings for both: Slippery Push cut to 50-step episodes, 4 envs, PPO updates on 400
# env steps, an evaluation every 400 env steps on 4 seeded episodes. The new recipe's config is
# the PPO config with the new algorithm's name (its yaml would live beside the file in a
# checkout). At this budget neither learns the task (flat PPO needs millions of steps on it);
# what differs is the critic's loss.
settings = dict(
    env_steps=1_200,
    num_envs=4,
    frames_per_batch=400,
    normalizer_steps=400,
    eval_every=400,
    eval_episodes=4,
    checkpoint_every=1_200,
    env={"horizon": 50},
    seed=0,
)
ppo_config = config_for("ppo", "slippery_push", **settings)
huber_config = huber.Config.from_dict({**ppo_config.to_dict(), "algo": "ppo_huber"})
print(huber_config)
runs = workdir / "runs"
for config in (ppo_config, huber_config):
    summary = train(config, runs / config.algo, progress_bar=False)
    print(config.algo, {k: summary[k] for k in ("env_steps", "updates", "final_success_rate")})

# %%
# The critic losses, from each run's TorchRL CSV logger (``logs/<exp>/scalars/ppo/loss_critic.csv``):
# where the value errors are below 1, as here, the Huber loss is half their square, so the
# ``ppo_huber`` critic's gradients are smaller; on larger errors it grows linearly instead.
for algo in ("ppo", "ppo_huber"):
    path = next((runs / algo / "logs").rglob("ppo/loss_critic.csv"))
    print(algo, "critic loss per update:", [round(float(line.split(",")[1]), 4) for line in path.read_text().split()])

# %%
# Compare
# -------
# ``reskill compare RUN_DIR ... --out FIGURE`` groups run folders by task and method (read from
# each ``config.json``), draws success against env steps (mean and band over seeds, one panel
# per task) and writes a markdown table beside the figure. It runs here in this process, where
# ``ppo_huber`` is registered.
from reskill_rl.cli import main

assert main(["compare", str(runs / "ppo"), str(runs / "ppo_huber"), "--out", str(workdir / "compare.png")]) == 0
print((workdir / "compare.md").read_text())
fig, ax = plt.subplots(figsize=(8, 4))
ax.imshow(plt.imread(workdir / "compare.png"))
ax.axis("off")

# %%
# Leave the package as it was.
reskill_rl.recipes.__path__.remove(str(recipes_dir))
del ALGOS["ppo_huber"], sys.modules["reskill_rl.recipes.ppo_huber"]
importlib.invalidate_caches()
