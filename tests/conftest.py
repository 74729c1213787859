"""Test-wide settings: headless rendering, no Ray telemetry, one BLAS/torch thread per process."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
os.environ.setdefault("OMP_NUM_THREADS", "1")
