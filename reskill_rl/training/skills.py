"""Training the skill model (VAE + real NVP prior), or the single-step behaviour prior, on a
demonstration dataset.

The loop reads like TorchRL's sota scripts: build data, model, loss, optimiser and logger from a
config, then ``for step: sample -> loss -> backward -> step``, validating, logging and
checkpointing on the way. It lives in the package, not only in ``recipes/``, because the
``reskill train-skills`` command runs it from any install.

A run folder holds ``config.json`` (the resolved config), ``checkpoint.pt`` (model, optimiser,
step and RNG state, for ``resume``), ``skills.pt`` (the final model: state_dict + config +
normalisation statistics, :func:`reskill_rl.modules.load_skill_model` reads it),
``metrics.csv`` and TorchRL's logger folder, and the pictures of :mod:`reskill_rl.analysis.skill_plots`.
Every file loads with ``weights_only=True``.

``kind="behaviour_prior"`` runs the same loop on single steps (windows of one) with a
:class:`~reskill_rl.modules.BehaviourPrior` and its NLL; the model file is then
``behaviour_prior.pt`` (:func:`reskill_rl.modules.load_behaviour_prior` reads it) and there are no
pictures.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from reskill_rl.data.dataset import SkillDataset
from reskill_rl.files import load_weights_only, remove_stale_tmp, save_torch_atomic, write_json_atomic
from reskill_rl.modules import (
    BehaviourPrior,
    SkillModel,
    check_state_size,
    load_skill_model,
    save_behaviour_prior,
    save_skill_model,
)
from reskill_rl.objectives.behaviour_prior_loss import BehaviourPriorLoss
from reskill_rl.objectives.skill_loss import DEFAULT_BETA, SkillPriorLoss
from reskill_rl.training.run_logger import RunLogger

CHECKPOINT, MODEL, CONFIG, METRICS = "checkpoint.pt", "skills.pt", "config.json", "metrics.csv"
BEHAVIOUR_MODEL = "behaviour_prior.pt"
KINDS = {"skills": SkillModel, "behaviour_prior": BehaviourPrior}
"""What a run trains -> the model class (its checkpoint's ``config`` rebuilds it)."""
MODEL_FILES = {"skills": MODEL, "behaviour_prior": BEHAVIOUR_MODEL}


@dataclass
class SkillTrainingConfig:
    """Everything a skill-training run depends on (the paper's values by default).

    Attributes:
        kind: ``"skills"`` (the skill VAE and its prior) or ``"behaviour_prior"`` (the single-step
            flow over actions; ``horizon`` and ``beta`` do not apply to it).
        steps: optimiser steps (one batch each).
        batch_size, lr: 128 and 1e-4 (appendix A.0.1), one Adam over the VAE and the prior
            (their losses share no parameter, so this equals two optimisers at the same rate).
        beta: KL weight, see :data:`reskill_rl.objectives.skill_loss.DEFAULT_BETA`.
        horizon: skill length H.
        val_fraction: share of trajectories held out.
        val_every, val_windows: validate every ``val_every`` steps on ``val_windows`` fixed windows.
        log_every: log training scalars every so many steps.
        checkpoint_every: write ``checkpoint.pt`` every so many steps (and at the end).
        seed: seeds the model's initialisation and the batch sampling.
        model: keyword arguments of :class:`~reskill_rl.modules.SkillModel` or
            :class:`~reskill_rl.modules.BehaviourPrior` (besides ``state_dim`` and ``action_dim``).
    """

    kind: str = "skills"
    steps: int = 20_000
    batch_size: int = 128
    lr: float = 1e-4
    beta: float = DEFAULT_BETA
    horizon: int = 10
    val_fraction: float = 0.01
    val_every: int = 1000
    val_windows: int = 2048
    log_every: int = 100
    checkpoint_every: int = 2000
    seed: int = 0
    model: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        positive = ("steps", "batch_size", "horizon", "val_every", "val_windows", "log_every", "checkpoint_every")
        bad = [name for name in positive if not isinstance(getattr(self, name), int) or getattr(self, name) < 1]
        if bad or not self.lr > 0 or self.beta < 0:
            raise ValueError(f"bad skill-training config {bad or ['lr/beta']}: integers >= 1, lr > 0, beta >= 0; got {asdict(self)}")
        if self.kind not in KINDS:
            raise ValueError(f"unknown training kind {self.kind!r}; choose one of {sorted(KINDS)}")

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "config") -> "SkillTrainingConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{source}: unknown skill-training settings {unknown}; known: {sorted(known)}")
        return cls(**values)


def train_skills(
    config: SkillTrainingConfig,
    data_dir: str | Path,
    out_dir: str | Path,
    resume: bool = False,
    logger: str = "csv",
    progress: bool = True,
    plots: bool = True,
) -> dict[str, float]:
    """Train a skill model (or, with ``config.kind == "behaviour_prior"``, a behaviour prior) on
    the dataset at ``data_dir`` into ``out_dir``; returns the final validation metrics.

    The dataset is read before anything is written; a run folder without a checkpoint starts
    from the beginning, ``resume`` or not.

    Raises:
        FileExistsError: ``out_dir`` holds a run with a checkpoint and ``resume`` is False.
        ValueError: resuming with another config, or a checkpoint whose state size differs from
            the dataset's (the message names both sizes).
    """
    out = Path(out_dir)
    single_step = config.kind == "behaviour_prior"
    train, val = SkillDataset.splits(data_dir, 1 if single_step else config.horizon, config.val_fraction)  # checked first
    resume = _prepare_run(out, config, data_dir, resume)
    torch.manual_seed(config.seed)
    if single_step:
        model = BehaviourPrior(train.state_dim, action_dim=train.action_dim, **config.model)
        loss_fn = BehaviourPriorLoss(model)
    else:
        model = SkillModel(train.state_dim, action_dim=train.action_dim, horizon=config.horizon, **config.model)
        loss_fn = SkillPriorLoss(model, beta=config.beta)
    model.normalizer.fit(train.states())
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    sampler = torch.Generator().manual_seed(config.seed)
    start_step = 0
    if resume:
        start_step = _load_checkpoint(out / CHECKPOINT, KINDS[config.kind], model, optimizer, sampler, train.state_dim, data_dir)
    val_batch = val.sample(config.val_windows, torch.Generator().manual_seed(config.seed + 1))
    log = RunLogger(out, logger, exp_name=config.kind, metrics_name=METRICS)
    log.trim("step", start_step)  # 0 when starting afresh: every row and scalar is logged at a step >= 1
    bar = tqdm(range(start_step, config.steps), initial=start_step, total=config.steps, desc=f"train {config.kind}", disable=not progress)
    metrics: dict[str, float] = {}
    started = time.perf_counter()
    for step in bar:
        model.train()
        losses = loss_fn(train.sample(config.batch_size, sampler))
        total = sum(value for key, value in losses.items() if key.startswith("loss_"))
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        done = step + 1
        if done % config.log_every == 0:
            scalars = {f"train/{key}": float(value.detach()) for key, value in losses.items()}
            scalars["train/windows_per_s"] = config.log_every * config.batch_size / max(time.perf_counter() - started, 1e-9)
            started = time.perf_counter()
            log.scalars(scalars, done)
            postfix = {"rec": f"{scalars['train/loss_reconstruction']:.4f}"} if "train/loss_reconstruction" in scalars else {}
            bar.set_postfix(postfix, nll=f"{scalars['train/prior_nll']:.2f}")
        if done % config.val_every == 0 or done == config.steps:
            metrics = validate(loss_fn, val_batch)
            log.scalars({f"val/{key}": value for key, value in metrics.items()}, done)
            log.row({"step": done, **metrics})
        if done % config.checkpoint_every == 0 or done == config.steps:
            _save_checkpoint(out / CHECKPOINT, model, optimizer, sampler, done)
    if not metrics:  # resumed from the last checkpoint of a finished run
        metrics = validate(loss_fn, val_batch)
    log.close()
    extra = {"steps": config.steps, "dataset": str(data_dir), "val": metrics}
    if single_step:
        save_behaviour_prior(out / BEHAVIOUR_MODEL, model, extra)
        return metrics
    save_skill_model(out / MODEL, model, extra)
    if plots:
        from reskill_rl.analysis.skill_plots import plot_prior_skills, plot_reconstructions

        trained, _ = load_skill_model(out / MODEL)
        plot_reconstructions(trained, val, out / "reconstruction.png")
        plot_prior_skills(trained, train.manifest["config"]["env_id"], out / "prior_skills.png")
    return metrics


@torch.no_grad()
def validate(loss_fn: SkillPriorLoss | BehaviourPriorLoss, batch, seed: int = 0) -> dict[str, float]:
    """Loss entries on a fixed validation batch, the model in eval mode (BatchNorm running stats).

    The posterior sample is drawn under a fixed seed in a forked RNG, so validations compare
    like with like and do not move the training run's random stream (a resumed run then
    repeats an uninterrupted one exactly).
    """
    was_training = loss_fn.training
    loss_fn.eval()  # the model is a sub-module of its loss
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        losses = loss_fn(batch)
    loss_fn.train(was_training)
    return {key: float(value) for key, value in losses.items()}


def _prepare_run(out: Path, config: SkillTrainingConfig, data_dir, resume: bool) -> bool:
    """Check the run folder ``out`` and write its ``config.json``; returns whether there is a
    checkpoint to continue from. As for ReSkill runs
    (:func:`reskill_rl.training.reskill._prepare_run`): a folder with a checkpoint is continued
    (``resume``, same config) or refused, one without starts from the beginning and says so."""
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, not a run folder; choose another --out")
    config_path = out / CONFIG
    record = {"config": asdict(config), "data": str(Path(data_dir).resolve())}
    if (out / CHECKPOINT).is_file():
        if not resume:
            raise FileExistsError(f"{out} already holds a skill-training run; continue it by running the same "
                                  "`reskill train-skills` command with --resume, or choose another --out")
        on_disk = json.loads(config_path.read_text())
        on_disk["config"].setdefault("kind", "skills")  # runs from before the behaviour prior
        if on_disk["config"] != record["config"]:
            differs = sorted(k for k in record["config"] if on_disk["config"].get(k) != record["config"][k])
            raise ValueError(f"{out} was trained with another config (differs in {differs}); resume with the one in "
                             f"{config_path}, or choose another --out")
        remove_stale_tmp(out)
        return True
    if config_path.is_file():
        print(f"{out} holds no checkpoint yet (its run stopped before the first one): starting from the beginning",
              file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    write_json_atomic(config_path, record)
    return False


def _save_checkpoint(path: Path, model, optimizer, sampler: torch.Generator, step: int) -> None:
    payload = {
        "step": step,
        "config": dict(model.config),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "sampler_state": sampler.get_state(),
        "torch_rng_state": torch.get_rng_state(),
    }
    save_torch_atomic(path, payload)


def _load_checkpoint(path: Path, model_class: type, model, optimizer, sampler: torch.Generator, state_dim: int, data_dir) -> int:
    payload = load_weights_only(path, "skill-training checkpoint")
    check_state_size(model_class(**payload["config"]), state_dim, f"the dataset at {data_dir}")
    model.load_state_dict(payload["model"])
    optimizer.load_state_dict(payload["optimizer"])
    sampler.set_state(payload["sampler_state"])
    torch.set_rng_state(payload["torch_rng_state"])
    return int(payload["step"])
