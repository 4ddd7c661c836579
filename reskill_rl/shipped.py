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


def shipped_skills_path(family: str) -> Path:
    """Path of the shipped checkpoint of ``family``; ``FileNotFoundError`` if none is shipped."""
    if family not in FAMILIES:
        raise ValueError(f"unknown skill family {family!r}; known: {sorted(FAMILIES)}")
    path = SKILLS_DIR / f"{family}.pt"
    if not path.is_file():
        raise FileNotFoundError(
            f"no shipped {family} skill model at {path}; train one with `reskill train-skills` "
            f"(see {SKILLS_DIR / 'README.md'}) and pass its skills.pt instead"
        )
    return path


def load_shipped_skills(family: str) -> tuple[SkillModel, dict]:
    """The shipped skill model of ``family`` (eval mode) and its checkpoint extras."""
    return load_skill_model(shipped_skills_path(family))
