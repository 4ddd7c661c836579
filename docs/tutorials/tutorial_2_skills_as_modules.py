"""
Skills as TensorDict modules
============================

A skill model is three TorchRL-style modules over one state normaliser: the encoder
``q(z | s, a)``, the closed-loop decoder ``p(a_t | z, s_t)`` and the real NVP prior
``p(z | s_0)``. This tutorial loads the shipped ``block`` model and uses its pieces directly:

1. sample skills from the prior at a state of a task, and decode them;
2. run the decoder as the policy of an ordinary TorchRL env, one skill for H steps;
3. give your own TorchRL env and policy skills as actions, with
   [`SkillTransform`][reskill_rl.agent.skill_transform.SkillTransform] (the general path) or
   [`SkillEnv`][reskill_rl.agent.skill_env.SkillEnv] (the fast path that training uses).

No training here: everything runs in seconds. See [Skills on any env](../../skills_anywhere.md)
for the same on gymnasium-robotics' own ``FetchPush-v4``.
"""

# %%
# The shipped model
# -----------------
# [`load_shipped_skills`][reskill_rl.shipped.load_shipped_skills] returns the model (eval mode: the decoder's
# BatchNorm uses its running statistics, so any batch size works) and its checkpoint extras
# (what it was trained on and its held-out scores).
import matplotlib.pyplot as plt
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential

from reskill_rl import keys
from reskill_rl.envs import make_env
from reskill_rl.shipped import load_shipped_skills

torch.manual_seed(0)
model, extra = load_shipped_skills("block")
print(
    f"state S = {model.state_dim}, action A = {model.action_dim}, latent Z = {model.z_dim}, horizon H = {model.horizon}"
)
print("held-out scores of the shipped model:", {k: round(v, 4) for k, v in extra["val"].items()})

# %%
# Sample skills from the prior at a state
# ---------------------------------------
# The block model serves every block task: Slippery Push, Table Cleanup and Pyramid Stack share
# the 22-d state layout of the collection scene (``reskill_rl.envs.layout``). Take the first state
# of a Slippery Push episode from its TorchRL env ([`make_env`][reskill_rl.envs.torchrl_env.make_env]) and draw 8
# skills from the prior there. ``prior.sample`` draws ``g ~ N(0, I)`` and maps it through the
# flow's inverse, ``z = f^-1(g, s)``; the high-level policy of ReSkill picks ``g`` instead of
# drawing it.
env = make_env("reskill/SlipperyPush-v0", seed=0)
state = env.reset()["state"]  # [22]
with torch.no_grad():
    z = model.prior.sample(state.expand(8, -1), torch.Generator().manual_seed(0))  # [8, 4]
    log_prob = model.prior.log_prob(z, state.expand(8, -1))  # [8]
print("8 prior skills z [8, 4]:\n", z.numpy().round(2))
print("their log-density under the prior:", log_prob.numpy().round(2))

# %%
# Decode them as a TensorDict module
# ----------------------------------
# ``model.decoder_module()`` is a `TensorDictModule` reading ``"z"`` and
# ``"states"`` and writing ``"decoded_actions"``; keyword arguments rename the keys. Given one
# state per skill it decodes one step (``[N, A]``); given ``[N, H, S]`` states it decodes windows.
decoder = model.decoder_module()
print(decoder)
with torch.no_grad():
    step = decoder(TensorDict({"z": z, "states": state.expand(8, -1)}, batch_size=[8]))
print("first action of each skill [8, 4]:\n", step["decoded_actions"].numpy().round(2))

# %%
# The decoder as a TorchRL policy
# -------------------------------
# The decoder is closed loop: each action depends on the state it sees. Put it behind a module
# that writes a fixed ``z`` and it becomes the policy of the plain TorchRL env: reading
# ``"state"``, writing ``"action"``. One rollout of H = 10 steps executes one skill. Here each of
# the 8 prior skills runs from the same start state (the env is reset with the same seed), and
# the gripper's path is drawn: skills head for the block, in different ways.
from reskill_rl.envs import BLOCK_LAYOUT

grip, block = BLOCK_LAYOUT.slice("grip_pos"), BLOCK_LAYOUT.slice("object_pos")
fig, ax = plt.subplots(figsize=(4.5, 4.5))
for k in range(8):
    hold_z = TensorDictModule(lambda s, k=k: z[k].expand(*s.shape[:-1], -1), in_keys=["state"], out_keys=["z"])
    policy = TensorDictSequential(hold_z, model.decoder_module(states_key="state", out_key="action"))
    env.set_seed(0)
    with torch.no_grad():
        rollout = env.rollout(model.horizon, policy)  # [10]: "state", "z", "action", "next", ...
    path = torch.cat([rollout["state"][:, grip], rollout["next", "state"][-1:, grip]])
    ax.plot(path[:, 0], path[:, 1], color=plt.cm.viridis(k / 8), lw=1.5)
ax.scatter(*rollout["state"][0, grip][:2], color="black", s=40, label="gripper start", zorder=3)
ax.scatter(*rollout["state"][0, block][:2], color="tab:red", marker="s", s=60, label="block", zorder=3)
ax.set_aspect("equal", adjustable="datalim")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.legend(fontsize=7)
ax.set_title("8 prior skills, closed loop", fontsize=10)
fig.tight_layout()

# %%
# Skills as the action of your own env and policy
# -----------------------------------------------
# [`SkillTransform`][reskill_rl.agent.skill_transform.SkillTransform] turns any TorchRL env whose observation holds the
# state into an env whose action is ``g`` ``[Z]``: one step of it runs a whole skill (prior
# inverse at the skill's first state, decoder for H steps) and returns the summed reward, with
# the H inner steps nested under ``("next", "inner")``. Your policy then only has to write
# ``"g"``: here a small, untrained MLP over the state, a plain `TensorDictModule`.
from reskill_rl.agent import SkillEnv, SkillTransform

skill_env = make_env("reskill/SlipperyPush-v0", seed=0, horizon=50)  # any TorchRL env with a "state" entry
skill_env.append_transform(SkillTransform(model))  # last, after the transforms that build the state
my_policy = TensorDictModule(
    torch.nn.Sequential(torch.nn.Linear(model.state_dim, 32), torch.nn.Tanh(), torch.nn.Linear(32, model.z_dim)),
    in_keys=[keys.STATE],
    out_keys=[keys.HL_ACTION],
)
with torch.no_grad():
    rollout = skill_env.rollout(5, my_policy)  # 5 skills = one 50-step episode
print("high-level actions g:", tuple(rollout[keys.HL_ACTION].shape))
print("executed actions, nested per skill:", tuple(rollout["next", keys.INNER, keys.ACTION].shape))
print("env steps after each skill:", rollout["next", "step_count"].flatten().tolist())

# %%
# [`SkillEnv`][reskill_rl.agent.skill_env.SkillEnv] writes the same transitions, running the gymnasium envs
# underneath on numpy (no TorchRL step per inner step) and batched over ``num_envs``: what
# ``reskill train`` collects with. The same policy runs on it unchanged.
fast_env = SkillEnv("reskill/SlipperyPush-v0", model, num_envs=4, seed=0, horizon=50)
with torch.no_grad():
    rollout = fast_env.rollout(5, my_policy)
print("batch [num_envs, skills]:", tuple(rollout.shape), "inner steps:", tuple(rollout["next", keys.INNER].shape))
print("summed reward per skill (1 per step on the goal):\n", rollout["next", "reward"].squeeze(-1))
fast_env.close()
skill_env.close()
env.close()
