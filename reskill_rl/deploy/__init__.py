"""A trained ReSkill policy outside the training stack: load the program of ``reskill export`` and
step it on a gymnasium env (``docs/deploy.md``).

This package imports torch, numpy and gymnasium and nothing else of ``reskill_rl`` (the package's
own ``__init__`` registers the task ids, which needs gymnasium only), so a control loop that uses
it needs neither TorchRL, TensorDict nor MuJoCo. :mod:`reskill_rl.deploy.program` reads the
program and its metadata; :mod:`reskill_rl.deploy.runner` keeps the skill clock and runs episodes.
"""

from reskill_rl.deploy.program import METADATA_FILE, PolicyProgram, load_policy
from reskill_rl.deploy.runner import Controller, evaluate, flat_state, run_slot

__all__ = [
    "METADATA_FILE",
    "Controller",
    "PolicyProgram",
    "evaluate",
    "flat_state",
    "load_policy",
    "run_slot",
]
