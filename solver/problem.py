"""The interface every problem class offers: one minimisation, its energies, its unknowns, its outer loops
and what they share: the one augmented-Lagrangian outer loop (:func:`outer_loop`), the one seeded
perturbation (:func:`perturbation`) and the one 3-2-1 support rule (:func:`nearest_point`,
:func:`support_components`).

:class:`solver.sheet2d.Sheet2D` (the 2D sheet), :class:`solver.slab3d.SlabProblem` (the 3D slab) and
:class:`solver.slab3d_area.AreaSlabProblem` follow :class:`Problem`, so that drivers (``solver/run.py``,
the studies, benchmarks) read results by the same names. This module imports nothing heavy (no
dolfinx, no PETSc): the problem modules import it, not the other way round.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol, runtime_checkable

import numpy as np
from mpi4py import MPI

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


def outer_loop(inner: Callable[[int], "NewtonResult"], check: Callable[[int, "NewtonResult"], tuple[bool, dict]],
               update: Callable[[int], None], max_outer: int, failure: Callable[[], str],
               history: list[dict], solve_index: int, label: str, first: int = 0) -> tuple["NewtonResult", int, int]:
    """The augmented-Lagrangian outer loop of every problem class: inner solve, check, record, update.

    Each loop k = first, first + 1, ...: ``inner(k)`` minimises the inner energy (a Newton solve);
    ``check(k, result)`` measures the constraints and returns (converged, the loop's record of the
    model's own quantities); the record is appended to ``history`` with ``solve``, ``label`` and
    ``outer`` = k; unless converged, ``update(k)`` updates the multipliers (and whatever else the model
    lags: the 2D sheet's moment, its adaptive penalty).

    Returns:
        (the last inner result, the Newton iterations summed over the loops, the number of loops).
    Raises:
        NewtonError: the loop did not converge in ``max_outer`` loops (message: ``failure()``), or an
            inner solve failed.
    """
    from nemablend.solver.newton import NewtonError

    its, res = 0, None
    for n, k in enumerate(range(first, first + max_outer), start=1):
        res = inner(k)
        its += res.iterations
        done, record = check(k, res)
        history.append({"solve": solve_index, "label": label, "outer": k, **record})
        if done:
            return res, its, n
        update(k)
    raise NewtonError(failure())


# ---------------------------------------------------------------------------- the shared start and support
def perturbation(x: np.ndarray, amplitude: float, seed: int, bbox: tuple[float, float, float, float],
                 dome: float = 0.0, series: float = 1.0) -> np.ndarray:
    """The one seeded symmetry-breaking field of every problem (out of plane, a function of position only,
    so it does not depend on the partition): ``amplitude · (dome·D(ξ, η) + series·S(ξ, η))``.

    ``ξ, η ∈ [-1, 1]`` map the bounding box ``(x0, x1, y0, y1)`` of the reference domain.
    ``S = Σ_{i+j<=3} a_ij P_i(ξ) P_j(η) / Σ|a_ij|`` (Legendre polynomials, ``a_ij ~ N(0, 1)`` from
    ``numpy.random.default_rng(seed)``; sup |S| ≤ 1 on the box); ``D = −(a²ξ² + b²η²)/(a² + b²)`` (a, b the
    half-sides), a dome through the centre (0 there, −1 at the corners): a curved bias that picks one
    side of a flat start. The 2D sheet uses S alone, the 3D slab the dome with a tenth of S.
    """
    from numpy.polynomial import legendre

    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = bbox
    xi = 2 * (x[0] - x0) / (x1 - x0) - 1
    eta = 2 * (x[1] - y0) / (y1 - y0) - 1
    out = np.zeros_like(xi, dtype=float)
    total = 0.0
    for i in range(4):
        for j in range(4 - i):
            a = rng.standard_normal()
            ci = np.zeros(i + 1)
            ci[i] = 1.0
            cj = np.zeros(j + 1)
            cj[j] = 1.0
            out += a * legendre.legval(xi, ci) * legendre.legval(eta, cj)
            total += abs(a)  # |P_n| <= 1 on [-1, 1]
    out *= series / total
    if dome:
        a2, b2 = (0.5 * (x1 - x0)) ** 2, (0.5 * (y1 - y0)) ** 2
        out -= dome * (a2 * xi ** 2 + b2 * eta ** 2) / (a2 + b2)
    return amplitude * out


def nearest_point(X: np.ndarray, target: np.ndarray, comm) -> np.ndarray:
    """The row of the distributed point set ``X`` (this rank's rows) nearest to ``target``, identical on
    every rank (ties: the lowest rank, then the first row)."""
    d = np.linalg.norm(X - np.asarray(target)[: X.shape[1]], axis=1) if len(X) else np.array([np.inf])
    i = int(np.argmin(d))
    best = comm.allreduce((float(d[i]), comm.rank), op=MPI.MIN)
    return comm.bcast(np.array(X[i], dtype=float) if comm.rank == best[1] else None, root=best[1])


def support_components(chord_axis: int, held: bool) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]:
    """The components each of the three support points A, B, C holds (the 3-2-1 support of every problem).

    A free body: A holds all three, B (on the chord from A along ``chord_axis``) the two across the
    chord, C (off the chord, in the plane) the normal one: the six rigid motions and nothing more. Held
    ends (rollers on the faces x = min, x = max take u₁): A holds y and z, B and C hold z.
    """
    if held:
        return (1, 2), (2,), (2,)
    return (0, 1, 2), tuple(c for c in (0, 1, 2) if c != chord_axis), (2,)
