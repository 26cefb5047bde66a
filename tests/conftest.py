"""Shared test set-up: headless MuJoCo, one BLAS thread (the suite runs two workers, two cores)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
