"""The Ray backend (reskill_rl.ray_backend): collection on a local 2-CPU Ray gives the local data.

One local Ray for the module (a start costs seconds); skipped only when Ray is not importable
(``pip install -e ".[ray]"``; the dev extra installs it, so CI runs these).
"""

from __future__ import annotations

import json
import shutil
import sys

import pytest
import torch

from reskill_rl.data import CollectConfig, SkillDataset, collect
from reskill_rl.data.format import MANIFEST, shard_dir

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
    ray = pytest.importorskip("ray", reason='Ray is not installed: pip install -e ".[ray]"')
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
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
    argv = ["collect", "--env", BLOCK, "--controllers", "push,pick_place", "--episodes", "48", "--shard-size", "12",
            "--seed", "11", "--out", str(tmp_path / "cli"), "--backend", "ray"]
    assert main(argv) == 0
    assert "trajectories kept" in capsys.readouterr().out
    same_dataset(out, tmp_path / "cli")


def test_missing_ray_is_named_in_one_line(monkeypatch, tmp_path, capsys):
    from reskill_rl.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    argv = ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "4", "--out", str(tmp_path / "x"),
            "--backend", "ray"]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install -e ".[ray]"' in err
    assert not (tmp_path / "x").exists()  # nothing written


def test_unreachable_address_is_named_in_one_line(tmp_path, capsys):
    pytest.importorskip("ray", reason='Ray is not installed: pip install -e ".[ray]"')
    from reskill_rl.cli import main

    base = ["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "4", "--backend", "ray"]
    assert main([*base, "--out", str(tmp_path / "x"), "--address", "127.0.0.1:9"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot reach the Ray cluster at 127.0.0.1:9" in err
    assert main([*base, "--out", str(tmp_path / "y"), "--address", "nonsense"]) == 1
    assert "is not host:port" in capsys.readouterr().err
    assert main(["collect", "--env", BLOCK, "--controllers", "push", "--episodes", "4", "--out", str(tmp_path / "z"),
                 "--address", "127.0.0.1:9"]) == 2  # --address without --backend ray
