"""The skill models: flow invertibility and log-det, gradient isolation, bounded decoder, learning, checkpoints."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from reskill_rl.modules import (
    ACTIONS,
    DECODED_ACTIONS,
    STATES,
    Z_LOC,
    Z_SCALE,
    ConditionalRealNVP,
    SkillCheckpointError,
    SkillModel,
    StateNormalizer,
    Z,
    check_state_size,
    load_skill_model,
    save_skill_model,
)
from reskill_rl.objectives import SkillPriorLoss

S, A, H, ZD = 22, 4, 10, 4


def windows(n: int, seed: int, state_dim: int = S) -> TensorDict:
    """Smooth synthetic skills: ``a_t = tanh(W u_t + b_mode + c v)``, mode depends on ``s_0``; raw states
    are offset and scaled per dimension (so normalisation matters)."""
    world = torch.Generator().manual_seed(1234)
    W = torch.randn(A, state_dim, generator=world) / math.sqrt(state_dim)
    b = 1.5 * torch.randn(2, A, generator=world)
    v = torch.randn(A, generator=world)
    P = torch.randn(state_dim, A, generator=world) / 2
    scale = torch.logspace(-2, 0.5, state_dim)
    offset = torch.randn(state_dim, generator=world)
    gen = torch.Generator().manual_seed(seed)
    u = torch.randn(n, state_dim, generator=gen)
    mode = ((u[:, 0] + 0.5 * torch.randn(n, generator=gen)) > 0).long()
    c = torch.rand(n, 1, generator=gen) * 2 - 1
    states, actions = [], []
    for _ in range(H):
        a = torch.tanh(u @ W.T + b[mode] + c * v)
        states.append(offset + scale * u)
        actions.append(a)
        u = 0.9 * u + 0.2 * a @ P.T
    return TensorDict({STATES: torch.stack(states, 1), ACTIONS: torch.stack(actions, 1)}, batch_size=[n])


def randomised_flow(dtype=torch.float64, **kwargs) -> ConditionalRealNVP:
    """A flow that is far from the identity (its output layers start at zero)."""
    torch.manual_seed(0)
    norm = StateNormalizer.from_stats(torch.randn(S), torch.rand(S) + 0.5)
    flow = ConditionalRealNVP(S, normalizer=norm, hidden=(32, 32), **kwargs).to(dtype)
    with torch.no_grad():
        for p in flow.parameters():
            p.copy_(torch.randn_like(p) * 0.5)
    return flow


@pytest.mark.parametrize("separate_nets", [False, True])
def test_flow_inverse_undoes_forward(separate_nets):
    flow = randomised_flow(separate_nets=separate_nets)
    gen = torch.Generator().manual_seed(1)
    z = 3 * torch.randn(256, ZD, generator=gen, dtype=torch.float64)
    s = 2 * torch.randn(256, S, generator=gen, dtype=torch.float64)
    g, _ = flow(z, s)
    assert (g - z).abs().max() > 0.1  # the flow does something
    torch.testing.assert_close(flow.inverse(g, s), z, atol=1e-5, rtol=0)
    torch.testing.assert_close(flow(flow.inverse(z, s), s)[0], z, atol=1e-5, rtol=0)
    # leading dims and broadcasting of one state over many z
    z3 = z.reshape(16, 16, ZD)
    g3, ld3 = flow(z3, s[:1].expand(16, 16, S))
    assert g3.shape == (16, 16, ZD) and ld3.shape == (16, 16)


def test_flow_log_det_matches_autograd_jacobian():
    flow = randomised_flow()
    gen = torch.Generator().manual_seed(2)
    for _ in range(4):
        z = torch.randn(ZD, generator=gen, dtype=torch.float64)
        s = torch.randn(S, generator=gen, dtype=torch.float64)
        jac = torch.autograd.functional.jacobian(lambda x, s=s: flow(x[None], s[None])[0][0], z)
        _, log_det = flow(z[None], s[None])
        assert abs(log_det.item()) > 0.1
        torch.testing.assert_close(log_det[0], torch.linalg.slogdet(jac).logabsdet, atol=1e-8, rtol=1e-8)
    # log_prob is the change of variables onto N(0, I)
    z = torch.randn(8, ZD, generator=gen, dtype=torch.float64)
    s = torch.randn(8, S, generator=gen, dtype=torch.float64)
    g, log_det = flow(z, s)
    expected = torch.distributions.Normal(0.0, 1.0).log_prob(g).sum(-1) + log_det
    torch.testing.assert_close(flow.log_prob(z, s), expected)


def test_flow_inverse_stays_finite_for_extreme_inputs():
    flow = randomised_flow(dtype=torch.float32, log_scale_bound=2.0)
    g = torch.tensor([[1e3, -1e3, 1e3, -1e3]])
    z = flow.inverse(g, torch.full((1, S), 1e4))
    assert torch.isfinite(z).all()
    # each coupling scales by at most e^b, so |z| <= e^(4 b) |g| + shifts
    assert z.abs().max() < math.exp(4 * 2.0) * 1e3 * 10


def test_prior_loss_and_vae_losses_touch_disjoint_parameters():
    torch.manual_seed(0)
    model = SkillModel(S)
    data = windows(64, seed=0)
    model.normalizer.fit(data[STATES])
    loss = SkillPriorLoss(model, beta=0.1)
    vae_params = model.vae_parameters()
    prior_params = model.prior_parameters()

    loss(data)["loss_prior"].backward()
    assert all(p.grad is None or not p.grad.any() for p in vae_params)
    assert any(p.grad is not None and p.grad.any() for p in prior_params)

    model.zero_grad(set_to_none=True)
    out = loss(data)
    (out["loss_reconstruction"] + out["loss_kl"]).backward()
    assert all(p.grad is None or not p.grad.any() for p in prior_params)
    assert all(p.grad is not None for p in model.encoder.parameters())
    assert all(p.grad is not None for p in model.decoder.parameters())


def test_decoder_outputs_stay_strictly_inside_the_action_bounds():
    for mode in ("eval", "train"):
        torch.manual_seed(0)
        model = getattr(SkillModel(S), mode)()  # fresh: train mode would move the running stats
        for sign in (1.0, -1.0):
            z = torch.full((8, ZD), 1e3 * sign)
            z[::2] *= -1
            states = torch.full((8, H, S), 1e4 * sign)
            states[1::2] *= -1
            out = model.decoder(z, states)
            assert out.dtype == torch.float32
            assert (out.abs() < 1.0).all()
            if mode == "eval":
                assert out.abs().max() > 0.9999  # the inputs did saturate the tanh
                step = model.decoder(z[:1], states[:1, 0])  # batch 1, one step
                assert (step.abs() < 1.0).all() and step.abs().max() > 0.9999


def test_modules_write_the_documented_keys_and_step_matches_window():
    torch.manual_seed(0)
    model = SkillModel(S)
    data = windows(32, seed=0)
    model.normalizer.fit(data[STATES])
    model.eval()
    td = model.encoder_module()(data.copy())
    assert td[Z_LOC].shape == td[Z_SCALE].shape == td[Z].shape == (32, ZD)
    assert (td[Z_SCALE] > 0).all() and not torch.equal(td[Z], td[Z_LOC])  # a sample
    td = model.decoder_module()(td)
    assert td[DECODED_ACTIONS].shape == (32, H, A)
    # the closed-loop decoder is one shared step: window form == step form at every t
    steps = torch.stack([model.decoder(td[Z], td[STATES][:, t]) for t in range(H)], 1)
    torch.testing.assert_close(steps, td[DECODED_ACTIONS])
    # the loss samples z although TorchRL losses default to deterministic exploration
    loss = SkillPriorLoss(model)
    loss.set_keys(states="obs_window")
    renamed = TensorDict({"obs_window": data[STATES], ACTIONS: data[ACTIONS]}, batch_size=[32])
    out, again = loss(renamed), loss(renamed)
    assert set(out.keys()) >= {"loss_reconstruction", "loss_kl", "loss_prior", "kl", "prior_nll"}
    assert out["prior_nll"] != again["prior_nll"]  # eval-mode BatchNorm: only the sample differs
    assert out["kl"] == again["kl"]
    assert out["posterior_scale"] > 0 and STATES not in renamed and Z not in renamed


def test_normaliser_fits_stats_and_floors_constant_dims():
    states = torch.randn(500, H, S) * torch.logspace(-2, 1, S) + 5.0
    states[..., -1] = 0.425  # constant goal height
    norm = StateNormalizer(S).fit(states)
    assert bool(norm.fitted) and norm.scale[-1] == pytest.approx(1e-3)
    normed = norm(states)
    torch.testing.assert_close(normed[..., :-1].reshape(-1, S - 1).std(0), torch.ones(S - 1), atol=1e-2, rtol=0)
    assert normed[..., -1].abs().max() < 1e-3
    with pytest.raises(ValueError, match="43"):
        norm.fit(torch.randn(10, 43))


def test_a_dimension_constant_in_the_data_is_ignored_downstream_and_old_checkpoints_learn_which():
    states = torch.randn(500, S) + 5.0
    states[:, -1] = 0.425  # every demonstration's goal lies on the table
    norm = StateNormalizer(S).fit(states)
    assert norm.constant.tolist() == [False] * (S - 1) + [True]
    shifted = states[:3].clone()
    shifted[:, -1] = 0.441  # Table Cleanup's goal rests on the tray's base: 16 floored stds away
    torch.testing.assert_close(norm(shifted), norm(states[:3]))
    # a state_dict saved before the ``constant`` buffer existed: the floored dims are recovered
    old = {k: v for k, v in norm.state_dict().items() if k != "constant"}
    loaded = StateNormalizer(S)
    loaded.load_state_dict(old)
    assert loaded.constant.tolist() == norm.constant.tolist()
    torch.testing.assert_close(loaded(shifted), norm(shifted))


def test_a_few_hundred_steps_lower_reconstruction_and_prior_nll():
    torch.manual_seed(0)
    data, held_out = windows(4096, seed=0), windows(512, seed=1)
    model = SkillModel(S, prior_hidden=(64, 64))
    model.normalizer.fit(data[STATES])
    loss = SkillPriorLoss(model)
    optim = torch.optim.Adam(model.parameters(), lr=2e-3)
    gen = torch.Generator().manual_seed(0)

    def evaluate():
        model.eval()
        with torch.no_grad():
            loc, _ = model.encoder(held_out[STATES], held_out[ACTIONS])
            rec = (model.decoder(loc, held_out[STATES]) - held_out[ACTIONS]).pow(2).mean()
            nll = -model.prior.log_prob(loc, held_out[STATES][:, 0]).mean()
            base_nll = -torch.distributions.Normal(0.0, 1.0).log_prob(loc).sum(-1).mean()  # untrained flow
        model.train()
        return rec.item(), nll.item(), base_nll.item()

    rec0, _, _ = evaluate()
    for _ in range(300):
        out = loss(data[torch.randint(len(data), (128,), generator=gen)])
        optim.zero_grad()
        (out["loss_reconstruction"] + out["loss_kl"] + out["loss_prior"]).backward()
        optim.step()
    rec, nll, base_nll = evaluate()
    assert rec < 0.3 * rec0, (rec0, rec)
    # The latents themselves moved during training, so the prior's NLL is compared on the final
    # latents: the trained flow against the untrained one (which is the identity, i.e. N(0, I)).
    assert nll < base_nll - 1.0, (base_nll, nll)


def test_checkpoint_round_trip_is_exact_and_weights_only(tmp_path):
    torch.manual_seed(0)
    model = SkillModel(S, prior_hidden=(32, 32))
    data = windows(64, seed=0)
    model.normalizer.fit(data[STATES])
    loss = SkillPriorLoss(model)
    optim = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(3):  # move BatchNorm running stats and weights away from their init
        out = loss(data)
        optim.zero_grad()
        (out["loss_reconstruction"] + out["loss_kl"] + out["loss_prior"]).backward()
        optim.step()
    model.eval()
    path = save_skill_model(tmp_path / "skills.pt", model, {"epoch": 3, "dataset": "synthetic"})
    raw = torch.load(path, weights_only=True)
    assert raw["config"] == model.config and raw["epoch"] == 3
    loaded, extra = load_skill_model(path)
    assert extra == {"epoch": 3, "dataset": "synthetic"} and not loaded.training
    s, a = data[STATES], data[ACTIONS]
    for got, want in [
        (loaded.encoder(s, a), model.encoder(s, a)),
        (loaded.decoder(a[:, 0], s), model.decoder(a[:, 0], s)),
        (loaded.prior(a[:, 0], s[:, 0]), model.prior(a[:, 0], s[:, 0])),
        (loaded.prior.inverse(a[:, 0], s[:, 0]), model.prior.inverse(a[:, 0], s[:, 0])),
    ]:
        for g, w in zip(
            got if isinstance(got, tuple) else (got,), want if isinstance(want, tuple) else (want,), strict=True
        ):
            assert torch.equal(g, w)
    torch.testing.assert_close(loaded.normalizer.loc, model.normalizer.loc, rtol=0, atol=0)


def test_check_state_size_names_both_sizes():
    model = SkillModel(S, prior_hidden=(16, 16))
    check_state_size(model, 22, "reskill/SlipperyPush-v0")
    with pytest.raises(ValueError, match=r"22.*ComplexHook.*43"):
        check_state_size(model, 43, "reskill/ComplexHook-v0")


def test_corrupt_or_missing_checkpoints_raise_errors_naming_the_file(tmp_path):
    model = SkillModel(S, prior_hidden=(16, 16))
    model.normalizer.fit(torch.randn(10, S))
    path = save_skill_model(tmp_path / "good.pt", model)
    blob = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(blob[: len(blob) // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all" * 10)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    for bad in (truncated, garbage, other):
        with pytest.raises(SkillCheckpointError, match=bad.name):
            load_skill_model(bad)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_skill_model(tmp_path / "missing.pt")
