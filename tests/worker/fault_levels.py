"""Fault-injection fidelity levels, registered only in the test processes (see launch.py).

- ``test-diverge``: reports progress, then raises SolverDiverged as a numerical blow-up would.
- ``test-render``: renders off-screen and runs a Numba parallel kernel in the child (fork tests).
- ``test-stubborn``: ignores the soft time limit; only the hard limit stops it.
- ``test-crash``: the worker child kills itself with SIGKILL mid-job.
- ``test-stubborn``: ignores the soft time limit; only the hard limit stops it.
- ``test-crash``: the worker child kills itself with SIGKILL mid-job.
- ``test-slow``: the real 0d model behind a slow, cancellable preamble (used for cancel and
  kill -9 tests when the ``0d-reference`` level is not registered).
"""

from __future__ import annotations

import time

from solver import fidelity
from solver.errors import Cancelled, SolverDiverged


def run_diverge(case, progress=None, should_cancel=None):
    if progress:
        progress(0.3, "integrating")
    time.sleep(0.2)
    raise SolverDiverged(
        "LV pressure became NaN", step=1234, time_s=0.617, cause="non-finite state", kind="system"
    )


def run_slow(case, progress=None, should_cancel=None, seconds: float = 6.0):
    from solver.circulation.run import run_0d

    n = int(seconds / 0.1)
    for i in range(n):
        if should_cancel and should_cancel():
            raise Cancelled("canceled")
        if progress:
            progress(i / n, "slow preamble")
        time.sleep(0.1)
    return run_0d(case, progress=progress, should_cancel=should_cancel)


def run_render(case, progress=None, should_cancel=None):
    """Render off-screen and run a Numba parallel kernel in the worker child, then the real 0d model."""
    from solver.circulation.run import run_0d
    from tests.worker.hazards import numba_parallel, offscreen_render

    offscreen_render()
    numba_parallel()
    return run_0d(case, progress=progress, should_cancel=should_cancel)


def run_crash(case, progress=None, should_cancel=None):
    """The worker child dies mid-job (as under the OOM killer or a segfault)."""
    import os
    import signal

    if progress:
        progress(0.1, "about to crash")
    time.sleep(0.3)
    os.kill(os.getpid(), signal.SIGKILL)


def run_stubborn(case, progress=None, should_cancel=None):
    """Ignores the soft time limit (as native code would), so only the hard limit stops it."""
    from celery.exceptions import SoftTimeLimitExceeded

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if progress:
                progress(0.5, "stuck in native code")
            time.sleep(0.1)
        except SoftTimeLimitExceeded:
            pass
    raise RuntimeError("unreachable in the tests")


def model_defaults(name):
    return {"test_level": name}


LEVELS = (
    ("test-stubborn", "run_stubborn"),
    ("test-diverge", "run_diverge"),
    ("test-slow", "run_slow"),
    ("test-render", "run_render"),
    ("test-crash", "run_crash"),
)
for name, runner in LEVELS:
    if name not in fidelity.REGISTRY:
        fidelity.register(
            fidelity.FidelityLevel(
                name=name,
                description=f"test-only fault injection ({runner})",
                outputs=fidelity.OUTPUTS_0D,
                runner=f"tests.worker.fault_levels:{runner}",
                model_defaults="tests.worker.fault_levels:model_defaults",
                cost_rank=900,
            )
        )
