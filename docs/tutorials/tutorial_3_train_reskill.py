"""
Train ReSkill on a task
=======================

``reskill train --task table_cleanup`` runs the ReSkill recipe: a skill env, a two-level policy,
one TorchRL collector and two PPO losses. This tutorial takes the recipe apart on a tiny budget
(a few thousand env steps instead of the ~260k that Table Cleanup needs to reach 0.9 success):

1. the config and the pieces the recipe builds from it;
2. one collected batch, and the two batches it becomes: skill rows for the high level,
   inner-step rows for the residual;
3. one PPO update of each level;
4. the residual gate that fades the residual in;
5. the whole recipe in one call, and reading its ``metrics.csv`` and scalars.

The recipe itself is one file, ``recipes/reskill.py`` (the module ``reskill_rl.recipes.reskill``):
its building blocks are [`reskill_rl.training.reskill`][reskill_rl.training.reskill], and its loop is
what the steps below take apart. See [The agent](../../agent.md) for what each piece does and why.
"""

# %%
# The config
# ----------
# [`ReSkillConfig.for_task`][reskill_rl.training.config.RecipeConfig.for_task]
# reads the task's shipped yaml (``recipes/configs/reskill/table_cleanup.yaml``: the paper's settings)
# and applies overrides. Here: 4 envs, 40 skills (400 env steps) per batch, short PPO epochs,
# and a gate centred at 1,500 env steps instead of the paper's 10,000, so that the residual
# fades in within this tutorial's budget.
import csv
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import torch

from reskill_rl.training.reskill_config import ReSkillConfig

torch.manual_seed(0)
workdir = Path(tempfile.mkdtemp(prefix="reskill_tutorial_3_"))
config = ReSkillConfig.for_task(
    "table_cleanup",
    env_steps=2_400,
    num_envs=4,
    skills_per_batch=40,
    eval_every=800,
    eval_episodes=4,
    final_eval_episodes=4,
    checkpoint_every=2_400,
    gate_center=1_500,
    gate_rate=3e-3,
    hl={"epochs": 2, "minibatches": 2},
    ll={"epochs": 2, "minibatches": 2},
)
print(f"task {config.task} ({config.env_id}), skills {config.skills or 'the shipped block model'}")
print(
    f"high level: lr {config.hl.lr}, gamma {config.hl.gamma} per env step; "
    f"residual: init std {torch.exp(torch.tensor(config.ll.init_log_std)):.2f}"
)

# %%
# The pieces
# ----------
# [`check_inputs`][reskill_rl.training.reskill.check_inputs] loads the skill model the config names (the
# shipped ``block`` model by default) after checking it fits the task's state.
# [`Agent`][reskill_rl.training.reskill.Agent] holds the trainable parts: the high-level actor
# (a Gaussian over ``g``, the prior's base space) and critic, and the residual policy with its
# gate and critic. ``agent.policy`` is what the collector runs: it writes ``g``, and the skill
# env runs decoder and residual inside each skill.
from reskill_rl.training.reskill import Agent, check_inputs, make_collector

skill_model = check_inputs(config)
agent = Agent(skill_model, config)
collector = make_collector(config, skill_model, agent, total_skills=config.skills_per_batch)
data = next(iter(collector))
print(data)

# %%
# The two batches
# ---------------
# One batch is ``[num_envs, T]`` skills; under ``("next", "inner")`` each skill carries its
# ``H = 10`` inner steps. [`high_level_batch`][reskill_rl.training.reskill.high_level_batch] drops the inner steps: one
# row per skill, rewarded with the sum of its inner rewards and discounted by
# ``gamma ** skill_len`` (GAE reads ``skill_len`` as ``steps_to_next_obs``).
# [`low_level_batch`][reskill_rl.training.reskill.low_level_batch] flattens the inner steps to ``[num_envs, T * H]``
# residual transitions, time contiguous per env; [`valid_steps`][reskill_rl.training.reskill.valid_steps] drops the
# steps never taken after an episode ended inside a skill. So the two levels learn at two rates:
# one high-level row per ten residual rows.
from reskill_rl import keys
from reskill_rl.training.reskill import high_level_batch, low_level_batch, valid_steps

hl_data = high_level_batch(data)
ll_data = low_level_batch(data)
ll_rows = valid_steps(ll_data)
print("high level:", tuple(hl_data.shape), "skill rows; keys", sorted(hl_data.keys()))
print("residual:  ", tuple(ll_data.shape), "inner steps,", ll_rows.shape[0], "of them taken")
print("skill lengths:", hl_data["next", keys.SKILL_LEN].unique().tolist())

# %%
# One PPO update per level
# ------------------------
# Both levels use TorchRL's ``ClipPPOLoss`` with ``GAE``
# ([`reskill_rl.training.ppo.make_loss`][reskill_rl.training.ppo.make_loss]) and the same minibatch epochs
# ([`ppo_update`][reskill_rl.training.ppo.ppo_update]). The high level's GAE discounts per env step;
# the residual's reads the inner-step rows. After the update, the high-level actor has moved.
from reskill_rl.training.ppo import make_loss, make_optimizer, ppo_update

hl_loss, hl_gae = make_loss(
    agent.hl_actor, agent.hl_critic, config.hl, keys.HL_ACTION, keys.HL_ACTION_LOG_PROB, ("next", keys.SKILL_LEN)
)
ll_loss, ll_gae = make_loss(agent.ll_actor, agent.ll_critic, config.ll, keys.RESIDUAL, keys.RESIDUAL_LOG_PROB)
before = [p.detach().clone() for p in agent.hl_actor.parameters()]
with torch.no_grad():
    hl_gae(hl_data)
    ll_gae(ll_data)
hl_stats = ppo_update(hl_loss, make_optimizer(agent.hl_actor, agent.hl_critic, config.hl), hl_data, config.hl)
ll_stats = ppo_update(
    ll_loss, make_optimizer(agent.ll_actor, agent.ll_critic, config.ll), valid_steps(ll_data), config.ll
)
moved = sum(float((p.detach() - b).abs().sum()) for p, b in zip(agent.hl_actor.parameters(), before, strict=True))
print({k: round(v, 4) for k, v in hl_stats.items() if k in ("loss_objective", "loss_critic", "kl_approx", "epochs")})
print({k: round(v, 4) for k, v in ll_stats.items() if k in ("loss_objective", "loss_critic", "kl_approx", "epochs")})
print(f"high-level actor moved by {moved:.4f} (sum of absolute parameter changes)")
assert moved > 0
collector.shutdown()

# %%
# The gate
# --------
# The residual's correction is scaled by ``w = 1 / (1 + exp(-k (x - C)))``, ``x`` the env steps
# taken so far ([`ResidualGate`][reskill_rl.agent.gate.ResidualGate], Eq. 4): the agent first explores with
# the prior's skills alone and the residual fades in once the high level has found useful
# skills. The gate's count is a buffer of the residual policy, so a collector's weight update
# carries it to every worker.
from reskill_rl.agent import ResidualGate

steps = torch.linspace(0, 30_000, 301)
paper, ours = ResidualGate(), ResidualGate(config.gate_center, config.gate_rate)
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(steps, [paper.weight(float(x)) for x in steps], label="paper: C = 10k, k = 3e-4")
ax.plot(
    steps,
    [ours.weight(float(x)) for x in steps],
    label=f"this tutorial: C = {config.gate_center:g}, k = {config.gate_rate:g}",
)
ax.set_xlabel("env steps")
ax.set_ylabel("residual weight w")
ax.legend()
fig.tight_layout()

# %%
# The whole recipe
# ----------------
# The recipe's ``train`` (``recipes/reskill.py``) runs the loop above (collect, GAE, both PPO
# updates, gate, weight sync) with evaluations of the deterministic policy on the same seeded
# episodes, checkpoints and logs; it is what ``reskill train`` calls. ``resume=True`` would
# continue the run from its checkpoint.
from reskill_rl.recipes.reskill import train

summary = train(config, workdir / "run", progress_bar=False)
print(summary)
print(sorted(p.name for p in (workdir / "run").iterdir()))

# %%
# Reading the metrics
# -------------------
# ``metrics.csv`` has one row per evaluation: ``env_steps``, ``success_rate`` (share of the
# evaluation episodes that ended on success), ``episode_return`` (steps on the goal),
# ``residual_weight`` and ``wall_time_s``. Every PPO scalar of both levels is a row of
# ``scalars.csv``, ``env_steps,key,value`` with keys ``hl/*``, ``ll/*``, ``train/*``, ``eval/*``
# (``--logger wandb`` writes an offline wandb run instead). At this budget the success rate stays
# where the prior's skills put it; the gate's schedule is what moves.
from reskill_rl.training.run_logger import read_scalars

with open(workdir / "run" / "metrics.csv") as f:
    rows = list(csv.DictReader(f))
for row in rows:
    print({k: round(float(v), 3) for k, v in row.items()})
scalars = read_scalars(workdir / "run")  # key -> (env steps, values)
print(len(scalars), "scalars, e.g.", *list(scalars)[:4])
assert float(rows[-1]["residual_weight"]) > float(rows[0]["residual_weight"])

fig, ax = plt.subplots(figsize=(6, 3))
x = [float(r["env_steps"]) for r in rows]
ax.plot(x, [float(r["success_rate"]) for r in rows], "o-", label="success rate")
ax.plot(x, [float(r["residual_weight"]) for r in rows], "s--", label="residual weight")
ax.set_xlabel("env steps")
ax.set_ylim(-0.05, 1.05)
ax.legend()
fig.tight_layout()
