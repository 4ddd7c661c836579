import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mujoco is imported

import pytest  # noqa: E402
import torch  # noqa: E402

# The models under test are small: one thread is faster than two here, and two threads spin
# against any other process on a 2-core machine (a 40x slowdown was measured).
torch.set_num_threads(1)

try:  # rliable (the analysis extra) logs through absl
    from absl import logging as absl_logging
except ImportError:
    absl_logging = None
if absl_logging is not None:
    # absl's handler, made at its import, writes to the sys.stderr of that moment: under pytest's
    # capture, the capture's file. `import ray` calls logging.config.dictConfig, which closes every
    # handler ever made, and absl's closes its stream unless it is the sys.stderr of that moment (not
    # so inside capsys): pytest's capture file was closed, a later test failed and the run died with
    # "lost sys.stderr". On the real stderr, absl's close leaves it open.
    absl_logging.get_absl_handler().python_handler.stream = sys.__stderr__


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
