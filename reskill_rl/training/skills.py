"""Training the skill model (VAE + real NVP prior), or the single-step behaviour prior, on a
demonstration dataset.

The loop reads like TorchRL's sota scripts: build data, model, loss, optimiser and logger from a
config, then ``for step: sample -> loss -> backward -> step``, validating, logging and
checkpointing on the way. It lives in the package, not only in ``recipes/``, because the
``reskill train-skills`` command runs it from any install.

A run folder holds ``config.json`` (the resolved config), ``checkpoint.pt`` (model, optimiser,
step and RNG state, for ``resume``), ``skills.pt`` (the final model: state_dict + config +
normalisation statistics, :func:`reskill_rl.modules.load_skill_model` reads it), ``skills_best.pt``
(the model at the best closed-loop check, see ``rollout_every``),
``metrics.csv`` and TorchRL's logger folder, and what ``draw`` adds (``reskill train-skills``: the
pictures of :func:`reskill_rl.analysis.skill_plots.draw_skill_pictures`).
Every file loads with ``weights_only=True``.

``kind="behaviour_prior"`` runs the same loop on single steps (windows of one) with a
:class:`~reskill_rl.modules.BehaviourPrior` and its NLL; the model file is then
``behaviour_prior.pt`` (:func:`reskill_rl.modules.load_behaviour_prior` reads it) and there are no
pictures.
"""

from __future__ import annotations

import copy
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from reskill_rl.agent.skill_check import prior_success
from reskill_rl.data.dataset import SkillDataset
from reskill_rl.envs.registration import env_class
from reskill_rl.files import load_weights_only, remove_stale_tmp, save_torch_atomic, write_json_atomic
from reskill_rl.folder_lock import FolderLock
from reskill_rl.modules import (
    BehaviourPrior,
    SkillModel,
    check_state_size,
    save_behaviour_prior,
    save_skill_model,
)
from reskill_rl.objectives.behaviour_prior_loss import BehaviourPriorLoss
from reskill_rl.objectives.skill_loss import DEFAULT_BETA, SkillPriorLoss
from reskill_rl.training.device import forked_rng, learner_device
from reskill_rl.training.run_logger import RunLogger

CHECKPOINT, MODEL, CONFIG, METRICS = "checkpoint.pt", "skills.pt", "config.json", "metrics.csv"
BEST_MODEL = "skills_best.pt"
"""The model at the closed-loop check with the highest success so far (its ``extra`` names the step)."""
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
        rollout_every, rollout_episodes: every ``rollout_every`` steps (and at the end) run
            ``rollout_episodes`` closed-loop episodes of the dataset's env with the prior's mode
            skills (:func:`reskill_rl.agent.skill_check.prior_success`) and record the success
            rate as ``closed_loop_success`` (NaN in rows between), keeping the model of the best
            check as ``skills_best.pt``; ``rollout_episodes = 0`` turns it off. Skill models only.
        normalize_states: fit the model's :class:`~reskill_rl.modules.StateNormalizer` to the
            training states (default); ``False`` feeds raw states, as the reference code does.
        ignore_fields: state-layout fields (:mod:`reskill_rl.envs.layout`, e.g. ``object_rot``)
            the model must not read: the normaliser maps them to 0, as it does dimensions that
            did not vary at all. For fields that vary in the data only by jitter, where a
            downstream task's values would lie hundreds of stds away.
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
    rollout_every: int = 5000
    rollout_episodes: int = 32
    normalize_states: bool = True
    ignore_fields: list[str] = field(default_factory=list)
    model: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        positive = (
            "steps",
            "batch_size",
            "horizon",
            "val_every",
            "val_windows",
            "log_every",
            "checkpoint_every",
            "rollout_every",
        )
        bad = [name for name in positive if not isinstance(getattr(self, name), int) or getattr(self, name) < 1]
        if not isinstance(self.rollout_episodes, int) or self.rollout_episodes < 0:
            bad.append("rollout_episodes")
        if bad or not self.lr > 0 or self.beta < 0:
            raise ValueError(
                f"bad skill-training config {bad or ['lr/beta']}: integers >= 1, lr > 0, beta >= 0; got {asdict(self)}"
            )
        if self.ignore_fields and not self.normalize_states:
            raise ValueError("ignore_fields needs normalize_states: the normaliser is what zeroes them")
        if self.kind not in KINDS:
            raise ValueError(f"unknown training kind {self.kind!r}; choose one of {sorted(KINDS)}")

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "config") -> SkillTrainingConfig:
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
    draw: Callable[[Path, SkillDataset, str], object] | None = None,
    device: str = "cpu",
) -> dict[str, float]:
    """Train a skill model (or, with ``config.kind == "behaviour_prior"``, a behaviour prior) on
    the dataset at ``data_dir`` into ``out_dir``; returns the final validation metrics. ``draw(model
    path, validation dataset, env id)``, if given, draws the trained skill model beside it.
    ``device`` (:func:`~reskill_rl.training.device.learner_device`) holds the model, its optimiser
    and the batches; the dataset, the closed-loop rollouts and the saved files stay on the CPU.

    The dataset is read before anything is written; a run folder without a checkpoint starts
    from the beginning, ``resume`` or not.

    Raises:
        FileExistsError: ``out_dir`` holds a run with a checkpoint and ``resume`` is False.
        ValueError: resuming with another config, or a checkpoint whose state size differs from
            the dataset's (the message names both sizes).
    """
    out = Path(out_dir)
    device = learner_device(device)
    single_step = config.kind == "behaviour_prior"
    train, val = SkillDataset.splits(
        data_dir, 1 if single_step else config.horizon, config.val_fraction
    )  # checked first
    ignore = field_mask(train.manifest["config"]["env_id"], config.ignore_fields) if config.ignore_fields else None
    with FolderLock(out, "run folder"):  # one writer, from before config.json to the end
        resume = _prepare_run(out, config, data_dir, resume)
        torch.manual_seed(config.seed)
        if single_step:
            model = BehaviourPrior(train.state_dim, action_dim=train.action_dim, **config.model)
            loss_fn = BehaviourPriorLoss(model)
        else:
            model = SkillModel(train.state_dim, action_dim=train.action_dim, horizon=config.horizon, **config.model)
            loss_fn = SkillPriorLoss(model, beta=config.beta)
        if config.normalize_states:
            model.normalizer.fit(train.states(), ignore=ignore)
        loss_fn.to(device)  # the model is a sub-module of its loss
        optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
        sampler = torch.Generator().manual_seed(config.seed)
        start_step = 0
        if resume:
            start_step = _load_checkpoint(
                out / CHECKPOINT, KINDS[config.kind], model, optimizer, sampler, train.state_dim, data_dir
            )
        val_batch = val.sample(config.val_windows, torch.Generator().manual_seed(config.seed + 1)).to(device)
        log = RunLogger(out, logger, exp_name=config.kind, metrics_name=METRICS)
        log.trim("step", start_step)  # 0 when starting afresh: every row and scalar is logged at a step >= 1
        bar = tqdm(
            range(start_step, config.steps),
            initial=start_step,
            total=config.steps,
            desc=f"train {config.kind}",
            disable=not progress,
        )
        metrics: dict[str, float] = {}
        rollouts = config.rollout_episodes > 0 and not single_step
        best = _best_success(out / BEST_MODEL) if rollouts and resume else -1.0
        started = time.perf_counter()
        for step in bar:
            model.train()
            losses = loss_fn(train.sample(config.batch_size, sampler).to(device))
            total = sum(value for key, value in losses.items() if key.startswith("loss_"))
            optimizer.zero_grad()
            total.backward()
            optimizer.step()
            done = step + 1
            if done % config.log_every == 0:
                scalars = {f"train/{key}": float(value.detach()) for key, value in losses.items()}
                scalars["train/windows_per_s"] = (
                    config.log_every * config.batch_size / max(time.perf_counter() - started, 1e-9)
                )
                started = time.perf_counter()
                log.scalars(scalars, done)
                postfix = (
                    {"rec": f"{scalars['train/loss_reconstruction']:.4f}"}
                    if "train/loss_reconstruction" in scalars
                    else {}
                )
                bar.set_postfix(postfix, nll=f"{scalars['train/prior_nll']:.2f}")
            if done % config.val_every == 0 or done == config.steps:
                metrics = validate(loss_fn, val_batch)
                if rollouts:
                    metrics["closed_loop_success"] = float("nan")
                    if done % config.rollout_every == 0 or done == config.steps:
                        success = closed_loop_success(model, train.manifest["config"]["env_id"], config)
                        metrics["closed_loop_success"] = success
                        if success > best:
                            best = success
                            save_skill_model(
                                out / BEST_MODEL,
                                _on_cpu(model),
                                {
                                    "steps": done,
                                    "dataset": str(data_dir),
                                    "val": metrics,
                                    "closed_loop_success": success,
                                },
                            )
                log.scalars({f"val/{key}": value for key, value in metrics.items()}, done)
                log.row({"step": done, **metrics})
            if done % config.checkpoint_every == 0 or done == config.steps:
                _save_checkpoint(out / CHECKPOINT, model, optimizer, sampler, done)
        if not metrics:  # resumed from the last checkpoint of a finished run
            metrics = validate(loss_fn, val_batch)
        log.close()
        extra = {"steps": config.steps, "dataset": str(data_dir), "val": metrics}
        if single_step:
            save_behaviour_prior(out / BEHAVIOUR_MODEL, _on_cpu(model), extra)
            return metrics
        save_skill_model(out / MODEL, _on_cpu(model), extra)
        if draw is not None:
            draw(out / MODEL, val, train.manifest["config"]["env_id"])
        return metrics


def field_mask(env_id: str, names: list[str]) -> torch.Tensor:
    """Bool ``[S]``: True in the dimensions of the layout fields ``names`` of ``env_id``'s state."""
    layout = env_class(env_id).layout
    mask = torch.zeros(layout.state_dim, dtype=torch.bool)
    for name in names:
        try:
            mask[layout.slice(name)] = True
        except KeyError as error:
            raise ValueError(f"ignore_fields: {error.args[0]}") from None
    return mask


def _best_success(path: Path) -> float:
    """The closed-loop success recorded in ``skills_best.pt`` (-1 without one), read without
    building a model (that would draw initial weights from the run's random stream)."""
    return float(load_weights_only(path, "best skill model")["closed_loop_success"]) if path.exists() else -1.0


def closed_loop_success(model: SkillModel, env_id: str, config: SkillTrainingConfig) -> float:
    """Success rate of a frozen copy of ``model``'s prior-mode skills on ``env_id``, closed loop
    (``config.rollout_episodes`` episodes seeded from ``config.seed``); ``model`` and the
    training run's random stream are untouched (TorchRL's rollout draws from it)."""
    frozen = copy.deepcopy(model).cpu()
    with torch.random.fork_rng(devices=[]):
        return prior_success(frozen, env_id, episodes=config.rollout_episodes, seed=config.seed)["success_rate"]


@torch.no_grad()
def validate(loss_fn: SkillPriorLoss | BehaviourPriorLoss, batch, seed: int = 0) -> dict[str, float]:
    """Loss entries on a fixed validation batch, the model in eval mode (BatchNorm running stats).

    The posterior sample is drawn under a fixed seed in a forked RNG, so validations compare
    like with like and do not move the training run's random stream (a resumed run then
    repeats an uninterrupted one exactly).
    """
    was_training = loss_fn.training
    loss_fn.eval()  # the model is a sub-module of its loss
    with forked_rng(next(loss_fn.parameters()).device):
        torch.manual_seed(seed)
        losses = loss_fn(batch)
    loss_fn.train(was_training)
    return {key: float(value) for key, value in losses.items()}


def _on_cpu(model: torch.nn.Module) -> torch.nn.Module:
    """``model`` itself on the CPU, else a copy there: the files a run writes load anywhere."""
    return model if next(model.parameters()).device.type == "cpu" else copy.deepcopy(model).cpu()


def _prepare_run(out: Path, config: SkillTrainingConfig, data_dir, resume: bool) -> bool:
    """Check the run folder ``out`` and write its ``config.json``; returns whether there is a
    checkpoint to continue from. As for ReSkill runs
    (:func:`reskill_rl.training.runs.prepare_run`): a folder with a checkpoint is continued
    (``resume``, same config) or refused, one without starts from the beginning and says so."""
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, not a run folder; choose another --out")
    config_path = out / CONFIG
    record = {"config": asdict(config), "data": str(Path(data_dir).resolve())}
    if (out / CHECKPOINT).is_file():
        if not resume:
            raise FileExistsError(
                f"{out} already holds a skill-training run; continue it by running the same "
                "`reskill train-skills` command with --resume, or choose another --out"
            )
        on_disk = json.loads(config_path.read_text())
        defaults = asdict(SkillTrainingConfig())  # runs from before a setting existed ran as its default
        on_disk["config"] = {**{key: defaults[key] for key in record["config"]}, **on_disk["config"]}
        if on_disk["config"] != record["config"]:
            differs = sorted(k for k in record["config"] if on_disk["config"].get(k) != record["config"][k])
            raise ValueError(
                f"{out} was trained with another config (differs in {differs}); resume with the one in "
                f"{config_path}, or choose another --out"
            )
        remove_stale_tmp(out)
        return True
    if config_path.is_file():
        print(
            f"{out} holds no checkpoint yet (its run stopped before the first one): starting from the beginning",
            file=sys.stderr,
        )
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


def _load_checkpoint(
    path: Path, model_class: type, model, optimizer, sampler: torch.Generator, state_dim: int, data_dir
) -> int:
    payload = load_weights_only(path, "skill-training checkpoint")
    check_state_size(model_class(**payload["config"]), state_dim, f"the dataset at {data_dir}")
    model.load_state_dict(payload["model"])
    optimizer.load_state_dict(payload["optimizer"])
    sampler.set_state(payload["sampler_state"])
    torch.set_rng_state(payload["torch_rng_state"])
    return int(payload["step"])
