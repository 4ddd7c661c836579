"""Skill-model training throughput, flow-inverse and decoder-step latency: the reference architecture vs ours.

Run: ``python benchmarks/skills_fit.py [--steps 40] [--quality 3000 --seeds 3]`` (about 1 min;
with ``--quality 3000`` about 8 min on 2 cores).

Throughput: windows per second of one joint optimiser step (encoder + decoder + prior, the loss of
:class:`~reskill_rl.objectives.SkillPriorLoss`, backward, Adam) at batch 128, ``H = 10``,
``S = 22``, for (a) the reference architecture (:meth:`SkillModel.reference`: LSTM 128, 64-32
BN-MLPs, LeakyReLU, a flow of four couplings with separate scale and shift nets of two 512-unit
hidden layers) and (b) the default :class:`SkillModel`, each with ``torch.set_num_threads(1)`` and
``(2)``. An "epoch" is defined as 40,000 trajectories x 30 windows = 1.2M windows (the paper's
dataset size with about 30 windows kept per trajectory). Latencies are per call at batch 1, one
thread, under ``torch.inference_mode()``, eval mode. Each figure is the best of ``--repeats``
timed blocks, to damp noise from other processes; ratios come from the same run.

``--quality N`` also trains both architectures for ``N`` steps (``--seeds`` seeds each; a single
run is not enough, the spread between initialisations is as large as the difference) on the same
seeded synthetic windows (:func:`reskill_rl.bench.skills_fit.synthetic_windows`) and prints held-out
reconstruction MSE, the prior's NLL of the posterior means, and how well decoded prior samples
match the data (see :func:`prior_sample_errors`).
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict

from reskill_rl.bench.skills_fit import BATCH, EPOCH_WINDOWS, HORIZON, STATE_DIM, FitStepper, synthetic_windows
from reskill_rl.modules import ACTIONS, STATES, SkillModel
from reskill_rl.objectives import SkillPriorLoss


def best_fit_error(decoded: torch.Tensor, states: torch.Tensor, world: dict, n_c: int = 41) -> torch.Tensor:
    """Per window, min over modes and a grid of ``c`` of the MSE between ``decoded [N, H, 4]`` and the
    synthetic family ``tanh(W_m u + b_m + c v_m)`` on the window's states: 0 means "a valid skill"."""
    u = (states - world["offset"]) / world["scale"]
    base = torch.einsum("mas,nhs->nmha", world["W"], u) + world["b"][None, :, None, :]
    grid = torch.linspace(-1, 1, n_c)
    best = torch.full(decoded.shape[:1], float("inf"))
    for c in grid:
        family = torch.tanh(base + c * world["v"][None, :, None, :])  # [N, M, H, A]
        err = (family - decoded[:, None]).pow(2).mean((-1, -2)).min(-1).values
        best = torch.minimum(best, err)
    return best


@torch.no_grad()
def prior_sample_errors(model: SkillModel, data: TensorDict, world: dict | None, k: int = 8, seed: int = 0) -> dict:
    """Decode ``k`` prior samples ``z = f^-1(g ~ N(0, I), s_0)`` per held-out window on its states.

    ``coverage``: mean over windows of the min over the ``k`` samples of the MSE to the true actions;
    ``precision`` (synthetic only): mean over samples of :func:`best_fit_error`. The same two for
    ``z ~ N(0, I)`` without the prior (``*_no_prior``) show what the prior adds.
    """
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    states, actions = data[STATES], data[ACTIONS]
    s0 = states[:, 0]
    out = {}
    for name, use_prior in (("", True), ("_no_prior", False)):
        errs, prec = [], []
        for _ in range(k):
            g = torch.randn(s0.shape[0], model.z_dim, generator=gen)
            z = model.prior.inverse(g, s0) if use_prior else g
            decoded = model.decoder(z, states)
            errs.append((decoded - actions).pow(2).mean((-1, -2)))
            if world is not None:
                prec.append(best_fit_error(decoded, states, world))
        out["coverage" + name] = torch.stack(errs).min(0).values.mean().item()
        if world is not None:
            out["precision" + name] = torch.stack(prec).mean().item()
    return out


@torch.no_grad()
def held_out_metrics(model: SkillModel, data: TensorDict) -> dict:
    """Reconstruction MSE with ``z = z_loc`` and the prior's NLL of ``z_loc`` given ``s_0`` (eval mode)."""
    model.eval()
    loc, _ = model.encoder(data[STATES], data[ACTIONS])
    rec = (model.decoder(loc, data[STATES]) - data[ACTIONS]).pow(2).mean().item()
    nll = -model.prior.log_prob(loc, data[STATES][:, 0]).mean().item()
    return {"rec_mse": rec, "prior_nll": nll}


def train(model: SkillModel, data: TensorDict, steps: int, lr: float = 1e-3, beta: float | None = None, seed: int = 0):
    """``steps`` joint Adam steps at batch 128 on random minibatches of ``data``; the normaliser is fitted first."""
    torch.manual_seed(seed)
    model.normalizer.fit(data[STATES])
    loss = SkillPriorLoss(model) if beta is None else SkillPriorLoss(model, beta=beta)
    optim = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        batch = data[torch.randint(len(data), (BATCH,), generator=gen)]
        out = loss(batch)
        total = out["loss_reconstruction"] + out["loss_kl"] + out["loss_prior"]
        optim.zero_grad(set_to_none=True)
        total.backward()
        optim.step()
    return model


def throughput(model: SkillModel, steps: int, repeats: int) -> float:
    """Windows per second of the joint training step (best of ``repeats`` blocks of ``steps`` steps)."""
    stepper = FitStepper(model)
    stepper(5)  # warm-up
    return BATCH * steps / min(stepper(steps) for _ in range(repeats))


def latency(fn, calls: int, repeats: int) -> float:
    """Seconds per call of ``fn()`` (best of ``repeats`` blocks)."""
    for _ in range(100):
        fn()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40, help="optimiser steps per timed block")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quality", type=int, default=0, help="also train N steps and compare quality")
    parser.add_argument("--seeds", type=int, default=3, help="training seeds per architecture for --quality")
    args = parser.parse_args()
    torch.manual_seed(0)
    archs = {"reference": lambda: SkillModel.reference(STATE_DIM), "ours (default)": lambda: SkillModel(STATE_DIM)}

    rates = {}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        for name, make in archs.items():
            rates[name, threads] = throughput(make(), args.steps, args.repeats)
    torch.set_num_threads(1)
    times = {}
    g, s = torch.randn(1, 4), torch.randn(1, STATE_DIM)
    for name, make in archs.items():
        model = make().eval()
        n_prior = sum(p.numel() for p in model.prior.parameters())
        with torch.inference_mode():
            inv = latency(lambda model=model: model.prior.inverse(g, s), 2000, args.repeats)
            dec = latency(lambda model=model: model.decoder(g, s), 2000, args.repeats)
        times[name] = (inv, dec, n_prior)

    print(f"training throughput, batch {BATCH}, H={HORIZON}, S={STATE_DIM}, joint VAE + prior Adam step")
    print(
        f"{'architecture':16s} {'prior params':>12s} {'threads':>7s} {'windows/s':>10s} "
        f"{'epoch (1.2M win)':>17s} {'ratio':>6s}"
    )
    for (name, threads), rate in rates.items():
        ratio = rate / rates["reference", threads]
        print(
            f"{name:16s} {times[name][2]:12,d} {threads:7d} {rate:10,.0f} "
            f"{EPOCH_WINDOWS / rate / 60:14.1f} min {ratio:6.2f}"
        )
    print("\nbatch-1 latency, 1 thread, inference_mode, eval")
    print(f"{'architecture':16s} {'flow inverse':>13s} {'decoder step':>13s}")
    for name, (inv, dec, _) in times.items():
        print(f"{name:16s} {inv * 1e3:10.3f} ms {dec * 1e3:10.3f} ms")
    ref_inv = times["reference"][0]
    print(f"inverse speed-up: {ref_inv / times['ours (default)'][0]:.2f}x")

    if args.quality:
        torch.set_num_threads(2)
        data, world = synthetic_windows(20_000, seed=0)
        held_out, _ = synthetic_windows(2_000, seed=1)
        print(
            f"\nquality after {args.quality} steps (lr 1e-3, default beta) on synthetic windows, held out; "
            f"mean +- std over {args.seeds} seeds"
        )
        columns = ("rec_mse", "prior_nll", "coverage", "precision", "precision_no_prior")
        print(f"{'architecture':16s} " + " ".join(f"{c:>17s}" for c in columns))
        for name, make in archs.items():
            runs = []
            for seed in range(args.seeds):
                torch.manual_seed(seed)
                model = train(make(), data, args.quality, seed=seed)
                runs.append(held_out_metrics(model, held_out) | prior_sample_errors(model, held_out, world))
            cells = []
            for c in columns:
                values = torch.tensor([r[c] for r in runs])
                std = values.std().item() if len(runs) > 1 else 0.0
                cells.append(f"{values.mean().item():9.4f} +-{std:6.4f}")
            print(f"{name:16s} " + " ".join(f"{c:>17s}" for c in cells))


if __name__ == "__main__":
    main()
