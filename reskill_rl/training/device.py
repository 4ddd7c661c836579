"""Where a learner runs (``--device``): its networks, losses, optimisers and replay buffer.

Collection stays on the CPU, where the simulator is. A device is checked before a run writes
anything, and checkpoints hold state dicts that load onto any device (read onto the CPU, then
``load_state_dict`` copies them where the module is), so a run started on a GPU resumes on a CPU.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator

import torch

DEVICE_NAME = re.compile(r"cpu|cuda(:\d+)?|mps")
"""The devices ``--device`` takes."""


def learner_device(name: str) -> torch.device:
    """``torch.device(name)``; ``ValueError`` in one line when ``name`` is not one of
    :data:`DEVICE_NAME` or this machine has no such device."""
    if not isinstance(name, str) or not DEVICE_NAME.fullmatch(name):
        raise ValueError(f"--device is cpu, cuda, cuda:N or mps; got {name!r}")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {name}: torch finds no CUDA device here (torch {torch.__version__})")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"--device {name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"--device {name}: torch finds no MPS device here")
    return device


@contextlib.contextmanager
def forked_rng(device: torch.device) -> Iterator[None]:
    """``torch.random.fork_rng`` over the CPU's generator and, on CUDA, ``device``'s: a draw inside
    (a validation's seeded sample) leaves the training run's streams as they were."""
    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
        yield
