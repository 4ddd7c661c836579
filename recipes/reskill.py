"""ReSkill (Rana et al., CoRL 2022): skills from a prior, corrected by a gated residual (appendix B).

    reskill train --task slippery_push --out runs/reskill/slippery_push/seed0
    python recipes/reskill.py --task slippery_push --out runs/reskill/slippery_push/seed0   # the same

The composition, in the shape of TorchRL's ``sota-implementations/ppo``, at two rates:

    skill model  the VAE's closed-loop decoder and the state-conditioned real NVP prior (frozen)
    env          SkillEnv: one step is one skill; g -> z = prior^-1(g, s), then H env steps of
                 decoder(z, s_t) + w * residual(s_t, z, a_t), the inner steps nested in the TensorDict
    modules      Agent: high-level actor and critic (every H steps), residual actor and critic (every step)
    collector    one TorchRL collector over the skill env (in process, MultiSync, or Ray workers)
                 -> [N, T] skills, each with its [H] inner steps
    losses       high level: GAE with gamma ** skill_len + ClipPPOLoss on high_level_batch(data)
                 residual:   GAE + ClipPPOLoss on the valid rows of low_level_batch(data)
    gate         w = 1 / (1 + exp(-k (x - C))) of the env steps x (Eq. 4), set after every batch

The ablations are switches of the same config: ``residual: false`` (``reskill_no_residual``: no
residual, the gate at 0) and ``prior: false`` (``reskill_no_prior``: the high level acts in the
skill latent ``z`` directly). Settings: ``recipes/configs/reskill/<task>.yaml``
(:class:`~reskill_rl.training.reskill_config.ReSkillConfig`).
"""

from __future__ import annotations

import contextlib
import math
import sys
from pathlib import Path
from typing import Any

import torch

from reskill_rl import keys
from reskill_rl.training.ppo import make_loss, ppo_update
from reskill_rl.training.reskill import (
    MIN_RESIDUAL_WEIGHT_TO_LEARN,
    Agent,
    check_inputs,
    evaluate,
    evaluator,
    high_level_batch,
    low_level_batch,
    make_collector,
    make_eval_env,
    make_optimizers,
    valid_steps,
)
from reskill_rl.training.reskill_config import ReSkillConfig
from reskill_rl.training.runs import RunFolder

Config = ReSkillConfig


def train(
    config: ReSkillConfig, out: str | Path, *, resume: bool = False, logger: str = "csv", progress_bar: bool = True
) -> dict[str, Any]:
    """Train ReSkill per ``config`` into the run folder ``out``; returns the summary (also ``summary.json``).

    ``resume`` continues from the folder's checkpoint (weights, optimisers, env-step count, RNG
    state, evaluation history) up to the (possibly larger) ``env_steps``; the envs start fresh
    episodes, seeded from the seed and the step count. A folder without a checkpoint starts from
    the beginning. Inputs are checked before anything is written (:func:`check_inputs`).
    """
    torch.manual_seed(config.seed)  # before the skill model is built (it draws initial weights)
    skill_model = check_inputs(config)
    run = RunFolder(out, config, resume)
    resume = run.resume  # False for a folder without a checkpoint
    agent = Agent(skill_model, config)
    optimizers = make_optimizers(agent, config)
    if resume:
        run.restore(agent, optimizers)
    progress = run.progress
    run_config = ReSkillConfig.from_dict({**config.to_dict(), "seed": run.episode_seed})

    # two PPOs: the high level on skill rows (one skill lasts skill_len env steps), the residual on inner steps
    skill_len = ("next", keys.SKILL_LEN) if config.hl_discount == "env_step" else None
    hl_loss, hl_gae = make_loss(
        agent.hl_actor, agent.hl_critic, config.hl, keys.HL_ACTION, keys.HL_ACTION_LOG_PROB, skill_len
    )
    ll_loss, ll_gae = make_loss(agent.ll_actor, agent.ll_critic, config.ll, keys.RESIDUAL, keys.RESIDUAL_LOG_PROB)

    eval_env, eval_seed = make_eval_env(config, skill_model, agent.residual)

    def run_evaluation() -> dict[str, float]:
        agent.residual.gate.set_env_steps(progress["env_steps"])
        return evaluate(eval_env, agent.policy, config.eval_episodes, eval_seed)

    def residual_weight() -> dict[str, float]:
        return {"residual_weight": agent.residual.gate.weight()}

    run.open_log(logger, exp_name=f"reskill_{config.task}")
    if not resume:
        run.evaluate_if_due(run_evaluation, residual_weight, force=True)  # the prior's skills, residual nearly off

    skills_left = math.ceil(max(0, config.env_steps - progress["env_steps"]) / skill_model.horizon)
    skills_left = math.ceil(skills_left / config.skills_per_batch) * config.skills_per_batch
    workers = contextlib.ExitStack()  # a Ray session, when the collectors are remote
    try:
        collector = make_collector(run_config, skill_model, agent, skills_left, workers) if skills_left else None
    except BaseException:
        workers.close()
        eval_env.close()
        raise

    with run.training(
        collector,
        backend=config.backend,
        desc=f"reskill {config.task}",
        progress_bar=progress_bar,
        closing=(workers, eval_env),
    ) as batches:
        for data in batches:
            data = data.reshape(-1, data.shape[-1])  # [workers * num_envs, T]: one row per env
            steps = int(data.get(("next", keys.SKILL_LEN)).sum())
            progress["env_steps"] += steps
            collected_weight = agent.residual.gate.weight()  # the gate the workers collected with

            hl_data = high_level_batch(data)
            with torch.no_grad():
                hl_gae(hl_data)
            scalars = {f"hl/{k}": v for k, v in ppo_update(hl_loss, optimizers["hl"], hl_data, config.hl).items()}

            if config.residual and collected_weight >= MIN_RESIDUAL_WEIGHT_TO_LEARN:
                ll_data = low_level_batch(data)
                with torch.no_grad():
                    ll_gae(ll_data)
                ll_stats = ppo_update(ll_loss, optimizers["ll"], valid_steps(ll_data), config.ll)
                scalars.update({f"ll/{k}": v for k, v in ll_stats.items()})

            agent.residual.gate.set_env_steps(progress["env_steps"])
            collector.update_policy_weights_()

            weight = agent.residual.gate.weight()
            scalars.update(
                {
                    "train/residual_weight": weight,
                    "train/skill_reward": float(data.get(("next", "reward")).mean()),
                    "hl/std": float(hl_data.get("scale").mean()),
                }
            )
            run.end_batch(
                data,
                scalars,
                steps,
                run_evaluation,
                agent,
                optimizers,
                extra_row=residual_weight,
                postfix={"w": f"{weight:.2f}"},
            )
        return run.finish(
            agent,
            optimizers,
            run_evaluation,
            residual_weight,
            evaluator=evaluator,
            workers=config.workers,
            backend=config.backend,
            seed=config.seed,
            skills=config.skills,
        )


if __name__ == "__main__":  # python recipes/THIS.py ARGS: reskill train --recipe THIS.py ARGS
    from reskill_rl.cli import main

    raise SystemExit(main(["train", "--recipe", __file__, *sys.argv[1:]]))
