import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mujoco is imported

import pytest  # noqa: E402
import torch  # noqa: E402

# The models under test are small: one thread is faster than two here, and two threads spin
# against any other process on a 2-core machine (a 40x slowdown was measured).
torch.set_num_threads(1)


@pytest.fixture
def saved_figure(monkeypatch) -> dict:
    """What the next ``Figure.savefig`` drew, filled in as it saves: ``titles`` and ``ylabels`` (one
    per axes) and ``lines`` (per axes, each line by its legend label)."""
    from matplotlib.figure import Figure

    seen: dict = {}
    savefig = Figure.savefig

    def spy(fig, *args, **kwargs):
        seen["titles"] = [ax.get_title() for ax in fig.axes]
        seen["ylabels"] = [ax.get_ylabel() for ax in fig.axes]
        seen["lines"] = [{line.get_label(): line for line in ax.get_lines()} for ax in fig.axes]
        return savefig(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    return seen
