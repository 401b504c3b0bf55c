"""Test-only 3D level, registered only in the test processes (``tests/worker/launch.py``).

- ``test-3d-valve-short``: the real 3D valve runner (:func:`solver.coupling.valve_level.run_valve_level`,
  2.5 mm as ``3d-valve-coarse``) over a SHORT WINDOW around peak flow, 0.16-0.18 s instead of the whole
  ejection, so that a job through Redis and a Celery worker finishes in seconds.
"""

from __future__ import annotations

from solver import fidelity

WINDOW_S = (0.16, 0.18)
NAME = "test-3d-valve-short"


def run_3d_valve_short(case, progress=None, should_cancel=None):
    from solver.coupling.valve_level import RESOLUTIONS_MM, run_valve_level

    return run_valve_level(case, NAME, RESOLUTIONS_MM["3d-valve-coarse"], progress, should_cancel,
                           window_s=WINDOW_S)


def model_defaults(name):
    from solver.coupling.valve_level import model_defaults as valve_defaults

    return {**valve_defaults("3d-valve-coarse"), "window_s": WINDOW_S}


if NAME not in fidelity.REGISTRY:
    fidelity.register(
        fidelity.FidelityLevel(
            name=NAME,
            description=f"test-only: the 3d-valve-coarse runner over {WINDOW_S[0]}-{WINDOW_S[1]} s only",
            outputs=fidelity.OUTPUTS_3D_VALVE,
            runner="tests.worker.valve_levels:run_3d_valve_short",
            model_defaults="tests.worker.valve_levels:model_defaults",
            cost_rank=900,
        )
    )
