"""Parameter continuation with adaptive steps, shared by the 2D and 3D solvers.

A continuation moves one ``fem.Constant`` (the actuation s, the thickness h, a penalty ...)
from its current value to a target. Each step calls ``solve()`` (typically a Newton or an
augmented-Lagrangian loop around it). A step that fails is undone — the state Functions are
restored to the last converged values — and retried with half the step; fast steps grow the step.
After every converged step ``on_success`` runs (use it to write the last good state to disk, so a
continuation that finally fails leaves its last good state behind); ``on_step`` receives the step's
record including the step size the next step will try (:attr:`Step.next_step`).

Resuming: a continuation restarted from a saved state at the saved value, with ``step`` = the saved
``next_step`` and the ``min_step`` / ``max_step`` of the first run, tries the same parameter values as
the run that was interrupted (the step sizes depend only on the Newton iteration counts of the steps).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable, Sequence

import dolfinx.fem

from nemablend.solver.mpiutils import print0
from nemablend.solver.newton import NewtonError, NewtonResult


class ContinuationError(RuntimeError):
    """The continuation could not reach its target; ``last_value`` is the last converged value."""

    def __init__(self, message: str, last_value: float) -> None:
        super().__init__(message)
        self.last_value = last_value


@dataclasses.dataclass
class Step:
    """One converged continuation step."""

    value: float
    iterations: int
    wall_time: float
    stable: bool | None
    negative_eigenvalues: int | None
    energy: float
    #: the step size the next step tries (after this step's growth rule)
    next_step: float | None = None
    #: 1-based number of the step in the continuation (counting the steps of a resumed run's first part)
    index: int = 0


def continuation(solve: Callable[[], NewtonResult], param: dolfinx.fem.Constant, target: float, *,
                 state: Sequence[dolfinx.fem.Function], step: float, min_step: float | None = None,
                 max_step: float | None = None, grow: float = 1.5, shrink: float = 0.5,
                 fast_iterations: int = 8, on_success: Callable[[float, NewtonResult], None] | None = None,
                 on_step: Callable[[Step], None] | None = None, first_index: int = 0,
                 label: str = "continuation", comm=None) -> list[Step]:
    """Drive ``param`` from its current value to ``target``, solving at each step.

    Args:
        solve: solves at the current parameter value; raises :class:`NewtonError` on failure.
        param: the scalar ``fem.Constant`` being continued (no form is recompiled).
        target: final value.
        state: Functions that make up the solution state (restored after a failed step).
        step: first step size (> 0; its sign is taken from target − start).
        min_step: give up below this step (default step/64).
        max_step: largest step (default |target − start|).
        grow, shrink: step factors after a fast / a failed step.
        fast_iterations: a step converging in at most this many iterations lets the step grow.
        on_success: called as ``on_success(value, result)`` after each converged step.
        on_step: called with the :class:`Step` record after each converged step (after ``on_success``);
            its ``next_step`` is the step size to resume with.
        first_index: the number of steps done before (a resumed continuation counts on from it).
        label: printed in progress lines.
        comm: communicator for printing (default: the first state Function's).

    Returns:
        The converged steps, in order (the last one at ``target``).

    Raises:
        ContinuationError: the step fell below ``min_step``; the state holds the last good solution.
    """
    if step <= 0:
        raise ValueError(f"{label}: the continuation step must be positive, got {step}")
    comm = comm or state[0].function_space.mesh.comm
    start = float(param.value)
    span = target - start
    direction = 1.0 if span >= 0 else -1.0
    min_step = min_step if min_step is not None else step / 64
    max_step = max_step if max_step is not None else max(abs(span), step)
    saved = [f.x.array.copy() for f in state]
    current = start
    steps: list[Step] = []
    k = first_index
    while True:
        remaining = abs(target - current)
        if remaining <= 1e-14 * max(1.0, abs(target)) and steps:
            break
        trial = target if remaining <= step * (1 + 1e-12) else current + direction * step
        param.value = trial
        t0 = time.perf_counter()
        try:
            res = solve()
        except NewtonError as err:
            for f, arr in zip(state, saved):
                f.x.array[:] = arr
                f.x.scatter_forward()
            param.value = current
            step *= shrink
            print0(f"[{label}] step to {trial:.6g} failed ({err}); retrying with step {step:.3g}", comm=comm)
            if step < min_step:
                raise ContinuationError(f"{label}: step {step:.3g} below the minimum {min_step:.3g} at "
                                        f"value {current:.6g} (target {target:.6g}); last good state kept",
                                        current) from err
            continue
        k += 1
        dt = time.perf_counter() - t0
        current = trial
        saved = [f.x.array.copy() for f in state]
        if res.iterations <= fast_iterations:
            step = min(step * grow, max_step)
        rec = Step(value=current, iterations=res.iterations, wall_time=dt, stable=res.stable,
                   negative_eigenvalues=res.negative_eigenvalues, energy=res.energy, next_step=step, index=k)
        steps.append(rec)
        print0(f"[{label}] step {k}: value {current:.6g}  Newton its {res.iterations}  "
               f"E = {res.energy:.10e}  stable = {res.stable}  ({dt:.2f} s)", comm=comm)
        if on_success is not None:
            on_success(current, res)
        if on_step is not None:
            on_step(rec)
    return steps
