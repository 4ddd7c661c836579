"""Parallel, resumable collection of scripted demonstrations into a sharded dataset.

Episodes are numbered 0..N-1 and episode ``e`` draws everything (its env reset seed, which
controller runs it, its noise) from ``SeedSequence([seed, e])``, so the data does not depend on
how episodes are split among workers. Episodes are grouped in shards of ``shard_size``; each
worker process collects whole shards and writes each one atomically (a temporary folder renamed
when complete), so a run killed at any moment loses at most the shards in progress and
``resume=True`` collects only the missing ones.

On Franka Kitchen the one controller, ``kitchen``, runs the seven sub-tasks one after another in
an order drawn per episode (:func:`for_episode`), never with the task's target sequence as a run of
four, so no demonstration shows that sequence whole.

Workers are processes of the standard library's ``ProcessPoolExecutor`` running plain
gymnasium envs: a TorchRL collector would add its per-step TensorDict round trip (about 0.6 ms,
as long as the simulator step itself) to work that needs no tensors until a shard is written.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from functools import cache
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from reskill_rl.controllers import CONTROLLERS, Controller, make_controller
from reskill_rl.controllers.kitchen import KitchenSequenceController
from reskill_rl.controllers.noise import PerlinNoiseConfig
from reskill_rl.data.episodes import Episode, episode_rng, seeded_episode
from reskill_rl.data.format import (
    FORMAT_VERSION,
    MANIFEST,
    SHARD_META,
    SHARDS,
    file_sizes,
    read_manifest,
    shard_dir,
)
from reskill_rl.envs.registration import TASKS, env_class
from reskill_rl.files import remove_stale_tmp, write_json_atomic
from reskill_rl.folder_lock import LOCK_NAME, FolderLock


@dataclass(frozen=True)
class CollectConfig:
    """What a dataset is made of; two runs with equal configs make equal data.

    Attributes:
        env_id: a registered data-collection env, e.g. ``"reskill/FetchBlockSkills-v0"``.
        controllers: names from :data:`reskill_rl.controllers.CONTROLLERS`; each episode picks one
            uniformly (the reference's 50/50 push and pick-and-place for blocks; ``kitchen`` for
            Franka Kitchen's sub-task sequences).
        episodes: episodes attempted (the paper collects 40,000).
        seed: the run's seed.
        shard_size: episodes per shard (the unit of resumption).
        min_length: trajectories shorter than this are dropped; the paper keeps those longer
            than the skill horizon H = 10, so 11.
        noise: Perlin noise on the position actions, or ``None`` for clean controllers.
        controller_settings: per controller name, its constructor arguments, e.g.
            ``{"pick_place": {"max_lift": 0.1, "release_above_goal": True}}`` for the reference
            code's pick-and-place. Completed with every default on construction, so the manifest
            records the full setting of each controller used.
    """

    env_id: str
    controllers: tuple[str, ...]
    episodes: int
    seed: int = 0
    shard_size: int = 200
    min_length: int = 11
    noise: PerlinNoiseConfig | None = field(default_factory=PerlinNoiseConfig)
    controller_settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self):
        if self.env_id not in TASKS:
            raise ValueError(f"unknown env id {self.env_id!r}; known ids: {', '.join(TASKS)}")
        if not self.controllers:
            raise ValueError("at least one controller is needed")
        layout = env_class(self.env_id).layout
        for name in self.controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
            if CONTROLLERS[name].layout != layout:
                raise ValueError(
                    f"controller {name!r} reads the {CONTROLLERS[name].layout.name} state layout, "
                    f"but {self.env_id} has the {layout.name} layout"
                )
        unused = sorted(set(self.controller_settings) - set(self.controllers))
        if unused:
            raise ValueError(
                f"settings given for controllers {unused} that this dataset does not use ({list(self.controllers)})"
            )
        settings = {
            name: make_controller(name, **self.controller_settings.get(name, {})).settings()
            for name in self.controllers
        }
        object.__setattr__(self, "controller_settings", {name: value for name, value in settings.items() if value})
        for name, value, low in (
            ("episodes", self.episodes, 1),
            ("shard_size", self.shard_size, 1),
            ("min_length", self.min_length, 1),
        ):
            if not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")

    @property
    def num_shards(self) -> int:
        return -(-self.episodes // self.shard_size)

    def shard_episodes(self, index: int) -> range:
        return range(index * self.shard_size, min((index + 1) * self.shard_size, self.episodes))

    def to_dict(self) -> dict:
        config = asdict(self)
        config["controllers"] = list(self.controllers)
        return config

    @classmethod
    def from_dict(cls, config: dict) -> CollectConfig:
        noise = config.get("noise")
        return cls(
            **{
                **config,
                "controllers": tuple(config["controllers"]),
                "noise": PerlinNoiseConfig(**noise) if noise else None,
            }
        )


def collect(
    config: CollectConfig,
    out: str | Path,
    workers: int | None = 1,
    resume: bool = False,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
) -> dict:
    """Collect the dataset of ``config`` into ``out`` and return its manifest.

    ``backend="local"`` runs ``workers`` processes on this machine (``None``: one). ``"ray"``
    runs each shard as a Ray task (:func:`run_shard`, one CPU each) on the cluster at ``address``
    (or a local Ray sized to this machine, :func:`reskill_rl.ray_backend.connect`), at most
    ``workers`` at a time (``None``: as many as the cluster schedules); the tasks send their
    episodes back and this process writes the shards, so the nodes need no shared folder. The
    data for a seed is the same on either backend, whatever the number of workers.

    Raises:
        FileExistsError: ``out`` already holds a dataset and ``resume`` is False, or holds files
            that are not a dataset. Nothing there is touched.
        ValueError: ``out`` holds a dataset made with another config (the message lists what
            differs).
        RuntimeError: a worker process died, or on Ray a task failed (:class:`~reskill_rl.ray_backend.RayWorkerError`);
            the shards written so far are kept for ``resume``.

    A folder holding no finished shard (a run killed before its first) is collected from the
    start, ``resume`` or not, and a line on stderr says so.
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}; known: local, ray")
    if workers is None and backend == "local":
        workers = 1
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address names a Ray cluster: give it with --backend ray")
    if backend == "ray":
        from reskill_rl.ray_backend import check_address, import_ray

        import_ray()  # a missing Ray, or a bad address, is named before anything is written
        check_address(address)
    out = Path(out)
    with FolderLock(out, "dataset folder"):  # one writer, from before the manifest to the end
        _prepare(config, out, resume)
        done = {index: meta for index in range(config.num_shards) if (meta := _read_shard_meta(out, index))}
        todo = [index for index in range(config.num_shards) if index not in done]
        bar = tqdm(
            total=config.episodes,
            initial=sum(meta["attempted"] for meta in done.values()),
            desc=f"collect {config.env_id}",
            unit="ep",
            disable=not progress,
        )
        with bar:
            if backend == "ray":
                _collect_on_ray(config, out, todo, done, bar, workers, address)
            elif workers <= 1:
                for index in todo:
                    done[index] = collect_shard(config.to_dict(), str(out), index)
                    bar.update(done[index]["attempted"])
            else:
                context = get_context("spawn")  # fork would copy torch's thread pools into workers
                try:
                    with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker) as pool:
                        futures = [pool.submit(collect_shard, config.to_dict(), str(out), index) for index in todo]
                        for future in as_completed(futures):
                            meta = future.result()
                            done[meta["index"]] = meta
                            bar.update(meta["attempted"])
                except BrokenProcessPool as error:
                    raise RuntimeError(
                        f"a collection worker died ({error}); the {len(done)} shards written are kept: finish the "
                        "dataset by running the same `reskill collect` command with --resume"
                    ) from error
        manifest = _manifest(config, [done[index] for index in sorted(done)])
        write_json_atomic(out / MANIFEST, manifest)
        return manifest


def _ray_shard(config_dict: dict, index: int) -> tuple[list, dict]:
    """A Ray task: :func:`run_shard` in a worker with one torch thread."""
    _init_worker()
    return run_shard(config_dict, index)


def _collect_on_ray(
    config: CollectConfig, out: Path, todo: list[int], done: dict, bar, workers: int | None, address: str | None
) -> None:
    """Run the shards ``todo`` as Ray tasks, writing each one here as it arrives (into ``done``)."""
    from reskill_rl.ray_backend import RayWorkerError, connect, describe

    with connect(address) as ray:
        task = ray.remote(num_cpus=1, max_retries=2)(_ray_shard)
        config_dict, pending, queue = config.to_dict(), [], list(todo)
        try:
            while queue or pending:
                while queue and (workers is None or len(pending) < workers):
                    pending.append(task.remote(config_dict, queue.pop(0)))
                ready, pending = ray.wait(pending, num_returns=1)
                kept, meta = ray.get(ready[0])
                _write_scripted_shard(config_dict, out, kept, meta)
                done[meta["index"]] = meta
                bar.update(meta["attempted"])
        except ray.exceptions.RayError as error:  # a task raised, or its worker died past Ray's two retries
            for ref in pending:
                ray.cancel(ref, force=True)
            raise RayWorkerError(
                f"a Ray collection task failed ({describe(error)}); the {len(done)} shards written are kept: finish "
                "the dataset by running the same `reskill collect` command with --resume"
            ) from error


def _prepare(config: CollectConfig, out: Path, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, not a dataset folder; choose another --out")
    finished = sorted((out / SHARDS).glob("shard_*")) if out.is_dir() else []
    if (out / MANIFEST).exists() and finished:
        manifest = read_manifest(out)
        on_disk, asked = (
            CollectConfig.from_dict(manifest["config"]).to_dict(),
            config.to_dict(),
        )  # fills settings added since
        differs = sorted(k for k in set(on_disk) | set(asked) if on_disk.get(k) != asked.get(k))
        if differs:
            raise ValueError(
                f"{out} holds a dataset made with another config (differs in {differs}: "
                f"on disk {[on_disk.get(k) for k in differs]}, asked {[asked.get(k) for k in differs]}); "
                "choose another --out"
            )
        if not resume:
            state = "complete" if manifest["complete"] else f"{len(finished)}/{config.num_shards} shards"
            raise FileExistsError(
                f"{out} already holds a dataset ({state}); finish it by running the same "
                "`reskill collect` command with --resume, or choose another --out"
            )
    elif _only_leftovers(out):
        if out.is_dir() and any(entry.name != LOCK_NAME for entry in out.iterdir()):
            print(
                f"{out} holds no finished shard (its collection stopped before the first one): "
                "collecting from the start",
                file=sys.stderr,
            )
    else:
        raise FileExistsError(
            f"{out} is not empty and holds no {MANIFEST}: not a dataset folder, so nothing is written "
            "there; choose another --out"
        )
    (out / SHARDS).mkdir(parents=True, exist_ok=True)
    for stale in (out / SHARDS).glob(".tmp_*"):  # shards a killed run left half-written
        shutil.rmtree(stale)
    remove_stale_tmp(out)
    if not finished:
        write_json_atomic(out / MANIFEST, _manifest(config, []))


def _only_leftovers(out: Path) -> bool:
    """Whether ``out`` is missing or holds only what a collection killed before its first shard
    leaves: a manifest, ``*.tmp`` files and a ``shards/`` folder of half-written ``.tmp_*`` shards
    (and the lock file, this collection's own)."""
    if not out.exists():
        return True
    for entry in out.iterdir():
        if entry.name == SHARDS and entry.is_dir():
            if any(not shard.name.startswith(".tmp_") for shard in entry.iterdir()):
                return False
        elif entry.name not in (MANIFEST, LOCK_NAME) and not entry.name.endswith(".tmp"):
            return False
    return True


def _manifest(config: CollectConfig, shards: list[dict]) -> dict:
    return build_manifest(
        config.to_dict(), config.env_id, env_action_dim(config.env_id), config.controllers, shards, config.num_shards
    )


@cache
def env_action_dim(env_id: str) -> int:
    """Size of ``env_id``'s action (4 on the Fetch tasks, 9 on Franka Kitchen), read from the env."""
    import gymnasium as gym

    import reskill_rl  # noqa: F401  (registers the ids, in a fresh worker too)

    env = gym.make(env_id)
    try:
        return int(np.prod(env.action_space.shape))
    finally:
        env.close()


def build_manifest(
    config: dict, env_id: str, action_dim: int, controllers, shards: list[dict], num_shards: int
) -> dict:
    """A dataset's manifest: ``config`` (what made the data; its ``env_id`` names the state layout),
    the layout of ``env_id``, the counts summed over the written ``shards`` (their metadata) per
    source in ``controllers``, and whether all ``num_shards`` are written."""
    layout = env_class(env_id).layout
    totals = {"attempted": 0, "kept": 0, "steps": 0, "env_steps": 0, "unstable": 0, "seconds": 0.0}
    per_controller = {name: {"attempted": 0, "kept": 0, "successes": 0} for name in controllers}
    for meta in shards:
        for key in totals:
            totals[key] += meta.get(key, 0)  # "unstable": shards written before it was counted
        for name, counts in meta["controllers"].items():
            for key, value in counts.items():
                per_controller[name][key] += value
    return {
        "format_version": FORMAT_VERSION,
        "config": config,
        "layout": {"name": layout.name, "state_dim": layout.state_dim, "fields": layout.names()},
        "action_dim": action_dim,
        "complete": len(shards) == num_shards,
        "shards": [meta["index"] for meta in shards],
        "counts": {**totals, "controllers": per_controller},
        # "env_steps" counts dropped trajectories too; "unstable" the episodes cut by a simulator
        # blow-up (dropped); "seconds" is worker time summed over shards.
    }


def _read_shard_meta(out: Path, index: int) -> dict | None:
    path = shard_dir(out, index) / SHARD_META
    if not path.is_file():
        return None
    meta = json.loads(path.read_text())
    meta.pop("files")
    return meta


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)  # one simulator per core; torch only writes the shard


_ENVS: dict = {}


def collect_shard(config_dict: dict, out: str, index: int) -> dict:
    """Collect shard ``index`` and write it to ``out``; returns its metadata (counts)."""
    kept, meta = run_shard(config_dict, index)
    _write_scripted_shard(config_dict, out, kept, meta)
    return meta


def _write_scripted_shard(config_dict: dict, out: str | Path, kept: list, meta: dict) -> None:
    """Write the shard that :func:`run_shard` returned (``kept``, ``meta``) into ``out`` (:func:`write_shard`)."""
    env_id = config_dict["env_id"]
    write_shard(Path(out), meta["index"], kept, meta, env_class(env_id).layout.state_dim, env_action_dim(env_id))


def run_shard(config_dict: dict, index: int) -> tuple[list, dict]:
    """The episodes of shard ``index``, without writing them: ``(kept, meta)``, where ``kept``
    lists ``(episode_index, controller_choice, Episode)`` of the trajectories kept and ``meta``
    the shard's counts. Plain numpy and ints, so it travels back from a remote worker (Ray)."""
    import gymnasium as gym

    import reskill_rl  # noqa: F401  (registers the ids in a fresh worker)

    config = CollectConfig.from_dict(config_dict)
    if config.env_id not in _ENVS:
        _ENVS[config.env_id] = gym.make(config.env_id)
    env = _ENVS[config.env_id]
    controllers = [make_controller(name, **config.controller_settings.get(name, {})) for name in config.controllers]
    counts = {name: {"attempted": 0, "kept": 0, "successes": 0} for name in config.controllers}
    kept: list[tuple[int, int, Episode]] = []
    started, env_steps, unstable = time.perf_counter(), 0, 0
    episodes = config.shard_episodes(index)
    for episode_index in episodes:
        rng = episode_rng(config.seed, episode_index)
        choice = int(rng.integers(len(controllers)))
        episode = seeded_episode(env, for_episode(controllers[choice], rng), rng, config.noise, stop_on_success=True)
        env_steps += len(episode)
        name = config.controllers[choice]
        counts[name]["attempted"] += 1
        counts[name]["successes"] += int(episode.success)
        unstable += int(episode.unstable)
        if len(episode) >= config.min_length and not episode.unstable:
            counts[name]["kept"] += 1
            kept.append((episode_index, choice, episode))
    meta = {
        "index": index,
        "attempted": len(episodes),
        "kept": len(kept),
        "steps": sum(len(episode) for _, _, episode in kept),
        "env_steps": env_steps,
        "unstable": unstable,
        "seconds": time.perf_counter() - started,
        "controllers": counts,
    }
    return kept, meta


def for_episode(controller: Controller, rng: np.random.Generator) -> Controller:
    """The controller for one episode: the kitchen's sequence controller with a sub-task order drawn
    from the episode's ``rng`` (:func:`~reskill_rl.controllers.kitchen.draw_order`), any other as it is
    (and ``rng`` untouched, so the Fetch data stays what it was)."""
    if isinstance(controller, KitchenSequenceController):
        return controller.for_episode(rng)
    return controller


def write_shard(out: Path, index: int, kept: list, meta: dict, state_dim: int, action_dim: int) -> None:
    """Write shard ``index`` of the dataset at ``out`` atomically (a temporary folder renamed when
    whole): ``kept`` is ``(episode index, source index, Episode)`` per trajectory, ``meta`` its counts."""
    import torch
    from tensordict import TensorDict

    lengths = np.array([len(episode) for _, _, episode in kept], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)

    def stacked(attribute: str, width: int) -> torch.Tensor:
        if not kept:
            return torch.zeros(0, width)
        return torch.from_numpy(np.concatenate([getattr(episode, attribute) for _, _, episode in kept]))

    steps = TensorDict(
        states=stacked("states", state_dim),
        actions=stacked("actions", action_dim),
        raw_actions=stacked("raw_actions", action_dim),
        batch_size=[int(lengths.sum())],
    )
    trajectories = TensorDict(
        start=torch.from_numpy(starts),
        length=torch.from_numpy(lengths),
        controller=torch.tensor([choice for _, choice, _ in kept], dtype=torch.int64),
        success=torch.tensor([episode.success for _, _, episode in kept], dtype=torch.bool),
        episode=torch.tensor([episode_index for episode_index, _, _ in kept], dtype=torch.int64),
        reset_seed=torch.tensor([episode.reset_seed for _, _, episode in kept], dtype=torch.int64),
        batch_size=[len(kept)],
    )
    final = shard_dir(out, index)
    tmp = final.parent / f".tmp_{final.name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        TensorDict(steps=steps, trajectories=trajectories).memmap(tmp)
        write_json_atomic(tmp / SHARD_META, {**meta, "files": file_sizes(tmp)})
        tmp.rename(final)
    except BaseException as error:  # a full disk: nothing half-written stays
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(error, OSError):
            raise OSError(error.errno, f"cannot write the shard {final}: {error.strerror or error}") from error
        raise
