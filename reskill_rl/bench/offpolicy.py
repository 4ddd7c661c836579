"""Stage ``offpolicy``: the SAC recipe's gradient step against a plain PyTorch SAC update of the same sizes.

SAC, SPiRL and HAC are bound by their updates (one per env step), so what TorchRL's pieces cost
around the arithmetic is worth knowing. The subject is one round of the recipe's own update
(:func:`~reskill_rl.training.sac.sac_update`: replay-buffer sample, ``SACLoss``, one Adam over
actor, Q-nets and temperature, the targets' soft update) on the agent the SAC recipe builds, its
loss compiled as the recipe's config says (:func:`~reskill_rl.training.sac.compile_loss`; the
untimed warm-up chunk makes the graph); the baseline, :class:`PlainSAC`, is the same update
written in plain PyTorch (index tensors, two Q-networks, three Adam steps, Polyak targets): the
floor of what one thread's arithmetic allows for it. Both run on the same random transitions,
alternating chunks (:mod:`.timing`), counted in updates per second. The row's ``ratio`` is the
subject's rate over the plain one's, and ``time_ratio`` its inverse (issue 42's target: at most 1.15).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDict
from torch import Tensor, nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from reskill_rl import keys
from reskill_rl.bench.timing import Rates, result_row, rounds, timed

STATE_DIM, ACTION_DIM = 25, 4
"""Slippery Push's flat state and action sizes."""
TRANSITIONS = 20_000
CHUNK_UPDATES = 20
"""Updates per timed chunk of each side."""

SACFactory = Callable[[int, int], tuple[Any, torch.optim.Optimizer, Any, int]]
"""The SAC recipe's ``(state_dim, action_dim) -> (loss, optimizer, target updater, batch_size)``,
given by the CLI (the package imports no recipe)."""


def random_transitions(n: int = TRANSITIONS, seed: int = 0) -> TensorDict:
    """``n`` transitions of random states, actions in ``[-1, 1]``, rewards, no terminal one."""
    g = torch.Generator().manual_seed(seed)
    nxt = {
        keys.STATE: torch.randn(n, STATE_DIM, generator=g),
        "reward": torch.randn(n, 1, generator=g),
        "done": torch.zeros(n, 1, dtype=torch.bool),
        "terminated": torch.zeros(n, 1, dtype=torch.bool),
    }
    state, action = torch.randn(n, STATE_DIM, generator=g), torch.rand(n, ACTION_DIM, generator=g) * 2 - 1
    return TensorDict({keys.STATE: state, "action": action, "next": TensorDict(nxt, [n])}, [n])


def _mlp(inputs: int, outputs: int, hidden: int = 256) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, outputs)
    )


class PlainSAC:
    """SAC's update in plain PyTorch, the baseline: a 256x256 tanh-Gaussian actor, two 256x256
    Q-networks and their Polyak targets (tau 0.005), a learned temperature toward entropy ``-A``,
    gamma 0.99, Adam 3e-4 on each of the three losses, minibatches of ``batch_size`` indexed from
    plain tensors. The arithmetic of :func:`~reskill_rl.training.sac.sac_update` (actor on the
    batch and on its next states, three Q-net pairs), with nothing around it."""

    def __init__(self, data: TensorDict, batch_size: int, seed: int = 0) -> None:
        torch.manual_seed(seed)
        self.actor = _mlp(STATE_DIM, 2 * ACTION_DIM)
        self.q = nn.ModuleList(_mlp(STATE_DIM + ACTION_DIM, 1) for _ in range(2))
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.optimizers = [
            torch.optim.Adam(self.actor.parameters(), 3e-4),
            torch.optim.Adam(self.q.parameters(), 3e-4),
            torch.optim.Adam([self.log_alpha], 3e-4),
        ]
        self.columns = [data[keys.STATE], data["action"], data["next", keys.STATE], data["next", "reward"]]
        self.not_done = 1.0 - data["next", "terminated"].float()
        self.batch_size, self.n = batch_size, data.shape[0]

    def policy(self, state: Tensor) -> tuple[Tensor, Tensor]:
        """A reparameterised action ``[B, A]`` and its log-probability ``[B, 1]`` (tanh-corrected)."""
        loc, log_std = self.actor(state).chunk(2, -1)
        std = log_std.clamp(-20, 2).exp()
        u = loc + std * torch.randn_like(loc)
        log_prob = -0.5 * ((u - loc) / std) ** 2 - std.log() - 0.5 * math.log(2 * math.pi)
        log_prob = log_prob - 2 * (math.log(2) - u - nn.functional.softplus(-2 * u))
        return torch.tanh(u), log_prob.sum(-1, keepdim=True)

    def q_min(self, nets: nn.ModuleList, state: Tensor, action: Tensor) -> Tensor:
        x = torch.cat([state, action], -1)
        return torch.min(nets[0](x), nets[1](x))

    def update(self) -> None:
        index = torch.randint(0, self.n, (self.batch_size,))
        state, action, next_state, reward = (column[index] for column in self.columns)
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_action, next_log_prob = self.policy(next_state)
            target = reward + 0.99 * self.not_done[index] * (
                self.q_min(self.q_target, next_state, next_action) - alpha * next_log_prob
            )
        x = torch.cat([state, action], -1)
        q_loss = sum(((net(x) - target) ** 2).mean() for net in self.q)
        new_action, log_prob = self.policy(state)
        self.q.requires_grad_(False)  # the actor's loss does not move the critics
        actor_loss = (alpha * log_prob - self.q_min(self.q, state, new_action)).mean()
        self.q.requires_grad_(True)
        alpha_loss = -(self.log_alpha * (log_prob.detach() - ACTION_DIM)).mean()
        for optimizer in self.optimizers:
            optimizer.zero_grad()
        (q_loss + actor_loss + alpha_loss).backward()
        for optimizer in self.optimizers:
            optimizer.step()
        with torch.no_grad():
            for target_param, param in zip(self.q_target.parameters(), self.q.parameters(), strict=True):
                target_param.lerp_(param, 0.005)


def bench_offpolicy(budget_s: float, make_sac: SACFactory, min_rounds: int = 3) -> dict[str, dict]:
    """Row ``offpolicy[sac]``: the recipe's updates (``make_sac``) against :class:`PlainSAC`'s, in
    alternating chunks of :data:`CHUNK_UPDATES` until ``budget_s`` is spent."""
    from reskill_rl.training.sac import sac_update

    data = random_transitions()
    loss, optimizer, target, batch_size = make_sac(STATE_DIM, ACTION_DIM)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(TRANSITIONS), batch_size=batch_size)
    buffer.extend(data)
    plain = PlainSAC(data, batch_size)

    def recipe_chunk() -> float:
        return timed(lambda: sac_update(loss, optimizer, target, buffer, CHUNK_UPDATES))[1]

    def plain_chunk() -> float:
        return timed(lambda: [plain.update() for _ in range(CHUNK_UPDATES)])[1]

    recipe_chunk(), plain_chunk()  # warm-up
    subject, baseline = Rates(), Rates()
    for _ in rounds(budget_s, min_rounds):
        subject.add(CHUNK_UPDATES, recipe_chunk())
        baseline.add(CHUNK_UPDATES, plain_chunk())
    row = result_row(subject, baseline, "plain PyTorch SAC update", unit="updates/s", batch_size=batch_size)
    row["time_ratio"] = 1.0 / row["ratio"]
    return {"offpolicy[sac]": row}
