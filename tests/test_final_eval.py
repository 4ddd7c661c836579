"""The final evaluation (``evaluation.final_evaluation``): its seeds lie apart from training's and the
periodic evaluations', every recipe's summary records it, and ``reskill evaluate --final`` on a
finished run writes the same numbers without touching its metrics or checkpoint."""

import hashlib
import json
import math
from types import SimpleNamespace

import pytest
import torch
from run_files import checkpoint_digest
from test_baselines import TINY_ALGO as BASELINES_TINY_ALGO

from reskill_rl.cli import main
from reskill_rl.envs.fetch_base import FetchTaskEnv
from reskill_rl.training import evaluation, runs
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET, FINAL_EVAL_SEED_OFFSET
from reskill_rl.training.runs import RunFolder

TINY = {"env_steps": 400, "num_envs": 2, "eval_every": 200, "eval_episodes": 2, "checkpoint_every": 200}
TINY_ALGO = {  # tests/test_baselines.py's tiny settings, and tests/test_agent.py's tiny_config for ReSkill
    "reskill": {"skills_per_batch": 20, "env": {"horizon": 50}, "workers": 1},
    **BASELINES_TINY_ALGO,
}
FINAL_EPISODES = 3


def test_final_seeds_share_none_with_training_or_the_periodic_evaluations():
    """Interval arithmetic over realistic ranges, across runs of other seeds too. Training envs are
    seeded ``seed + env_steps`` after a resume (:attr:`RunFolder.episode_seed`, checked below),
    ``+ 1000 * rank`` per ReSkill collector worker and ``+ i`` per sub-env; periodic evaluations
    ``seed + EVAL_SEED_OFFSET + i``; the final one ``seed + FINAL_EVAL_SEED_OFFSET + i``."""
    folder = SimpleNamespace(config=SimpleNamespace(seed=7), progress={"env_steps": 123_456}, resume=True)
    assert RunFolder.episode_seed.fget(folder) == 7 + 123_456
    folder.resume = False
    assert RunFolder.episode_seed.fget(folder) == 7

    seeds = range(100)
    max_env_steps = 100_000_000  # a resume at any step count up to 100x the Figure 5 budgets (1M)
    max_rank, max_num_envs = 255, 1024
    max_eval_episodes, max_final_episodes = 1_000, 100_000

    def training(s):
        return s, s + max_env_steps + 1000 * max_rank + max_num_envs - 1

    def periodic(s):
        return s + EVAL_SEED_OFFSET, s + EVAL_SEED_OFFSET + max_eval_episodes - 1

    def final(s):
        return s + FINAL_EVAL_SEED_OFFSET, s + FINAL_EVAL_SEED_OFFSET + max_final_episodes - 1

    def overlap(a, b):
        return a[0] <= b[1] and b[0] <= a[1]

    for s in seeds:
        for other in seeds:
            assert not overlap(final(s), training(other)), (s, other)
            assert not overlap(final(s), periodic(other)), (s, other)
    assert final(max(seeds))[1] < 2**31 - 1  # within int32, for any seeding backend


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("algo", list(TINY_ALGO))
def test_every_recipe_ends_with_a_final_evaluation_that_evaluate_final_repeats(tmp_path, monkeypatch, capsys, algo):
    """A tiny run's summary holds ``final_eval`` of the asked count, on seeds no training or periodic
    episode used, computed after the checkpoint and metrics were written and under a forked torch
    RNG; ``reskill evaluate --final`` then writes the same numbers and leaves both files as they are."""
    run = tmp_path / "run"
    settings = tmp_path / "tiny.yaml"
    settings.write_text(json.dumps({**TINY, **TINY_ALGO[algo], "final_eval_episodes": FINAL_EPISODES}))
    seeds = {"before": set(), "final": set()}
    phase = ["before"]
    reset = FetchTaskEnv.reset

    def recording_reset(env, *, seed=None, options=None):
        if seed is not None:
            seeds[phase[0]].add(int(seed))
        return reset(env, seed=seed, options=options)

    monkeypatch.setattr(FetchTaskEnv, "reset", recording_reset)
    real = evaluation.final_evaluation
    seen = {}

    def watched(*args, **kwargs):
        seen["files"] = digest(run / "metrics.csv"), checkpoint_digest(run)
        rng = torch.get_rng_state()
        phase[0] = "final"
        try:
            return real(*args, **kwargs)
        finally:
            phase[0] = "before"
            seen["rng_kept"] = torch.equal(rng, torch.get_rng_state())

    monkeypatch.setattr(runs, "final_evaluation", watched)
    argv = ["train", "--algo", algo, "--task", "slippery_push", "--out", str(run), "--config", str(settings)]
    assert main(argv) == 0
    summary = json.loads((run / "summary.json").read_text())
    final = summary["final_eval"]
    assert set(final) == {"episodes", "success_rate", "stderr", "episode_return", "seed", "env_steps"}
    assert final["episodes"] == FINAL_EPISODES and final["env_steps"] == 400 == summary["env_steps"]
    p = final["success_rate"]
    assert (p * FINAL_EPISODES).is_integer() and final["stderr"] == pytest.approx(
        math.sqrt(p * (1 - p) / FINAL_EPISODES)
    )
    first = summary["seed"] + FINAL_EVAL_SEED_OFFSET
    assert final["seed"] == first
    window = set(range(first, first + FINAL_EPISODES))
    assert window <= seeds["final"] and not window & seeds["before"]
    assert EVAL_SEED_OFFSET in seeds["before"] and summary["seed"] in seeds["before"]  # both were recorded
    files = digest(run / "metrics.csv"), checkpoint_digest(run)
    assert seen["files"] == files and seen["rng_kept"]

    # a run that ended before final evaluations: --final adds the same numbers, nothing else changes
    del summary["final_eval"]
    (run / "summary.json").write_text(json.dumps(summary))
    monkeypatch.setattr(runs, "final_evaluation", real)
    capsys.readouterr()
    assert main(["evaluate", str(run), "--final", "--episodes", str(FINAL_EPISODES)]) == 0
    assert "final evaluation: success" in capsys.readouterr().out
    assert json.loads((run / "summary.json").read_text()) == {**summary, "final_eval": final}
    assert (digest(run / "metrics.csv"), checkpoint_digest(run)) == files


def test_evaluate_final_refuses_a_run_without_summary_or_checkpoint(tmp_path, capsys):
    (tmp_path / "config.json").write_text("{}")
    assert main(["evaluate", str(tmp_path), "--final"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a finished run (no summary.json or checkpoint/)" in err
    (tmp_path / "summary.json").write_text("{}")
    assert main(["evaluate", str(tmp_path), "--final"]) == 2
    assert "not a finished run (no checkpoint/)" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path), "--final", "--seed", "3"]) == 2
    assert "drop --seed" in capsys.readouterr().err
