"""``reskill bench``: a smoke test only; speeds and ratios are never asserted (they depend on the machine)."""

from __future__ import annotations

import json
import math

from reskill_rl.bench import STAGES
from reskill_rl.bench.runner import add_ceiling_ratios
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
    assert rows["offpolicy[sac]"]["unit"] == "updates/s" and rows["offpolicy[sac]"]["batch_size"] == 256
    assert math.isclose(rows["offpolicy[sac]"]["time_ratio"], 1 / rows["offpolicy[sac]"]["ratio"])
    assert result["meta"]["date"] and result["meta"]["cpus"] >= 1
    ceiling = rows["skill_env"]["ratio"] / rows["skill_env"]["ratio_same_actions_interleaved"]
    assert rows["train"]["ceiling"] == ceiling and rows["train"]["ratio_vs_ceiling"] == rows["train"]["ratio"] / ceiling
    table = capsys.readouterr().out
    assert "skill_env" in table and "of the zero-cost ceiling" in table


def test_bench_refuses_an_unknown_stage(capsys):
    assert main(["bench", "--stages", "env_raw,warp_drive"]) == 2
    assert "warp_drive" in capsys.readouterr().err


def test_a_train_row_is_read_against_the_zero_cost_ceiling_of_the_same_run():
    """The skill env at 0.70 of raw and 0.93 of its in-turn replay: a free skill env would reach
    0.70 / 0.93 of raw, and a 1-worker run at 0.57 of raw is 0.76 of that (issue 41's figures);
    without a ``skill_env`` row nothing is added."""
    rows = {
        "skill_env": {"ratio": 0.70, "ratio_same_actions_interleaved": 0.93},
        "train": {"ratio": 0.57},
        "train[workers=2]": {"ratio": 0.50},
        "collect": {"ratio": 0.9},
    }
    add_ceiling_ratios(rows)
    assert math.isclose(rows["train"]["ceiling"], 0.70 / 0.93)
    assert round(rows["train"]["ratio_vs_ceiling"], 2) == 0.76
    assert round(rows["train[workers=2]"]["ratio_vs_ceiling"], 2) == 0.66
    assert "ceiling" not in rows["collect"]
    assert add_ceiling_ratios({"train": {"ratio": 0.5}}) == {"train": {"ratio": 0.5}}


def test_the_plain_sac_baseline_learns_its_q_targets():
    """The baseline is a working SAC update, not an idle loop: on terminal transitions (target =
    reward) its Q-networks' error falls."""
    import torch

    from reskill_rl.bench.offpolicy import PlainSAC, random_transitions

    data = random_transitions(512)
    data["next", "terminated"] = torch.ones(512, 1, dtype=torch.bool)
    plain = PlainSAC(data, batch_size=256)
    x = torch.cat([plain.columns[0], plain.columns[1]], -1)

    def q_error():
        with torch.no_grad():
            return float(((plain.q[0](x) - plain.columns[3]) ** 2).mean())

    before = q_error()
    for _ in range(200):
        plain.update()
    assert q_error() < 0.8 * before
