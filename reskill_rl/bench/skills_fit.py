"""Stage ``skills_fit``: skill-model training throughput in windows per second (CPU, one thread).

One joint optimiser step is the encoder + decoder + prior loss of
:class:`~reskill_rl.objectives.SkillPriorLoss`, backward and Adam, at batch 128, ``H = 10``,
``S = 22``. The default :class:`~reskill_rl.modules.SkillModel` is timed in chunks alternating
with the reference architecture (:meth:`SkillModel.reference`) as a yardstick; the number that
matters is the absolute rate (an epoch of 1.2M windows takes ``1.2e6 / rate`` seconds).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict

from reskill_rl.bench.timing import Rates, result_row, rounds, timed
from reskill_rl.modules import ACTIONS, STATES, SkillModel
from reskill_rl.objectives import SkillPriorLoss

BATCH, HORIZON, STATE_DIM, ACTION_DIM = 128, 10, 22, 4
EPOCH_WINDOWS = 40_000 * 30
"""An epoch: 40,000 trajectories x 30 windows (the paper's dataset, about 30 windows kept each)."""

CHUNK_STEPS = 10
"""Optimiser steps per timed chunk (about 0.2 s for ours, 1 s for the reference)."""


def synthetic_windows(n: int, state_dim: int = STATE_DIM, n_modes: int = 4, seed: int = 0, world_seed: int = 0):
    """``n`` seeded windows whose actions are a smooth function of the state, a discrete mode and a scalar.

    ``a_t = tanh(W_m u_t + b_m + c v_m)`` with ``u_t`` the state in its own normalised
    coordinates, mode ``m ~ softmax(2 V u_0)`` (state-dependent, so the prior must condition on
    ``s_0``), ``c ~ U(-1, 1)``; ``u_{t+1} = 0.9 u_t + 0.3 P a_t + 0.05 noise``. Raw states are
    ``offset + scale * u`` with scales from 0.01 to 1 and two constant dims, like real states.
    ``world_seed`` fixes ``W, b, v, V, P``; ``seed`` the windows. Returns a TensorDict ``[n]`` of
    ``states [n, H, S]``, ``actions [n, H, 4]``, plus ``mode`` and ``c``, and the world dict.
    """
    world_gen = torch.Generator().manual_seed(world_seed)
    W = torch.randn(n_modes, ACTION_DIM, state_dim, generator=world_gen) / math.sqrt(state_dim)
    b = torch.randn(n_modes, ACTION_DIM, generator=world_gen)
    v = torch.randn(n_modes, ACTION_DIM, generator=world_gen)
    V = torch.randn(n_modes, state_dim, generator=world_gen) / math.sqrt(state_dim)
    P = torch.randn(state_dim, ACTION_DIM, generator=world_gen) / math.sqrt(ACTION_DIM)
    scale = torch.logspace(-2, 0, state_dim)[torch.randperm(state_dim, generator=world_gen)]
    offset = torch.randn(state_dim, generator=world_gen)
    constant = torch.zeros(state_dim, dtype=torch.bool)
    constant[-2:] = True  # e.g. a goal height that never changes
    gen = torch.Generator().manual_seed(seed)
    u = torch.randn(n, state_dim, generator=gen)
    mode = torch.multinomial(torch.softmax(2.0 * u @ V.T, -1), 1, generator=gen).squeeze(-1)
    c = torch.rand(n, 1, generator=gen) * 2 - 1
    states, actions = [], []
    for _ in range(HORIZON):
        u = torch.where(constant, torch.zeros_like(u), u)
        a = torch.tanh(torch.einsum("nas,ns->na", W[mode], u) + b[mode] + c * v[mode])
        states.append(offset + scale * u)
        actions.append(a)
        u = 0.9 * u + 0.3 * a @ P.T + 0.05 * torch.randn(n, state_dim, generator=gen)
    td = TensorDict(
        {STATES: torch.stack(states, 1), ACTIONS: torch.stack(actions, 1), "mode": mode, "c": c.squeeze(-1)},
        batch_size=[n],
    )
    world = {"W": W, "b": b, "v": v, "scale": scale, "offset": offset}
    return td, world


class FitStepper:
    """Joint Adam steps of ``model`` on four fixed synthetic batches of ``BATCH`` windows, in turn."""

    def __init__(self, model: SkillModel) -> None:
        data, _ = synthetic_windows(BATCH * 4, seed=1)
        model.normalizer.fit(data[STATES])
        model.train()
        self.loss = SkillPriorLoss(model)
        self.optim = torch.optim.Adam(model.parameters(), lr=1e-4)
        self.batches = [data[i * BATCH : (i + 1) * BATCH] for i in range(4)]

    def __call__(self, steps: int = CHUNK_STEPS) -> float:
        """Take ``steps`` optimiser steps; returns the seconds they took."""
        _, seconds = timed(lambda: [self._step(self.batches[i % 4]) for i in range(steps)])
        return seconds

    def _step(self, batch: TensorDict) -> None:
        out = self.loss(batch)
        total = out["loss_reconstruction"] + out["loss_kl"] + out["loss_prior"]
        self.optim.zero_grad(set_to_none=True)
        total.backward()
        self.optim.step()


def bench_skills_fit(budget_s: float, min_rounds: int = 3) -> dict[str, dict]:
    """Windows/s of the default skill model's training step, alternating with the reference's."""
    torch.manual_seed(0)
    ours, reference = FitStepper(SkillModel(STATE_DIM)), FitStepper(SkillModel.reference(STATE_DIM))
    ours(2), reference(2)  # warm-up
    subject, baseline = Rates(), Rates()
    for _ in rounds(budget_s, min_rounds):
        subject.add(BATCH * CHUNK_STEPS, ours())
        baseline.add(BATCH * CHUNK_STEPS, reference())
    row = result_row(
        subject,
        baseline,
        "SkillModel.reference",
        unit="windows/s",
        batch=BATCH,
        torch_threads=torch.get_num_threads(),
        epoch_minutes=EPOCH_WINDOWS / subject.median / 60,
    )
    return {"skills_fit": row}
