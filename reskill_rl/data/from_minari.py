"""Demonstrations from a Minari dataset (e.g. ``D4RL/kitchen/mixed-v2``) into this project's dataset
format (:mod:`reskill_rl.data.format`), so ``reskill train-skills`` reads them like collected ones.

Minari's own loader reads the episodes (``minari.load_dataset``, from ``MINARI_DATASETS_PATH``,
default ``~/.minari/datasets``); nothing here parses its files. Each episode becomes one
trajectory: ``states[t]`` is the episode's ``observation[t]`` (the observation before
``actions[t]``; Minari stores one more, the last), ``raw_actions`` the recorded actions and
``actions`` those clipped to ``[-1, 1]`` (what the env executes). Episodes shorter than
``min_length`` are dropped, as scripted ones are. ``success`` is whether the episode terminated
(its dataset's sub-tasks all done); ``reset_seed`` is -1 (Minari episodes are not replayed here).

The reskill env a dataset feeds is named by the dataset's env (:data:`MINARI_ENVS`) or given; its
state must be the observation alone (a layout without goal), as Franka Kitchen's is.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from reskill_rl.data.collect import build_manifest, env_action_dim, write_shard
from reskill_rl.data.episodes import Episode
from reskill_rl.data.format import MANIFEST, SHARDS
from reskill_rl.envs.registration import TASKS, env_class
from reskill_rl.files import write_json_atomic

MINARI_ENVS = {"FrankaKitchen-v1": "reskill/FrankaKitchen-v0"}
"""A Minari dataset's env id -> the reskill env whose state its observations are."""


def load_minari(dataset_id: str):
    """``minari.load_dataset(dataset_id)``, with a ``FileNotFoundError`` that says how to get it."""
    try:
        import minari
    except ImportError as error:
        raise ImportError("reading Minari datasets needs minari: pip install 'reskill_rl[kitchen]'") from error
    try:
        return minari.load_dataset(dataset_id)
    except FileNotFoundError as error:
        raise FileNotFoundError(
            f"the Minari dataset {dataset_id} is not on this machine ({error}); download it with "
            f"`minari download {dataset_id}`, or point MINARI_DATASETS_PATH at the folder that holds it"
        ) from None


def collect_from_minari(
    dataset_id: str, out: str | Path, env_id: str | None = None, min_length: int = 11, shard_size: int = 200
) -> dict:
    """Write the episodes of the local Minari dataset ``dataset_id`` to a dataset folder ``out``
    (shards of ``shard_size`` episodes and the manifest) and return its manifest.

    Args:
        env_id: the reskill env whose state the observations are; default :data:`MINARI_ENVS` of
            the dataset's env.
        min_length: shorter episodes are dropped (11: longer than the skill horizon H = 10).

    Raises:
        FileNotFoundError: the dataset is not downloaded (the message gives the command).
        FileExistsError: ``out`` is not empty.
        ValueError: no reskill env for the dataset's, or observations or actions of other sizes
            than that env's state and action (the message names both).
    """
    if min_length < 1 or shard_size < 1:
        raise ValueError(f"min_length and shard_size must be >= 1, got {min_length}, {shard_size}")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out} is not empty; choose another --out")
    dataset = load_minari(dataset_id)
    source = getattr(dataset.env_spec, "id", None)
    env_id = env_id or MINARI_ENVS.get(source)
    if env_id is None or env_id not in TASKS:
        raise ValueError(
            f"no reskill env for the Minari dataset {dataset_id} (recorded on {source}); "
            f"known: {MINARI_ENVS}; pass one of {list(TASKS)}"
        )
    layout = env_class(env_id).layout
    action_dim = int(np.prod(dataset.action_space.shape))
    expected = env_action_dim(env_id)
    if layout.goal_dim or action_dim != expected:
        raise ValueError(
            f"{env_id} takes states of the observation alone and actions of size {expected}; "
            f"{dataset_id} has actions of size {action_dim}"
            + (", and the env's state has a goal" if layout.goal_dim else "")
        )
    name = f"minari:{dataset_id}"
    config = {"env_id": env_id, "minari_dataset": dataset_id, "min_length": min_length, "shard_size": shard_size}
    (out / SHARDS).mkdir(parents=True, exist_ok=True)
    metas, kept, counts, started, index = [], [], _zero_counts(), time.perf_counter(), 0

    def flush() -> None:
        nonlocal kept, counts, started, index
        meta = {
            "index": index,
            **{k: counts[k] for k in ("attempted", "kept", "steps", "env_steps")},
            "unstable": 0,
            "seconds": time.perf_counter() - started,
            "controllers": {name: {k: counts[k] for k in ("attempted", "kept", "successes")}},
        }
        write_shard(out, index, kept, meta, layout.state_dim, action_dim)
        metas.append(meta)
        kept, counts, started, index = [], _zero_counts(), time.perf_counter(), index + 1

    for episode in dataset.iterate_episodes():
        states = np.asarray(episode.observations["observation"], dtype=np.float32)[:-1]
        if states.shape[-1] != layout.state_dim:
            raise ValueError(
                f"{dataset_id}: episode {episode.id} has observations of size {states.shape[-1]}, "
                f"but {env_id}'s state is {layout.state_dim}-d"
            )
        raw = np.asarray(episode.actions, dtype=np.float32).reshape(len(states), action_dim)
        success = bool(np.asarray(episode.terminations).any())
        counts["attempted"] += 1
        counts["env_steps"] += len(states)
        counts["successes"] += int(success)
        if len(states) >= min_length:
            kept.append((int(episode.id), 0, Episode(states, np.clip(raw, -1.0, 1.0), raw, success, reset_seed=-1)))
            counts["kept"] += 1
            counts["steps"] += len(states)
        if counts["attempted"] == shard_size:
            flush()
    if counts["attempted"] or not metas:
        flush()
    manifest = build_manifest(config, env_id, action_dim, [name], metas, len(metas))
    write_json_atomic(out / MANIFEST, manifest)
    return manifest


def _zero_counts() -> dict[str, int]:
    return {"attempted": 0, "kept": 0, "steps": 0, "env_steps": 0, "successes": 0}
