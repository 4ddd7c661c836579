"""Training recipes, one file per algorithm (``reskill train --algo NAME --task TASK`` picks one).

Each file reads top to bottom like TorchRL's ``sota-implementations/ppo/ppo_mujoco.py``: build the
env, the modules, the collector or replay buffer, the losses and optimisers, then the loop. It
defines ``Config`` (a subclass of :class:`~reskill_rl.training.config.RecipeConfig`) and
``train(config, out, *, resume, logger, progress_bar) -> summary``; the package supplies the
building blocks and the run folder (:mod:`reskill_rl.training.runs`: evaluation schedule,
logging, checkpoints, resume). Settings are ``configs/<algo>/default.yaml`` and
``configs/<algo>/<task>.yaml``; experiment overlays are ``overlays/*.yaml``. A copy of a file,
changed, runs with ``reskill train --recipe my_recipe.py`` (or ``python my_recipe.py ARGS``).
This folder is installed as the package ``reskill_rl.recipes`` (``pyproject.toml``).
"""
