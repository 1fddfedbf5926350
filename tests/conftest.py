"""Test-session settings: offscreen rendering through EGL (set before MuJoCo is imported), one BLAS thread."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
