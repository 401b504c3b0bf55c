"""Run a case at a fidelity level: the one entry point the CLI and the worker call."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path

from solver import fidelity as fidelity_registry
from solver.case import Case
from solver.result import SimulationResult

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


def simulate(case: Case, fidelity: str = "0d", *, progress: ProgressFn | None = None,
             should_cancel: CancelFn | None = None,
             checkpoint_path: str | Path | None = None) -> SimulationResult:
    """Simulate ``case`` with the named fidelity level.

    Parameters
    ----------
    progress : callable(fraction, stage), optional
        Called between chunks of work with a fraction in [0, 1] and a short stage name.
    should_cancel : callable() -> bool, optional
        Polled between chunks; when it returns True the run raises :class:`solver.errors.Cancelled`.
    checkpoint_path : path, optional
        Where a level that checkpoints (the coupled left heart) keeps its state: resumed from when it
        exists, rewritten as the run goes. Levels that finish in seconds ignore it.

    Raises
    ------
    solver.errors.InputError
        For inputs the level cannot simulate.
    solver.errors.SolverDiverged
        When the numerical solution blows up; never returns non-finite numbers.
    """
    level = fidelity_registry.get(fidelity)
    runner = level.load_runner()
    if checkpoint_path is not None and "checkpoint_path" in inspect.signature(runner).parameters:
        return runner(case, progress=progress, should_cancel=should_cancel, checkpoint_path=checkpoint_path)
    return runner(case, progress=progress, should_cancel=should_cancel)
