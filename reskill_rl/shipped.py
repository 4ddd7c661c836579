"""Skill models shipped with the package, so downstream RL can start without collecting or training,
and the behaviour priors the exploration study (``reskill explore``) compares them with.

Each was made by the project's own commands (``reskill_rl/assets/skills/README.md`` lists them
exactly) and is a state_dict checkpoint read with ``weights_only=True``.
"""

from __future__ import annotations

from pathlib import Path

from reskill_rl.envs.registration import TASKS
from reskill_rl.modules import BehaviourPrior, SkillModel, load_behaviour_prior, load_skill_model

SKILLS_DIR = Path(__file__).parent / "assets" / "skills"


def family_of(env_id: str) -> str:
    """The skill family (``"block"``, ``"hook"``, ``"kitchen"``) that serves ``env_id``: its
    :data:`~reskill_rl.envs.registration.TASKS` entry's."""
    if env_id not in TASKS:
        raise ValueError(f"no shipped skill family serves {env_id!r}, not a registered task; tasks: {', '.join(TASKS)}")
    return TASKS[env_id].family


SHIPPED: dict[str, str] = {"block": "block", "block_ref": "block", "hook": "hook", "kitchen": "kitchen"}
"""Shipped model name -> the family it serves. ``block`` is the paper's setting (pick-and-place
lifts at most 3 cm); ``block_ref`` learned from the reference code's pick-and-place, which carries
the block 10 cm above the goal and drops it there; ``kitchen`` learned from the scripted kitchen
controllers' demonstrations (docs/kitchen.md), not D4RL's. A task's default is its registry entry's
``skills`` (:data:`~reskill_rl.envs.registration.TASKS`)."""


BEHAVIOUR_PRIORS: dict[str, str] = {"behaviour_block": "block"}
"""Shipped behaviour prior name -> the family it serves (single-step flows over actions,
:class:`~reskill_rl.modules.BehaviourPrior`; ``behaviour_block`` saw 10,000 of ``block.pt``'s
40,000 trajectories). A family's default is ``behaviour_<family>``."""


def _shipped_path(name: str, registry: dict[str, str], what: str, command: str, file: str) -> Path:
    if name not in registry:
        raise ValueError(f"unknown shipped {what} {name!r}; shipped: {sorted(registry)}")
    path = SKILLS_DIR / f"{name}.pt"
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped {name} {what} at {path}; train one with `{command}` "
            f"(see {SKILLS_DIR / 'README.md'}) and pass its {file} instead"
        )
    return path


def shipped_skills_path(name: str) -> Path:
    """Path of the shipped model ``name`` (a key of :data:`SHIPPED`); ``FileNotFoundError`` if its
    file is missing."""
    return _shipped_path(name, SHIPPED, "skill model", "reskill train-skills", "skills.pt")


def shipped_behaviour_prior_path(name: str) -> Path:
    """Path of the shipped behaviour prior ``name`` (a key of :data:`BEHAVIOUR_PRIORS`)."""
    return _shipped_path(
        name, BEHAVIOUR_PRIORS, "behaviour prior", "reskill train-skills --kind behaviour-prior", "behaviour_prior.pt"
    )


def resolve_skills(skills: str | None, env_id: str) -> Path:
    """The checkpoint that ``skills`` names for ``env_id``: ``None`` is the task's default model
    (its :data:`~reskill_rl.envs.registration.TASKS` entry's ``skills``), a key of :data:`SHIPPED`
    a shipped model (it must serve the env's family), anything else a path to a ``skills.pt``."""
    if skills is None:
        family = family_of(env_id)
        skills = TASKS[env_id].skills
        if skills is None:
            raise ValueError(
                f"no skill model is shipped for the {family} tasks ({env_id}); make one (docs/{family}.md) "
                "and pass its skills.pt"
            )
    return _resolve(skills, env_id, SHIPPED, shipped_skills_path, "skill model", "skills.pt")


def resolve_behaviour_prior(prior: str | None, env_id: str) -> Path:
    """The behaviour-prior checkpoint that ``prior`` names for ``env_id``, as :func:`resolve_skills`
    does for skills: ``None`` is the family's shipped default (``behaviour_<family>``), a key of
    :data:`BEHAVIOUR_PRIORS` a shipped prior of the env's family, anything else a path to a
    ``behaviour_prior.pt``."""
    if prior is None:
        family = family_of(env_id)
        prior = f"behaviour_{family}"
        if prior not in BEHAVIOUR_PRIORS:
            raise ValueError(
                f"no behaviour prior is shipped for the {family} tasks ({env_id}); train one with "
                "`reskill train-skills --kind behaviour-prior` and pass its behaviour_prior.pt"
            )
    return _resolve(
        prior, env_id, BEHAVIOUR_PRIORS, shipped_behaviour_prior_path, "behaviour prior", "behaviour_prior.pt"
    )


def _resolve(name: str, env_id: str, registry: dict[str, str], shipped_path, what: str, file: str) -> Path:
    """A shipped name of ``registry`` -> its file (it must serve the env's family), else ``name``
    as a path that must exist."""
    family = family_of(env_id)
    if name in registry:
        if registry[name] != family:
            raise ValueError(f"the shipped {name} {what} serves the {registry[name]} tasks, not {env_id} ({family})")
        return shipped_path(name)
    path = Path(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"no {what} checkpoint at {path}: give a path to a {file} or a shipped name ({sorted(registry)})"
        )
    return path


def load_shipped_skills(name: str) -> tuple[SkillModel, dict]:
    """The shipped skill model ``name`` (eval mode) and its checkpoint extras."""
    return load_skill_model(shipped_skills_path(name))


def load_shipped_behaviour_prior(name: str) -> tuple[BehaviourPrior, dict]:
    """The shipped behaviour prior ``name`` (eval mode) and its checkpoint extras."""
    return load_behaviour_prior(shipped_behaviour_prior_path(name))
