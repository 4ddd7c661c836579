"""Skill models shipped with the package, so downstream RL can start without collecting or training.

Each was made by the project's own commands (``reskill_rl/assets/skills/README.md`` lists them
exactly) and is a state_dict checkpoint read with ``weights_only=True``.
"""

from __future__ import annotations

from pathlib import Path

from reskill_rl.modules import SkillModel, load_skill_model

SKILLS_DIR = Path(__file__).parent / "assets" / "skills"
FAMILIES = {
    "block": ("reskill/FetchBlockSkills-v0", "reskill/SlipperyPush-v0", "reskill/TableCleanup-v0", "reskill/PyramidStack-v0"),
    "hook": ("reskill/FetchHookSkills-v0", "reskill/ComplexHook-v0"),
}
"""Skill family -> the envs whose state layout it reads."""


def family_of(env_id: str) -> str:
    """The skill family (``"block"`` or ``"hook"``) that serves ``env_id``."""
    for family, env_ids in FAMILIES.items():
        if env_id in env_ids:
            return family
    raise ValueError(f"no shipped skill family serves {env_id!r}; families: {FAMILIES}")


SHIPPED: dict[str, str] = {"block": "block", "block_ref": "block", "hook": "hook"}
"""Shipped model name -> the family it serves. ``block`` is the paper's setting (pick-and-place
lifts at most 3 cm); ``block_ref`` learned from the reference code's pick-and-place, which carries
the block 10 cm above the goal and drops it there. A family's default model has its name."""


def shipped_skills_path(name: str) -> Path:
    """Path of the shipped model ``name`` (a key of :data:`SHIPPED`); ``FileNotFoundError`` if its
    file is missing."""
    if name not in SHIPPED:
        raise ValueError(f"unknown shipped skill model {name!r}; shipped: {sorted(SHIPPED)}")
    path = SKILLS_DIR / f"{name}.pt"
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped {name} skill model at {path}; train one with `reskill train-skills` "
            f"(see {SKILLS_DIR / 'README.md'}) and pass its skills.pt instead"
        )
    return path


def resolve_skills(skills: str | None, env_id: str) -> Path:
    """The checkpoint that ``skills`` names for ``env_id``: ``None`` is the default model of the
    env's family, a key of :data:`SHIPPED` a shipped model (it must serve the env's family),
    anything else a path to a ``skills.pt``."""
    family = family_of(env_id)
    if skills is None:
        return shipped_skills_path(family)
    if skills in SHIPPED:
        if SHIPPED[skills] != family:
            raise ValueError(f"the shipped {skills} skills serve the {SHIPPED[skills]} tasks, not {env_id} ({family})")
        return shipped_skills_path(skills)
    path = Path(skills)
    if not path.is_file():
        raise FileNotFoundError(f"no skill checkpoint at {path}: give a path to a skills.pt or a shipped name ({sorted(SHIPPED)})")
    return path


def load_shipped_skills(name: str) -> tuple[SkillModel, dict]:
    """The shipped skill model ``name`` (eval mode) and its checkpoint extras."""
    return load_skill_model(shipped_skills_path(name))
