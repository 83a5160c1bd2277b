"""The interface every problem class offers: one minimisation, its energies, its unknowns, its outer loops.

:class:`solver.sheet2d.Sheet2D` (the 2D sheet), :class:`solver.slab3d.SlabProblem` (the 3D slab) and
:class:`solver.slab3d_area.AreaSlabProblem` follow :class:`Problem`, so that drivers (``solver/run.py``,
the studies, benchmarks) read results by the same names. This module imports nothing heavy (no
dolfinx, no PETSc): the problem modules import it, not the other way round.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:  # the Newton imports dolfinx and PETSc
    from nemablend.solver.newton import NewtonResult


@runtime_checkable
class Problem(Protocol):
    """A discretised minimisation problem with an augmented-Lagrangian (AL) outer loop.

    Attributes:
        history: one record per outer loop of every :meth:`solve` since construction (of failed
            solves too, up to the loop that failed), in order. Every record has ``"solve"`` (the
            0-based count of the :meth:`solve` call it belongs to), ``"label"`` (that call's label)
            and ``"outer"`` (the loop's index within the call: 0-based in the 2D sheet, 1-based in
            the slab); the other keys are the model's own (its constraint violations, penalty,
            iterations; ``"energy"`` is the inner energy with the AL terms in the 2D sheet and the
            physical energy in the slab). :func:`last_solve` selects the loops of the last call.
    """

    history: list[dict]

    def solve(self, label: str = ...) -> NewtonResult:
        """The whole minimisation at the current parameters: Newton solves inside the AL outer loop.

        Implementations take further keyword options of their own (the 2D sheet: ``relax``,
        ``max_outer``; the slab: ``mirror``).

        Returns:
            The last Newton result with ``iterations`` summed over the outer loop.
        Raises:
            NewtonError: a Newton solve failed, or the outer loop did not converge.
        """
        ...

    def energies(self) -> dict[str, float]:
        """The physical energy at the current state (AL terms excluded) as ``"total"``, and its parts
        by name where the model splits it (2D: ``stretching``, ``bending``, ``interior_penalty_terms``)."""
        ...

    def dofs(self) -> dict[str, int]:
        """Global counts of the unknowns by field (2D: ``y``, and ``lambda`` if det C = 1 is imposed;
        slab: ``u``, ``multiplier``, and ``mid_multiplier`` with the area-preserving mid-surface)."""
        ...


def last_solve(history: list[dict]) -> list[dict]:
    """The records of :attr:`Problem.history` that belong to its last :meth:`Problem.solve` call."""
    if not history:
        return []
    k = history[-1]["solve"]
    i = len(history)
    while i > 0 and history[i - 1]["solve"] == k:
        i -= 1
    return history[i:]
