"""rliable's aggregates on final success rates, against hand-computed values, and in ``reskill compare``."""

import json

import pytest

from reskill_rl.analysis.statistics import final_statistics, format_statistics, task_statistics
from reskill_rl.cli import main
from reskill_rl.cli.recipes import config_for

pytest.importorskip("rliable", reason="the analysis extra: pip install -e '.[analysis]'")


def test_iqm_mean_and_probability_of_improvement_equal_hand_computed_values():
    """Five seeds: the IQM drops the best and the worst (a quarter of 5 rounds to 1 each side):
    mean(0.5, 0.6, 0.9) = 0.6667; the mean is 0.6; ReSkill [1, 1, 0.9, 0.8, 0.7] beats PPO's
    [0, 0.5, 0.6, 0.9, 1.0] in P(X > Y) + P(X = Y) / 2 over the 25 pairs: each 1 beats 4 and ties
    1, 0.9 beats 3 and ties 1, 0.8 and 0.7 beat 3: (2 * 4.5 + 3.5 + 3 + 3) / 25 = 0.74."""
    rows = {
        r["method"]: r
        for r in task_statistics({"reskill": [1, 1, 0.9, 0.8, 0.7], "ppo": [0, 0.5, 0.6, 0.9, 1.0]}, reps=2_000)
    }
    ppo, reskill = rows["ppo"], rows["reskill"]
    assert ppo["iqm"] == pytest.approx(2.0 / 3.0) and ppo["mean"] == pytest.approx(0.6)
    assert reskill["iqm"] == pytest.approx(0.9) and reskill["p_improvement"] is None
    assert ppo["p_improvement"] == pytest.approx(18.5 / 25)
    for row in rows.values():  # the intervals contain their point estimates, within the scores' range
        low, high = row["iqm_ci"]
        assert 0.0 <= low <= row["iqm"] <= high <= 1.0
    low, high = ppo["p_improvement_ci"]
    assert low <= ppo["p_improvement"] <= high


def test_the_bootstrap_is_seeded():
    scores = {"reskill": [0.2, 0.9, 0.4], "sac": [0.0, 0.3, 0.1]}
    assert task_statistics(scores, reps=500, seed=3) == task_statistics(scores, reps=500, seed=3)


def test_a_method_with_a_run_lacking_a_final_evaluation_is_left_out_and_named(tmp_path):
    runs = {}
    for method, finals in (("reskill", [0.9, 0.8]), ("ppo", [0.1, None])):
        for seed, final in enumerate(finals):
            run = tmp_path / method / f"seed{seed}"
            run.mkdir(parents=True)
            summary = {} if final is None else {"final_eval": {"episodes": 100, "success_rate": final}}
            (run / "summary.json").write_text(json.dumps(summary))
            runs.setdefault("slippery_push", {}).setdefault(method, []).append(run)
    rows, scores, left_out = final_statistics(runs, reps=200)
    assert left_out == ["slippery_push/ppo"] and list(scores["slippery_push"]) == ["reskill"]
    assert "| slippery_push | reskill | 2 | 0.85 " in format_statistics(rows)


def test_compare_writes_the_statistics_and_the_performance_profile(tmp_path):
    for method, finals in (("ppo", [0.1, 0.3]), ("reskill", [0.9, 1.0])):
        for seed, final in enumerate(finals):
            run = tmp_path / "runs" / method / f"seed{seed}"
            run.mkdir(parents=True)
            config = config_for(method, "slippery_push", seed=seed, env_steps=20_000).to_dict()
            (run / "config.json").write_text(json.dumps(config))
            (run / "metrics.csv").write_text(f"env_steps,success_rate,episode_return\n0,0.0,0.0\n20000,{final},1.0\n")
            summary = {"env_steps": 20_000, "final_eval": {"episodes": 100, "success_rate": final, "env_steps": 20_000}}
            (run / "summary.json").write_text(json.dumps(summary))
    out = tmp_path / "figure5.png"
    assert main(["compare", str(tmp_path / "runs"), "--out", str(out), "--bootstrap-reps", "100"]) == 0
    table = out.with_suffix(".md").read_text()
    assert "P(reskill > method)" in table and "| slippery_push | ppo | 2 | 0.20 (0.10-0.30) | 0.20 | 1.00" in table
    assert (tmp_path / "figure5_profile.png").stat().st_size > 1000
    assert "| slippery_push | reskill | 2 | 0.95 (0.90-1.00) | 0.95 | - | 20k |" in table


def test_without_the_reference_method_there_is_no_probability_of_improvement():
    rows = task_statistics({"ppo": [0.1, 0.3], "ppo_huber": [0.2]}, reps=100)
    assert [row["p_improvement"] for row in rows] == [None, None]
    assert rows[0]["iqm"] == pytest.approx(0.2) and rows[1]["iqm_ci"] == (0.2, 0.2)
