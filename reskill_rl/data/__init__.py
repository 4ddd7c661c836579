"""Demonstrations: collection with scripted controllers, and the skill-window dataset."""

from reskill_rl.data.collect import CollectConfig, collect
from reskill_rl.data.dataset import ACTIONS, RAW_ACTIONS, STATES, SkillDataset, load_steps
from reskill_rl.data.episodes import Episode, episode_rng, run_episode, seeded_episode

__all__ = [
    "ACTIONS",
    "RAW_ACTIONS",
    "STATES",
    "CollectConfig",
    "Episode",
    "SkillDataset",
    "collect",
    "episode_rng",
    "load_steps",
    "run_episode",
    "seeded_episode",
]
