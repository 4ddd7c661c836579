"""``reskill bench``: a smoke test only; speeds and ratios are never asserted (they depend on the machine)."""

from __future__ import annotations

import json
import math

from reskill_rl.bench import STAGES
from reskill_rl.cli import main


def test_quick_bench_produces_every_stage_and_valid_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    # the minimum: one round of each stage
    assert main(["bench", "--quick", "--budget-scale", "0", "--min-rounds", "1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    rows = result["stages"]
    assert {name.split("[")[0] for name in rows} == set(STAGES)
    for name, row in rows.items():
        for field in ("steps_per_s", "baseline_steps_per_s", "ratio"):
            assert isinstance(row[field], float) and math.isfinite(row[field]) and row[field] > 0, (name, field)
    assert {"ratio_same_actions", "ratio_same_actions_interleaved", "num_envs"} <= set(rows["skill_env"])
    assert rows["skill_env"]["replay_exact"]  # both same-actions baselines really replayed the same trajectories
    assert result["meta"]["date"] and result["meta"]["cpus"] >= 1
    assert "skill_env" in capsys.readouterr().out  # the table


def test_bench_refuses_an_unknown_stage(capsys):
    assert main(["bench", "--stages", "env_raw,warp_drive"]) == 2
    assert "warp_drive" in capsys.readouterr().err
