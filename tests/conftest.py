"""Test-session settings: offscreen rendering through EGL (set before MuJoCo is imported), one BLAS thread,
and Hypothesis profiles.

Hypothesis profiles: ``ci`` (loaded when the ``CI`` environment variable is set, as ``.ci/run`` runs)
is derandomized and keeps no example database, so a CI run draws the same examples every time and
cannot fail on a newly drawn one; ``dev`` (the default elsewhere) draws new examples each run, to find
new failures. Choose one with ``pytest --hypothesis-profile=ci``.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
