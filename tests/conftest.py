import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mujoco is imported
