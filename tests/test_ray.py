"""The Ray backend (reskill_rl.ray_backend): collection on a local 2-CPU Ray gives the local data;
training through TorchRL's RayCollector writes its run and keeps the remote workers' weights synced.

One local Ray for the module (a start costs seconds, each remote collector a process importing
torch); skipped only when Ray is not importable (``pip install -e ".[ray]"``; the dev extra
installs it, so CI runs these). Nothing here waits on a clock: the tests that build collectors
take up to a minute each on a heavily loaded 2-core machine, and only pytest-timeout bounds them.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import sys

import pytest
import torch

from reskill_rl.data import CollectConfig, SkillDataset, collect
from reskill_rl.data.format import MANIFEST, shard_dir
from reskill_rl.training.checkpoints import has_checkpoint

BLOCK = "reskill/FetchBlockSkills-v0"


def small_config(**changes) -> CollectConfig:
    values = dict(env_id=BLOCK, controllers=("push", "pick_place"), episodes=48, shard_size=12, seed=11)
    values.update(changes)
    return CollectConfig(**values)


def timeless(manifest: dict) -> dict:
    return {**manifest, "counts": {k: v for k, v in manifest["counts"].items() if k != "seconds"}}


def same_dataset(a, b) -> None:
    da, db = SkillDataset(a), SkillDataset(b)
    for key in ("states", "actions", "raw_actions"):
        assert torch.equal(da.steps[key], db.steps[key]), key
    for key in ("start", "length", "controller", "success", "episode", "reset_seed"):
        assert torch.equal(da.trajectories[key], db.trajectories[key]), key


@pytest.fixture(scope="module")
def ray_local():
    """A new local Ray of 2 CPUs (``address="local"``: never a cluster that a `ray start` left on
    the machine; two copies of this file run at once, each on its own), its workers not niced (as
    :func:`reskill_rl.ray_backend.connect` starts one), a small object store, no dashboard."""
    ray = pytest.importorskip("ray", reason='Ray is not installed: pip install -e ".[ray]"')
    from reskill_rl.ray_backend import LOCAL_SYSTEM_CONFIG

    ray.init(
        address="local",
        num_cpus=2,
        object_store_memory=128 * 2**20,
        include_dashboard=False,
        log_to_driver=False,
        _system_config=LOCAL_SYSTEM_CONFIG,
    )
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def local_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "local"
    return out, collect(small_config(), out, workers=1, progress=False)


@pytest.mark.parametrize("workers", [None, 1])
def test_ray_collection_gives_the_local_dataset(ray_local, local_dataset, tmp_path, workers):
    out, manifest = local_dataset
    on_ray = collect(small_config(), tmp_path / "ray", workers=workers, progress=False, backend="ray")
    assert timeless(on_ray) == timeless(manifest) and on_ray["complete"]
    same_dataset(out, tmp_path / "ray")


def test_ray_resumes_a_killed_local_run(ray_local, local_dataset, tmp_path):
    out, manifest = local_dataset
    killed = tmp_path / "killed"
    shutil.copytree(out, killed)
    shutil.rmtree(shard_dir(killed, 2))
    stale = json.loads((killed / MANIFEST).read_text())
    stale.update(complete=False, shards=[0, 1, 3])
    (killed / MANIFEST).write_text(json.dumps(stale))
    resumed = collect(small_config(), killed, resume=True, progress=False, backend="ray", workers=None)
    assert timeless(resumed) == timeless(manifest)
    same_dataset(out, killed)


def test_collect_command_on_ray(ray_local, local_dataset, tmp_path, capsys):
    from reskill_rl.cli import main

    out, _ = local_dataset
    argv = [
        "collect",
        "--env",
        BLOCK,
        "--controllers",
        "push,pick_place",
        "--episodes",
        "48",
        "--shard-size",
        "12",
        "--seed",
        "11",
        "--out",
        str(tmp_path / "cli"),
        "--backend",
        "ray",
    ]
    assert main(argv) == 0
    assert "trajectories kept" in capsys.readouterr().out
    same_dataset(out, tmp_path / "cli")


def test_a_failed_ray_task_is_named_and_the_dataset_resumes(ray_local, local_dataset, tmp_path, monkeypatch):
    from reskill_rl.ray_backend import RayWorkerError

    def failing_shard(config_dict, index):  # pickled by value: what the Ray workers run
        if index == 2:
            raise OSError("disk on fire")
        from reskill_rl.data.collect import _ray_shard

        return _ray_shard(config_dict, index)

    out, manifest = local_dataset
    collect_module = importlib.import_module(
        "reskill_rl.data.collect"
    )  # the module (the package's `collect` is the function)
    monkeypatch.setattr(collect_module, "_ray_shard", failing_shard)
    with pytest.raises(RayWorkerError, match=r"a Ray collection task failed \(OSError: disk on fire\).*--resume"):
        collect(small_config(), tmp_path / "ray", workers=1, progress=False, backend="ray")
    monkeypatch.undo()
    resumed = collect(small_config(), tmp_path / "ray", resume=True, progress=False, backend="ray", workers=None)
    assert timeless(resumed) == timeless(manifest)
    same_dataset(out, tmp_path / "ray")


def test_missing_ray_is_named_in_one_line(monkeypatch, tmp_path, capsys):
    from reskill_rl.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    argv = [
        "collect",
        "--env",
        BLOCK,
        "--controllers",
        "push",
        "--episodes",
        "4",
        "--out",
        str(tmp_path / "x"),
        "--backend",
        "ray",
    ]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install -e ".[ray]"' in err
    assert not (tmp_path / "x").exists()  # nothing written
    assert (
        main(
            [
                "train",
                "--task",
                "slippery_push",
                "--out",
                str(tmp_path / "run"),
                "--backend",
                "ray",
                "--collectors",
                "2",
                "--env-steps",
                "100",
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install -e ".[ray]"' in err
    assert not (tmp_path / "run").exists()


def test_the_baselines_refuse_backend_ray_in_one_line(tmp_path, capsys):
    from reskill_rl.cli import main

    assert (
        main(["train", "--algo", "ppo", "--task", "slippery_push", "--out", str(tmp_path / "run"), "--backend", "ray"])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ReSkill recipes only (reskill, reskill_no_residual, reskill_no_prior)" in err
    assert not (tmp_path / "run").exists()


def test_unreachable_address_is_named_in_one_line(tmp_path, capsys):
    pytest.importorskip("ray", reason='Ray is not installed: pip install -e ".[ray]"')
    from reskill_rl.cli import main

    base = ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "4", "--backend", "ray"]
    assert main([*base, "--out", str(tmp_path / "x"), "--address", "127.0.0.1:9"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot reach the Ray cluster at 127.0.0.1:9" in err
    assert main([*base, "--out", str(tmp_path / "y"), "--address", "nonsense"]) == 1
    assert "is not host:port" in capsys.readouterr().err
    assert (
        main(
            [
                "collect",
                "--env",
                BLOCK,
                "--controllers",
                "push",
                "--episodes",
                "4",
                "--out",
                str(tmp_path / "z"),
                "--address",
                "127.0.0.1:9",
            ]
        )
        == 2
    )  # --address without --backend ray
    capsys.readouterr()
    assert (
        main(
            [
                "train",
                "--task",
                "slippery_push",
                "--out",
                str(tmp_path / "run"),
                "--backend",
                "ray",
                "--address",
                "127.0.0.1:9",
            ]
        )
        == 1
    )
    assert "cannot reach the Ray cluster at 127.0.0.1:9" in capsys.readouterr().err
    assert not (tmp_path / "run").exists() and "RAY_ADDRESS" not in os.environ


def test_reskill_train_command_on_ray_writes_its_metrics(ray_local, tmp_path, capsys):
    """`reskill train --backend ray --collectors 2` on a tiny budget: metrics from the first
    evaluation to the last step, a checkpoint, and backend ray in the run's config and summary."""
    import csv

    from reskill_rl.cli import main

    overlay = tmp_path / "tiny.yaml"
    overlay.write_text(
        "num_envs: 2\nskills_per_batch: 8\neval_every: 80\neval_episodes: 2\nfinal_eval_episodes: 2\n"
        "checkpoint_every: 160\n"
    )
    run = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--task",
                "slippery_push",
                "--out",
                str(run),
                "--backend",
                "ray",
                "--collectors",
                "2",
                "--env-steps",
                "160",
                "--seed",
                "3",
                "--config",
                str(overlay),
            ]
        )
        == 0
    )
    assert "run folder" in capsys.readouterr().out
    summary = json.loads((run / "summary.json").read_text())
    assert (
        summary["env_steps"] >= 160
        and summary["backend"] == "ray"
        and summary["workers"] == 2
        and summary["updates"] >= 2
    )
    assert json.loads((run / "config.json").read_text())["backend"] == "ray"
    with open(run / "metrics.csv") as metrics:
        rows = list(csv.DictReader(metrics))
    assert int(rows[0]["env_steps"]) == 0 and int(rows[-1]["env_steps"]) == summary["env_steps"] and len(rows) >= 3
    assert has_checkpoint(run)


def test_remote_workers_run_the_synced_residual_and_a_dead_one_is_named(ray_local):
    """The residual each remote worker's skill env calls (``env.residual``, read from the worker's
    collector policy) gives the trainer's outputs, before and after a weight update; then a killed
    worker stops the batches with one line (:func:`reskill_rl.ray_backend.named_failures`)."""
    from reskill_rl.ray_backend import RayWorkerError, named_failures
    from reskill_rl.training.reskill import Agent, check_inputs, make_collector
    from reskill_rl.training.reskill_config import ReSkillConfig

    torch.manual_seed(0)
    config = ReSkillConfig.for_task("slippery_push", workers=2, num_envs=2, skills_per_batch=8, backend="ray", seed=3)
    skill_model = check_inputs(config)
    agent = Agent(skill_model, config)
    collector = make_collector(config, skill_model, agent, total_skills=24)
    try:
        generator = torch.Generator().manual_seed(0)
        inputs = (
            torch.randn(5, skill_model.state_dim, generator=generator),
            torch.randn(5, skill_model.z_dim, generator=generator),
            torch.randn(5, skill_model.action_dim, generator=generator),
        )

        def outputs(residual):
            with torch.no_grad():
                return residual(*inputs)[0]

        batches = named_failures(collector, "a Ray collector worker", "resume the run")
        assert next(batches).shape[0] == 2  # one share per worker; they have stepped with the policy they were sent
        before = [outputs(residual) for residual in collector.get_distant_attr("env.residual")]
        for remote in before:
            torch.testing.assert_close(remote, outputs(agent.residual))
        with torch.no_grad():
            for parameter in agent.residual.parameters():
                parameter.add_(0.3)
        collector.update_policy_weights_()
        after = [outputs(residual) for residual in collector.get_distant_attr("env.residual")]
        for old, new in zip(before, after, strict=True):
            assert not torch.allclose(old, new)
            torch.testing.assert_close(new, outputs(agent.residual))

        ray_local.kill(collector.remote_collectors[0])
        with pytest.raises(
            RayWorkerError, match=r"^a Ray collector worker failed \(Actor.*Error: .*\); resume the run$"
        ):
            next(batches)
    finally:
        collector.shutdown()
