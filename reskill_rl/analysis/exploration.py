"""How much early exploration manipulates the object: the paper's Table 1 and Figure 7 (appendix C).

Four exploration strategies, each with an untrained (initial) policy and no residual, so this
measures the exploration of the high level alone:

===================  ========================================================================
``skill_prior``      every ``H`` (10) steps ``g ~ N(0, I)`` and ``z = f^-1(g, s_0)`` through the
                     skill prior, then ``a_t = decoder(z, s_t)`` closed loop: ReSkill's untrained
                     high level (the skill :class:`~reskill_rl.agent.skill_env.SkillEnv` runs)
``skill_space``      every ``H`` steps ``z ~ N(0, I)``, decoded the same way: sampling the skill
                     space directly, as an untrained SPiRL-style policy over ``z`` does
``behaviour_prior``  every step ``g ~ N(0, I)`` and ``a = f^-1(g, s)`` through the single-step
                     flow over actions (:class:`~reskill_rl.modules.BehaviourPrior`, PARROT)
``gaussian``         every step ``a ~ N(0, std^2 I)`` (std 1): a fresh Gaussian actor on raw
                     actions, as an untrained PPO or SAC actor (mean about 0, unit std) starts
===================  ========================================================================

Every action is clipped to the env's ``[-1, 1]`` before it is executed.

**Metric.** The share of env steps that manipulate an object (``objects``, default the block
``object0``). A step *contacts* when, after it, a geom of the gripper (``robot0:gripper_link``
and the bodies below it: palm and both fingers) touches a geom of an object; it *moves* an object
when the object's position changes by more than ``move_threshold`` (default 1 mm) during the
step, once it has come to rest after the reset (Complex Hook drops its objects onto bumps, where
they settle over a few steps). ``interaction="any"`` (the default) counts a step that does either, ``"contact"`` and
``"moved"`` one of them; the table reports all three. Contacts are read from the simulator at the
end of the step (after its 20 substeps), so a touch that ends inside a step counts only through
the motion it causes.

**Why a plain gymnasium loop.** Contacts are simulator state that the skill env's inner steps do
not return, and two of the strategies act every step rather than every skill; one loop over a
gymnasium env measures all four alike (and, as in data collection, a TorchRL round trip per
step would double its cost). The skill strategies repeat the skill env's three lines (prior
inverse, closed-loop decoder); ``tests/test_exploration.py`` checks that they execute the same
actions. Episode ``i`` of every strategy is reset with ``seed + i``, so all strategies start
from the same states.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

import reskill_rl  # noqa: E402, F401  (registers the ids)
from reskill_rl.analysis.exploration_strategies import (  # noqa: E402
    INTERACTIONS,
    MOVE_THRESHOLD,
    PAPER_INTERACTION_PCT,
    STRATEGIES,
    InteractionProbe,
    Strategy,
    StrategyFactory,
)
from reskill_rl.data.episodes import flat_state  # noqa: E402
from reskill_rl.envs.registration import env_class  # noqa: E402


# -- running them ----------------------------------------------------------------------------
@dataclass
class Exploration:
    """What one strategy did: per env step ``[T]``, and per episode.

    Attributes:
        contact, moved: bool ``[T]``, the metric's two tests for each step.
        actions: float32 ``[T, A]``, the executed (clipped) actions.
        grip_paths: one float32 ``[T_e + 1, 3]`` array per episode, the gripper's positions (m)
            from the reset on.
        object_starts: float32 ``[E, 3]``, the task object's position after each reset (m).
    """

    contact: np.ndarray
    moved: np.ndarray
    actions: np.ndarray
    grip_paths: list[np.ndarray]
    object_starts: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.contact)

    @property
    def episodes(self) -> int:
        return len(self.grip_paths)

    def interacting(self, interaction: str = "any") -> np.ndarray:
        """bool ``[T]``: the steps that manipulate an object under ``interaction`` (see :data:`INTERACTIONS`)."""
        if interaction == "any":
            return self.contact | self.moved
        if interaction == "contact":
            return self.contact
        if interaction == "moved":
            return self.moved
        raise ValueError(f"unknown interaction {interaction!r}; choose from {list(INTERACTIONS)}")

    def share(self, interaction: str = "any") -> float:
        """The share of steps (0-1) that manipulate an object under ``interaction``."""
        return float(self.interacting(interaction).mean()) if self.steps else 0.0

    def share_stderr(self, interaction: str = "any") -> float:
        """Standard error (0-1) of :meth:`share` over episodes (episodes weighted by their steps)."""
        if self.episodes < 2:
            return math.nan
        lengths = np.array([len(path) - 1 for path in self.grip_paths])
        per_episode = (
            np.add.reduceat(self.interacting(interaction).astype(float), np.cumsum(lengths) - lengths) / lengths
        )
        weights = lengths / lengths.sum()
        deviation = per_episode - self.share(interaction)
        return float(np.sqrt((weights**2 * deviation**2).sum() * self.episodes / (self.episodes - 1)))


@torch.no_grad()
def explore(
    env: gym.Env,
    strategy: Strategy,
    probe: InteractionProbe,
    reset_seeds: Iterable[int],
    max_steps: int | None = None,
    progress: str | None = None,
) -> Exploration:
    """Run ``strategy`` in ``env`` (a reskill gymnasium env with its time limit), one episode per
    reset seed, until the seeds run out or ``max_steps`` env steps were taken (the last episode is
    then cut short). ``reset_seeds`` may be endless only with ``max_steps``. ``progress``: the
    label of a progress bar, none if ``None``."""
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be at least 1, got {max_steps}")
    layout = env.unwrapped.layout
    grip, obj = layout.slice("grip_pos"), layout.slice("object_pos")
    contact, moved, actions, paths, starts = [], [], [], [], []
    bar = tqdm(total=max_steps, desc=progress, disable=progress is None, leave=False)
    for seed in reset_seeds:
        if max_steps is not None and len(contact) >= max_steps:
            break
        obs, _ = env.reset(seed=int(seed))
        probe.attach(env)
        strategy.reset()
        state = flat_state(obs).astype(np.float32)
        path, before = [state[grip]], probe.positions()
        starts.append(state[obj])
        done = False
        while not done and (max_steps is None or len(contact) < max_steps):
            action = np.clip(strategy.act(torch.from_numpy(state)), -1.0, 1.0).astype(np.float32)
            obs, _, terminated, truncated, _ = env.step(action.astype(np.float64))
            touched, shifted, before = probe.flags(before)
            state = flat_state(obs).astype(np.float32)
            contact.append(touched)
            moved.append(shifted)
            actions.append(action)
            path.append(state[grip])
            done = terminated or truncated
            bar.update()
        paths.append(np.stack(path))
    bar.close()
    return Exploration(
        np.array(contact, dtype=bool),
        np.array(moved, dtype=bool),
        np.array(actions, dtype=np.float32).reshape(-1, env.action_space.shape[0]),
        paths,
        np.array(starts, dtype=np.float32).reshape(-1, 3),
    )


# -- the study: table and figure -------------------------------------------------------------
def interaction_rows(runs: dict[str, Exploration], interaction: str = "any") -> list[dict]:
    """One row per strategy: ``interaction_pct`` (under ``interaction``) and its standard error
    over episodes ``stderr_pct``, ``contact_pct``, ``moved_pct``, the paper's ``paper_pct``,
    ``steps`` and ``episodes``."""
    return [
        {
            "strategy": name,
            "interaction_pct": 100 * run.share(interaction),
            "stderr_pct": 100 * run.share_stderr(interaction),
            "contact_pct": 100 * run.share("contact"),
            "moved_pct": 100 * run.share("moved"),
            "paper_pct": PAPER_INTERACTION_PCT.get(name, math.nan),
            "steps": run.steps,
            "episodes": run.episodes,
        }
        for name, run in runs.items()
    ]


def format_table(rows: list[dict], interaction: str = "any") -> str:
    """The rows as a markdown table (also readable as plain text)."""
    header = (
        f"| strategy | object interaction % ({interaction}, +- s.e.) "
        "| contact % | moved % | paper % | steps | episodes |"
    )
    lines = [header, "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['strategy']} | {r['interaction_pct']:.2f} +- {r['stderr_pct']:.2f} | {r['contact_pct']:.2f} "
            f"| {r['moved_pct']:.2f} | {r['paper_pct']:.3g} | {r['steps']} | {r['episodes']} |"
        )
    return "\n".join(lines)


def plot_trajectories(
    runs: dict[str, Exploration],
    rollouts: int,
    env: gym.Env,
    path: str | Path,
    title: str,
    labels: dict[str, str] | None = None,
) -> Path:
    """Figure 7: the gripper's xy paths of each strategy (one panel each, titled ``labels[name]``,
    default the name) over ``env``'s table, episodes grouped in runs of ``rollouts`` from one start
    state (one colour per start, the object's start a square of that colour, the gripper's a
    black dot)."""
    if not runs:
        raise ValueError("nothing to plot: no strategies")
    fig, axes = plt.subplots(1, len(runs), figsize=(3.3 * len(runs), 4.6), squeeze=False)
    table = _table_rectangle(env)
    for ax, (name, run) in zip(axes.ravel(), runs.items(), strict=True):
        if table is not None:
            ax.add_patch(plt.Rectangle(*table, facecolor="0.93", edgecolor="0.6", zorder=0))
        for episode, trace in enumerate(run.grip_paths):
            colour = plt.cm.tab10(episode // rollouts % 10)
            ax.plot(trace[:, 0], trace[:, 1], color=colour, lw=0.9, alpha=0.75)
            ax.scatter(*trace[0, :2], color="black", s=14, zorder=3)
            if episode % rollouts == 0:
                ax.scatter(*run.object_starts[episode, :2], color=colour, marker="s", s=90, edgecolor="black", zorder=4)
        ax.set_title((labels or {}).get(name, name), fontsize=10)
        ax.set_aspect("equal")
        if table is not None:
            (x, y), w, h = table
            ax.set_xlim(x - 0.05, x + w + 0.05)
            ax.set_ylim(y - 0.05, y + h + 0.05)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("y (m)", fontsize=8)
    fig.suptitle(
        f"{title}\nsquare: the block's start (one colour per start state); dot: the gripper's start", fontsize=9
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _table_rectangle(env: gym.Env) -> tuple[tuple[float, float], float, float] | None:
    """``((x0, y0), width, height)`` of the table top (m), from its box geom; ``None`` without one."""
    sim = env.unwrapped
    body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "table0")
    geoms = np.flatnonzero(sim.model.geom_bodyid == body) if body >= 0 else []
    if len(geoms) == 0:
        return None
    centre, half = sim.data.geom_xpos[geoms[0], :2], sim.model.geom_size[geoms[0], :2]
    return (float(centre[0] - half[0]), float(centre[1] - half[1])), float(2 * half[0]), float(2 * half[1])


@dataclass(frozen=True)
class StudyConfig:
    """One exploration study (``reskill explore``).

    Attributes:
        env_id: a registered reskill env.
        steps: env steps per strategy (the paper's 20k).
        strategies: names from :data:`STRATEGIES`.
        seed: episode ``i`` is reset with ``seed + i``; strategy ``k`` draws from ``seed + k``.
        skills, behaviour_prior: a shipped name or a checkpoint path (default: the env family's).
        interaction, objects, move_threshold: the metric (see :class:`InteractionProbe`).
        figure_starts, figure_rollouts: Figure 7 shows ``figure_rollouts`` episodes from each of
            the study's first ``figure_starts`` start states, per strategy.
        gaussian_std: the ``gaussian`` strategy's std.
    """

    env_id: str = "reskill/FetchBlockSkills-v0"
    steps: int = 20_000
    strategies: tuple[str, ...] = STRATEGIES
    seed: int = 0
    skills: str | None = None
    behaviour_prior: str | None = None
    interaction: str = "any"
    objects: tuple[str, ...] = ("object0",)
    move_threshold: float = MOVE_THRESHOLD
    figure_starts: int = 3
    figure_rollouts: int = 6
    gaussian_std: float = 1.0

    def __post_init__(self):
        env_class(self.env_id)  # a ValueError naming the known ids
        if self.interaction not in INTERACTIONS:
            raise ValueError(f"unknown interaction {self.interaction!r}; choose from {list(INTERACTIONS)}")
        for name in ("steps", "figure_starts", "figure_rollouts"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")


TABLE_CSV, TABLE_MD, FIGURE = "exploration.csv", "exploration.md", "exploration.png"


def run_study(config: StudyConfig, out: str | Path, progress: bool = True) -> list[dict]:
    """Run every strategy of ``config`` for ``config.steps`` env steps and again for the figure;
    write ``exploration.csv``, ``exploration.md`` and ``exploration.png`` to ``out``; return the
    table's rows (:func:`interaction_rows`)."""
    out = Path(out)
    factory = StrategyFactory.for_env(
        config.env_id, config.strategies, config.skills, config.behaviour_prior, config.gaussian_std
    )
    probe = InteractionProbe(config.objects, config.move_threshold)
    env = gym.make(config.env_id, disable_env_checker=True)
    figure_seeds = [config.seed + k for k in range(config.figure_starts) for _ in range(config.figure_rollouts)]
    runs, figure_runs = {}, {}
    try:
        for k, name in enumerate(config.strategies):
            runs[name] = explore(
                env,
                factory(name, config.seed + k),
                probe,
                itertools.count(config.seed),
                config.steps,
                name if progress else None,
            )
            figure_runs[name] = explore(env, factory(name, config.seed + k), probe, figure_seeds)
        rows = interaction_rows(runs, config.interaction)
        out.mkdir(parents=True, exist_ok=True)
        with (out / TABLE_CSV).open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        definition = (
            f"gripper-object contact or object moved > {1000 * config.move_threshold:g} mm"
            if config.interaction == "any"
            else config.interaction
        )
        (out / TABLE_MD).write_text(
            f"{config.env_id}, {config.steps} env steps per strategy, seed {config.seed}, "
            f"objects {list(config.objects)}; interaction: {definition}\n\n{format_table(rows, config.interaction)}\n"
        )
        plot_trajectories(
            figure_runs,
            config.figure_rollouts,
            env,
            out / FIGURE,
            f"{config.env_id}: gripper xy (m), {config.figure_rollouts} untrained-policy episodes "
            f"from each of {config.figure_starts} start states",
            {
                r["strategy"]: f"{r['strategy']}\n{r['interaction_pct']:.1f}% of {config.steps} steps interact"
                for r in rows
            },
        )
    finally:
        env.close()
    return rows
