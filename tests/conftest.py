import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mujoco is imported

import torch  # noqa: E402

# The models under test are small: one thread is faster than two here, and two threads spin
# against any other process on a 2-core machine (a 40x slowdown was measured).
torch.set_num_threads(1)
