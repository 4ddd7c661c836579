"""Each module's numpy kernel (``numpy_kernel()``) against the module itself, and the skill prior's
TensorDictModules against the flow: same inputs, outputs equal to float32 rounding."""

import ast
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from reskill_rl import keys
from reskill_rl.agent.networks import ar1_noise, gaussian_step, residual_actor
from reskill_rl.modules import SkillModel, StateNormalizer
from reskill_rl.training.reskill import Agent
from reskill_rl.training.reskill_config import ReSkillConfig

close = torch.testing.assert_close


def as_tensor(value):
    return torch.from_numpy(np.asarray(value, dtype=np.float32))


@pytest.fixture(scope="module")
def model():
    """A reference-architecture skill model (leaky ReLU) with a fitted normaliser (two constant
    dimensions), BatchNorm statistics away from the identity and a flow away from it."""
    torch.manual_seed(0)
    model = SkillModel.reference(22)
    states = torch.randn(100, 22) * 3 + 1
    states[:, 5] = 0.7
    model.normalizer.fit(states, ignore=torch.arange(22) == 9)
    with torch.no_grad():
        for norm in (m for m in model.decoder.net if isinstance(m, torch.nn.BatchNorm1d)):
            norm.running_mean.normal_()
            norm.running_var.uniform_(0.1, 2.0)
            norm.weight.normal_()
            norm.bias.normal_()
        for parameter in model.prior.parameters():
            parameter.normal_(0.0, 0.1)
    return model.eval()


def residual_of(model, activation="tanh", beta=0.0, env_steps=12_000):
    config = ReSkillConfig.for_task("slippery_push", ll={"activation": activation}, residual_noise_correlation=beta)
    residual = Agent(model, config).residual
    with torch.no_grad():
        residual.head.mean.net[-1].weight.normal_()  # a trained residual, not the fresh near-zero one
        residual.head.log_std.copy_(torch.tensor([-2.0, -0.3, 0.1, -1.0]))  # two of them clamped
    residual.gate.set_env_steps(env_steps)
    return residual


@pytest.mark.parametrize("n", [1, 8])
def test_the_normaliser_kernel_is_the_normaliser(model, n):
    states = torch.randn(n, 22) * 3
    got = model.normalizer.numpy_kernel()(states.numpy())
    close(as_tensor(got), model.normalizer(states))
    assert (got[:, [5, 9]] == 0).all()  # the constant dimensions
    close(as_tensor(StateNormalizer(3).numpy_kernel()(np.ones((2, 3), np.float32))), torch.ones(2, 3))


@pytest.mark.parametrize("n", [1, 8])
def test_the_decoder_kernel_is_the_eval_mode_decoder(model, n):
    z, states = torch.randn(n, 4), torch.randn(n, 22) * 3
    with torch.no_grad():
        close(as_tensor(model.decoder.numpy_kernel()(z.numpy(), states.numpy())), model.decoder(z, states))


@pytest.mark.parametrize("activation", ["tanh", "relu", "elu"])
def test_the_mean_and_head_kernels_are_the_modules(model, activation):
    head = residual_of(model, activation).head
    state, z, decoded = torch.randn(6, 22) * 3, torch.randn(6, 4), torch.rand(6, 4) * 2 - 1
    with torch.no_grad():
        loc, scale = head(state, z, decoded)
        kernel = head.numpy_kernel()
        got_loc, got_scale = kernel(state.numpy(), z.numpy(), decoded.numpy())
        close(as_tensor(got_loc), loc)
        close(as_tensor(got_scale).expand_as(scale), scale)
        close(as_tensor(kernel.log_scale), head.scale().log())
        mean = head.mean.numpy_kernel()(state.numpy(), z.numpy(), decoded.numpy())
        close(as_tensor(mean), head.mean(state, z, decoded))


@pytest.mark.parametrize("beta", [0.0, 0.5, [0.0, 0.3, 0.0, 1.0]])
@pytest.mark.parametrize("activation", ["tanh", "relu", "elu"])
def test_the_residual_kernel_takes_the_torch_step(model, activation, beta):
    """Three inner steps of one skill from the same torch seed: the same noise draws (AR(1) over
    the steps when ``beta`` says so), deltas, log-probabilities and gated actions, at the gate's
    weight and at the ends of its range, sampled and deterministic."""
    residual = residual_of(model, activation, beta)
    state, z = torch.randn(6, 22) * 3, torch.randn(6, 4)
    with torch.no_grad():
        decoded = model.decoder(z, state)
    kernel = residual.numpy_kernel()
    for weight in (residual.gate.weight(), 0.0, 1.0):
        for deterministic in (False, True):
            torch.manual_seed(1)
            want, noise = [], None
            with torch.no_grad():
                for _ in range(3):
                    *out, noise = residual.act(state, z, decoded, weight, deterministic, noise)
                    want.append((*out, noise))
            torch.manual_seed(1)
            got, noise = [], None
            for _ in range(3):
                *out, noise = kernel.act(state.numpy(), z.numpy(), decoded.numpy(), weight, deterministic, noise)
                got.append((*out, noise))
            for step, (mine, theirs) in enumerate(zip(got, want, strict=True)):
                for name, value, expected in zip(("action", "delta", "log_prob", "noise"), mine, theirs, strict=True):
                    if expected is None:
                        assert value is None, (step, name)
                    else:
                        close(as_tensor(value), expected, msg=f"step {step}: {name}")
    assert 0.5 < residual.gate.weight() < 1.0


def test_the_step_rule_is_one_definition_for_tensors_and_arrays():
    """``ar1_noise`` and ``gaussian_step`` give the same numbers on tensors and on arrays; the
    log-density is that of the actor's distribution."""
    torch.manual_seed(2)
    previous, fresh, loc = torch.randn(5, 4), torch.randn(5, 4), torch.randn(5, 4)
    scale, beta = torch.tensor([0.2, 0.5, 1.0, 0.7]), torch.tensor([0.0, 0.5, 1.0, 0.9])
    noise = ar1_noise(previous, fresh, beta)
    close(as_tensor(ar1_noise(previous.numpy(), fresh.numpy(), beta.numpy())), noise)
    close(ar1_noise(None, fresh, beta), fresh)
    close(noise[:, 2], previous[:, 2])  # beta 1 holds the draw
    delta, log_prob = gaussian_step(loc, scale, scale.log(), noise)
    got = gaussian_step(loc.numpy(), scale.numpy(), np.log(scale.numpy()), noise.numpy())
    close(as_tensor(got[0]), delta)
    close(as_tensor(got[1]), log_prob)
    close(log_prob, torch.distributions.Independent(torch.distributions.Normal(loc, scale), 1).log_prob(delta))


def test_the_residual_actor_scores_with_the_residuals_distribution(model):
    residual = residual_of(model)
    state, z, decoded = torch.randn(5, 22), torch.randn(5, 4), torch.rand(5, 4) * 2 - 1
    td = TensorDict({keys.STATE: state, keys.SKILL_Z: z, keys.DECODED_ACTION: decoded}, batch_size=[5])
    dist = residual_actor(residual).get_dist(td)
    assert isinstance(dist, residual.distribution_class)
    delta, log_prob = residual.sample(state, z, decoded)
    close(log_prob, dist.log_prob(delta))


def test_the_prior_modules_are_the_flow(model):
    """``prior_inverse_module``: ``(g, state) -> z``; ``prior_forward_module``: ``(z, state) -> (g,
    log_det, log_prob)``, with the flow's numbers; the two invert each other."""
    g, state = torch.randn(7, 4), torch.randn(7, 22) * 3
    td = TensorDict({keys.HL_ACTION: g, keys.STATE: state}, batch_size=[7])
    with torch.no_grad():
        z = model.prior_inverse_module()(td)[keys.SKILL_Z]
        assert torch.equal(z, model.prior.inverse(g, state))
        out = model.prior_forward_module(g_key="g_again")(TensorDict({keys.SKILL_Z: z, keys.STATE: state}, [7]))
        g_again, log_det = model.prior(z, state)
        assert torch.equal(out["g_again"], g_again)
        assert torch.equal(out[keys.PRIOR_LOG_DET], log_det)
        assert torch.equal(out[keys.PRIOR_LOG_PROB], model.prior.log_prob(z, state))
    close(out["g_again"], g, atol=1e-4, rtol=1e-4)
    custom = model.prior_inverse_module(g_key="noise", state_key=("obs", "s"), z_key="skill")
    assert custom.in_keys == ["noise", ("obs", "s")] and custom.out_keys == ["skill"]


STEP_FILES = ("reskill_rl/agent/skill_env.py", "reskill_rl/agent/skill_transform.py")


@pytest.mark.parametrize("path", STEP_FILES)
def test_the_skill_envs_read_no_other_modules_internals(path):
    """No ``x._private`` but on ``self``, and no reach into a network's layers (``.net``)."""
    tree = ast.parse((Path(__file__).resolve().parents[1] / path).read_text())
    reach = [
        f"line {node.lineno}: .{node.attr}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and (node.attr == "net" or (node.attr.startswith("_") and not node.attr.startswith("__")))
        and not (isinstance(node.value, ast.Name) and node.value.id == "self")
    ]
    assert reach == []
