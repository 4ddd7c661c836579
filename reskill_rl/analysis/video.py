"""Writing rendered frames as an animated GIF (Pillow, which matplotlib already depends on).

TorchRL's ``VideoRecorder`` writes mp4 only with ``torchcodec``, which the pins do not include.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 25.0) -> Path:
    """``frames``: uint8 ``[H, W, 3]`` images, shown at ``fps`` frames per second."""
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"videos are written as GIF; give a file ending in .gif, not {path.name}")
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(frame)) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return path
