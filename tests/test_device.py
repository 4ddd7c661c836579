"""``--device``: a learner on a GPU where there is one, refused in one line where there is none,
and checkpoints that resume on another device. The CUDA tests run only where torch finds a CUDA
device; everywhere else they are skipped, saying so."""

import json

import pytest
import torch
from test_baselines import TINY, TINY_ALGO
from test_skill_training import TINY as TINY_SKILLS
from test_skill_training import datasets  # noqa: F401 (a fixture)

from reskill_rl.cli import main
from reskill_rl.training.device import learner_device
from reskill_rl.training.skills import SkillTrainingConfig, train_skills

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here: the GPU path runs where one is")


def sac_config(tmp_path):
    path = tmp_path / "sac.yaml"
    path.write_text(json.dumps({**TINY, **TINY_ALGO["sac"]}))  # json is yaml
    return str(path)


@pytest.mark.parametrize("name", ["gpu", "cuda0", "CPU", "cuda:x", ""])
def test_a_malformed_device_is_refused_naming_the_choices(name):
    with pytest.raises(ValueError, match="--device is cpu, cuda, cuda:N or mps"):
        learner_device(name)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA device")
def test_a_device_this_machine_lacks_is_refused_before_anything_is_written(tmp_path, capsys):
    with pytest.raises(ValueError, match="torch finds no CUDA device here"):
        learner_device("cuda")
    argv = ["train", "--algo", "sac", "--task", "slippery_push", "--config", sac_config(tmp_path)]
    assert main([*argv, "--out", str(tmp_path / "run"), "--device", "cuda"]) == 2
    assert "torch finds no CUDA device" in capsys.readouterr().err and not (tmp_path / "run").exists()
    skills = ["train-skills", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "skills")]
    assert main([*skills, "--device", "cuda:1"]) == 2
    assert "torch finds no CUDA device" in capsys.readouterr().err and not (tmp_path / "skills").exists()


def test_device_is_refused_for_a_recipe_whose_learner_stays_on_the_cpu(tmp_path, capsys):
    """Checked before the device itself, so the message is the same on any machine."""
    argv = ["train", "--algo", "ppo", "--task", "slippery_push", "--out", str(tmp_path / "run"), "--device", "cuda"]
    assert main(argv) == 2
    assert "--device is for sac and train-skills so far; ppo's learner runs on the CPU" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_device_cpu_is_the_default_run(tmp_path):
    """``--device cpu`` takes the default path (envs' tensors left where numpy makes them): the
    same evaluations and no ``device`` in the summary."""
    runs = []
    for name, extra in (("default", []), ("cpu", ["--device", "cpu"])):
        run = tmp_path / name
        argv = ["train", "--algo", "sac", "--task", "slippery_push", "--config", sac_config(tmp_path)]
        assert main([*argv, "--out", str(run), *extra]) == 0
        runs.append(run)
    rows = [[line.split(",")[:3] for line in (run / "metrics.csv").read_text().splitlines()] for run in runs]
    assert rows[0] == rows[1]
    assert "device" not in json.loads((runs[1] / "summary.json").read_text())


@CUDA
def test_sac_trains_on_cuda_and_resumes_on_the_cpu(tmp_path):
    run = tmp_path / "run"
    argv = ["train", "--algo", "sac", "--task", "slippery_push", "--config", sac_config(tmp_path), "--out", str(run)]
    assert main([*argv, "--device", "cuda"]) == 0
    assert json.loads((run / "summary.json").read_text())["device"] == "cuda"
    assert main(["train", "--resume", str(run), "--env-steps", "600"]) == 0
    assert json.loads((run / "summary.json").read_text())["env_steps"] == 600


@CUDA
def test_skills_train_on_cuda_into_files_that_load_on_the_cpu(tmp_path, datasets):  # noqa: F811
    from reskill_rl.modules import load_skill_model

    config = SkillTrainingConfig(**TINY_SKILLS)
    train_skills(config, datasets / "block", tmp_path / "run", progress=False, device="cuda")
    model, _ = load_skill_model(tmp_path / "run" / "skills.pt")
    assert next(model.parameters()).device.type == "cpu"
