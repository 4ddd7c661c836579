"""The results store (``benchmarks/results``) stays small and readable: its size, what a run folder
holds, the ``scalars.csv`` writer, and the slimming that converts an older run folder."""

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from reskill_rl.analysis.learning_curves import TRAIN_SUCCESS, read_metrics
from reskill_rl.analysis.results import first_rewarded_episode
from reskill_rl.analysis.results_store import (
    CHECKPOINTS,
    HEADLINE,
    MAX_BYTES,
    RATES,
    STORE_FILES,
    allowed,
    awaits_final_eval,
    decimal_summary,
    slim_run,
    store_bytes,
    store_files,
)
from reskill_rl.training.checkpoints import has_checkpoint
from reskill_rl.training.run_logger import SCALARS, RunLogger, ScalarsLogger, decimal, read_scalars

STORE = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
RUN = re.compile(r"[^/]+/[^/]+/seed\d+")
CHECKPOINT = "checkpoint.pt"
"""The checkpoint of the run folders :func:`old_run` makes (format 1: one file)."""


def run_entry(relative: str) -> tuple[str, str] | None:
    """``(run folder, its entry)`` of a path under the store (``slippery_push/block/seed0/checkpoint/
    manifest.json`` -> ``("slippery_push/block/seed0", "checkpoint")``), ``None`` outside a run folder."""
    parts = relative.split("/")
    folder = "/".join(parts[:3])
    return (folder, parts[3]) if len(parts) > 3 and RUN.fullmatch(folder) else None


@pytest.fixture(scope="module")
def stored() -> list[Path]:
    if not STORE.is_dir():
        pytest.skip("no benchmarks/results here (an installed package)")
    return store_files(STORE)


# -- the store in the tree ----------------------------------------------------------------------------
def test_the_store_takes_at_most_20_mb_in_the_tree(stored):
    """The checkpoints of runs still awaiting their final evaluation are not counted: they leave
    the store as soon as it is read from them (the folder test below then refuses them)."""
    awaiting = 0
    for path in stored:
        entry = run_entry(path.relative_to(STORE).as_posix())
        if entry and entry[1] in CHECKPOINTS and awaits_final_eval(STORE / entry[0]):
            awaiting += path.stat().st_size
    size = store_bytes(STORE) - awaiting
    assert size <= MAX_BYTES, (
        f"benchmarks/results takes {size / 1e6:.1f} MB (tracked and untracked files, git-ignored ones left "
        f"out), more than {MAX_BYTES / 1e6:.0f} MB: slim it (python benchmarks/slim_results.py)"
    )


def test_a_stored_run_folder_holds_its_four_files_and_a_checkpoint_only_where_needed(stored):
    """Config, metrics, summary and scalars; a checkpoint only for a headline run, an
    unfinished one (no ``summary.json``: the next session resumes it) or one awaiting its final
    evaluation; nothing else in the store but ``scripted.json``."""
    runs: dict[Path, set[str]] = {}
    stray = []
    for path in stored:
        relative = path.relative_to(STORE).as_posix()
        entry = run_entry(relative)
        if entry:
            runs.setdefault(STORE / entry[0], set()).add(entry[1])
        elif relative != "scripted.json":
            stray.append(relative)
    assert not stray, f"files outside a run folder (or below one): {stray[:10]}"
    assert runs
    wrong = {
        folder.relative_to(STORE).as_posix(): sorted(names - allowed(folder))
        for folder, names in runs.items()
        if names - allowed(folder)
    }
    assert not wrong, f"run folders holding more than {list(STORE_FILES)} (and a needed checkpoint): {wrong}"
    missing = {
        folder.relative_to(STORE).as_posix(): sorted({"config.json", "metrics.csv", SCALARS} - names)
        for folder, names in runs.items()
        if {"config.json", "metrics.csv", SCALARS} - names
    }
    assert not missing, f"run folders without their files: {missing}"
    assert all(has_checkpoint(STORE / name) for name in HEADLINE), "a headline run lost its checkpoint"


# -- the writer -----------------------------------------------------------------------------------------
def test_the_scalars_writer_round_trips_float32_values_as_short_decimals(tmp_path):
    values = np.float32([0.9, 0.05, -0.0123, 32.48637, 1e-7, 1e30, 0.0, -5.0, 2.0 / 3.0, 123456.79])
    values = np.concatenate([values, np.random.default_rng(0).standard_normal(200).astype(np.float32) * 1e3])
    logger = ScalarsLogger("run", tmp_path)
    for i, value in enumerate(values):
        logger.log_metrics({"hl/x": float(value), "train/y": float(value) * 2}, step=4000 * (i + 1))
    text = (tmp_path / SCALARS).read_text()
    assert text.startswith("env_steps,key,value\n4000,hl/x,0.9\n4000,train/y,1.8\n"), text[:80]
    steps, read = read_scalars(tmp_path)["hl/x"]
    assert list(steps) == [4000 * (i + 1) for i in range(len(values))]
    assert np.array_equal(np.float32(read), values)
    assert np.array_equal(np.float32(read_scalars(tmp_path)["train/y"][1]), np.float32(values.astype(float) * 2))
    assert max(len(line.split(",")[2]) for line in text.splitlines()[1:]) <= 15  # no float64 tails

    log = RunLogger(tmp_path / "run", "csv", exp_name="run")
    log.row({"env_steps": 0, "success_rate": 0.8999999761581421, "episode_return": 6.550000190734863, "n": 3})
    assert (tmp_path / "run" / "metrics.csv").read_text() == "env_steps,success_rate,episode_return,n\n0,0.9,6.55,3\n"
    assert read_metrics(tmp_path / "run")["success_rate"].astype(np.float32)[0] == np.float32(0.9)


def test_a_torn_last_line_of_scalars_csv_is_dropped_on_resume(tmp_path, capsys):
    log = RunLogger(tmp_path, "csv", exp_name="run")
    for step in (200, 400, 600):
        log.scalars({"hl/loss": step / 1000, "eval/success_rate": 0.5}, step)
    with (tmp_path / SCALARS).open("a") as handle:
        handle.write("800,hl/lo")  # a crash in the middle of a write
    resumed = RunLogger(tmp_path, "csv", exp_name="run")
    resumed.trim("env_steps", 400)  # the checkpoint was at 400
    assert f"{tmp_path / SCALARS}: dropped its last line '800,hl/lo', cut off mid-write" in capsys.readouterr().err
    resumed.scalars({"hl/loss": 0.6}, 600)
    assert (tmp_path / SCALARS).read_text() == (
        "env_steps,key,value\n200,hl/loss,0.2\n200,eval/success_rate,0.5\n"
        "400,hl/loss,0.4\n400,eval/success_rate,0.5\n600,hl/loss,0.6\n"
    )


# -- converting an older run folder ---------------------------------------------------------------------
NOISY_METRICS = """env_steps,success_rate,episode_return,residual_weight,wall_time_s
0,0.0,6.550000190734863,0.0474258731775668,0.0
20000,0.05000000074505806,2.3499999046325684,0.9525741268224333,73.02
40000,0.8999999761581421,10.0,0.9999,150.5
"""


def old_run(run_dir: Path, finished: bool = True) -> Path:
    """A run folder as TorchRL's CSV logger left it: one ``step,value`` file per scalar under
    ``logs/<exp>/scalars/``, float32 values written as float64, a batch every 4,000 env steps;
    ``finished``: with a summary holding its final evaluation."""
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text('{"seed": 0}')
    (run_dir / "metrics.csv").write_text(NOISY_METRICS)
    if finished:
        final = '"final_eval": {"episodes": 100, "success_rate": 0.9}'
        (run_dir / "summary.json").write_text('{"env_steps": 40000, ' + final + "}")
    (run_dir / CHECKPOINT).write_bytes(b"weights")
    (run_dir / "replay_buffer").mkdir()
    (run_dir / "replay_buffer" / "storage.memmap").write_bytes(b"data")
    (run_dir / "policy.gif").write_bytes(b"GIF89a")
    scalars = run_dir / "logs" / "sac_slippery_push" / "scalars"
    for folder in ("train", "sac", "eval"):
        (scalars / folder).mkdir(parents=True)
    (run_dir / "logs" / "sac_slippery_push" / "videos").mkdir()
    batches = range(4000, 40001, 4000)
    rates = [0.0, 0.0, 0.0, 0.0, 0.20000000298023224, 0.0, 0.4000000059604645, 0.4000000059604645, 0.0, 1.0]
    logged = list(zip(batches, rates, strict=True))
    (scalars / "train" / "success_rate.csv").write_text("".join(f"{b},{r}\n" for b, r in logged))
    (scalars / "train" / "episode_return.csv").write_text("".join(f"{b},{r * 10}\n" for b, r in logged))
    (scalars / "sac" / "loss.csv").write_text("".join(f"{b},{1 / b}\n" for b in batches))
    (scalars / "eval" / "success_rate.csv").write_text("0,0.0\n20000,0.05000000074505806\n40000,0.8999999761581421\n")
    return run_dir


def test_slimming_an_old_run_folder_gives_its_scalars_csv_and_decimal_metrics(tmp_path):
    run = old_run(tmp_path / "slippery_push" / "sac" / "seed0")
    before = {key: values for key, values in read_scalars(run).items()}
    train_success = read_metrics(run, train_success=True)[TRAIN_SUCCESS]
    removed = slim_run(run)
    assert removed == [CHECKPOINT, "logs/", "policy.gif", "replay_buffer/"]
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "metrics.csv", SCALARS, "summary.json"]
    assert (run / SCALARS).read_text() == (
        "env_steps,key,value\n"
        "0,eval/success_rate,0.0\n"
        "20000,eval/success_rate,0.05\n"
        "20000,sac/loss,0.000114166665\n"  # the mean of 1/4000 ... 1/20000
        "20000,train/episode_return,0.4\n"
        "20000,train/success_rate,0.04\n"
        "40000,eval/success_rate,0.9\n"
        "40000,sac/loss,3.2281747e-05\n"
        "40000,train/episode_return,3.6\n"
        "40000,train/success_rate,0.36\n"
    )
    assert (run / "metrics.csv").read_text() == (
        "env_steps,success_rate,episode_return,residual_weight,wall_time_s\n"
        "0,0.0,6.55,0.047425874,0.0\n"
        "20000,0.05,2.35,0.95257413,73.02\n"
        "40000,0.9,10.0,0.9999,150.5\n"
    )
    with (run / "metrics.csv").open() as new, tmp_path.joinpath("old.csv").open("w+") as old:
        old.write(NOISY_METRICS)
        old.seek(0)
        for a, b in zip(csv.reader(old), csv.reader(new), strict=True):
            assert a[0] == b[0] or np.array_equal(np.float32(a), np.float32(b))  # the same float32 values
    # the readers: the same evaluations, the training success at each exact, the first reward at its window's end
    after = read_scalars(run)
    assert np.array_equal(np.float32(after["eval/success_rate"][1]), np.float32(before["eval/success_rate"][1]))
    stored_success = read_metrics(run, train_success=True)[TRAIN_SUCCESS]
    assert np.array_equal(np.float32(stored_success), np.float32(train_success), equal_nan=True)
    assert first_rewarded_episode(run) == 20000
    assert slim_run(run) == [] and (run / SCALARS).read_text().count("\n") == 10  # slimming again: the same


def test_a_finished_run_keeps_its_checkpoint_until_its_final_evaluation_is_read(tmp_path):
    run = old_run(tmp_path / "slippery_push" / "ppo" / "seed0")
    (run / "summary.json").write_text('{"env_steps": 40000}')
    assert awaits_final_eval(run) and CHECKPOINT not in slim_run(run)
    (run / "summary.json").write_text('{"env_steps": 40000, "final_eval": {"episodes": 100, "success_rate": 0.9}}')
    assert not awaits_final_eval(run) and slim_run(run) == [CHECKPOINT, "replay_buffer/"]


def test_slimming_keeps_the_checkpoint_of_a_headline_or_an_unfinished_run(tmp_path):
    headline = old_run(tmp_path / "slippery_push" / "block" / "seed1")
    unfinished = old_run(tmp_path / "slippery_push" / "sac" / "seed2", finished=False)
    assert slim_run(headline) == slim_run(unfinished) == ["logs/", "policy.gif"]  # replay buffers go with checkpoints
    assert (headline / CHECKPOINT).is_file() and (unfinished / "replay_buffer" / "storage.memmap").is_file()
    kept = old_run(tmp_path / "slippery_push" / "ppo" / "seed0")
    assert CHECKPOINT not in slim_run(kept, keep_checkpoint=True) and (kept / CHECKPOINT).is_file()


def test_resuming_an_old_run_folder_moves_its_logs_into_scalars_csv(tmp_path):
    run = old_run(tmp_path / "run")
    before = read_scalars(run)
    RunLogger(run, "csv", exp_name="sac_slippery_push").trim("env_steps", 20000)
    assert not (run / "logs").exists()
    after = read_scalars(run)
    assert list(after) == ["eval/success_rate", "sac/loss", "train/episode_return", "train/success_rate"]
    for key, (steps, values) in after.items():
        kept = before[key][0] <= 20000
        assert list(steps) == list(before[key][0][kept])
        assert np.array_equal(np.float32(values), np.float32(before[key][1][kept])), key


def test_a_stored_summary_writes_its_rates_as_the_decimals_of_metrics_csv(stored):
    """``0.55``, not float32's ``0.550000011920929``: a reader's ``>= 0.9`` then means what it says."""
    noisy = {
        f"{path.parent.relative_to(STORE)}:{key}": value
        for path in stored
        if path.name == "summary.json"
        for key, value in json.loads(path.read_text()).items()
        if key in RATES and value != float(decimal(value))
    }
    assert not noisy, f"summary rates in float32 noise (decimal_summary rewrites them): {noisy}"


def test_decimal_summary_rewrites_the_rates_and_nothing_else(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"best_success_rate": 0.550000011920929, "final_success_rate": 0.3, "seed": 1}))
    decimal_summary(path)
    assert json.loads(path.read_text()) == {"best_success_rate": 0.55, "final_success_rate": 0.3, "seed": 1}
