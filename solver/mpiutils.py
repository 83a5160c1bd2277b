"""MPI helpers: every scalar is reduced over the communicator, only rank 0 prints, and a failure on
any rank ends every rank (never a hang).

Failing together
----------------
An exception on one rank while the others wait in a collective call (``Barrier``, ``bcast``, a
PETSc scatter) would freeze the job. Two mechanisms prevent that:

- :func:`collective` (a context manager) and :func:`collective_check` are *synchronisation
  points*: every rank arrives, the ranks exchange a failed/ok flag and a one-line message, and if
  any rank failed, every rank raises the same :class:`CollectiveError` -- ordinary ``except``
  clauses then work on all ranks alike. Use them around code that only some ranks run (rank 0
  writing a file) or that may fail on some ranks only (input checks).
- :func:`run_main` wraps the command line's ``main``: an exception that reaches it is exchanged
  the same way; when the other ranks never arrive (they are blocked in a collective call that
  the failing rank skipped), the failing rank prints the message and calls ``MPI_Abort``.

A failing rank waits at most :func:`sync_timeout` seconds (env ``NEMABLEND_SYNC_TIMEOUT``,
default 10) for the others before it aborts; ranks that did not fail wait indefinitely (a slow
rank is not an error). The exchange is a non-blocking ``Iallgather`` on the communicator (on
``COMM_WORLD`` when the communicator is congruent to it, as a mesh's is): every synchronisation
point uses the same exchange, so a failure reported at one of them matches whatever point the
other ranks reach next.

Interrupts
----------
:func:`interrupt_signals` makes SIGINT and SIGTERM raise :class:`Interrupted` (a
``KeyboardInterrupt``) on the main thread while a solve runs; :func:`deferred_interrupts` holds a
signal back until a block that must not be cut (the summary of an interrupt) is complete, and
:func:`poll_interrupts` (once per Newton iteration, inside such a block) stops all ranks together
at a point where none waits for another. What an
interrupted solve writes uses no communication (every rank knows the converged steps), so it is
written even when only some ranks got the signal; :func:`run_main` then ends the job as for any
failure (every rank exits with 130 or 143, or the interrupted rank aborts the job after
:func:`sync_timeout` seconds when the others are blocked in a collective call).

Code that only rank 0 runs inside a :func:`collective` block must not make hidden collective calls:
the first ``import dolfinx`` (or ``petsc4py.PETSc``) initialises PETSc on every rank together, so
import those on all ranks before such a block.
"""
from __future__ import annotations

import os
import sys
import time
import traceback
from contextlib import contextmanager
from typing import Callable, Iterator, Sequence

import numpy as np
from mpi4py import MPI

from nemablend.solver.errors import (  # noqa: F401 - re-exported: the lead's modules import them from here
    EXIT_ERROR,
    EXIT_INTERRUPT,
    EXIT_TERMINATED,
    EXIT_USER,
    CollectiveError,
    CollectiveUserError,
    Interrupted,
    UserError,
    exit_code,
    one_line,
)


def assemble_scalars(msh, integrands, dx, comm: MPI.Comm | None = None):
    """``[∫ g dx for g in integrands]`` from one compiled form (one kernel instead of one per integral).

    The form is ``Σ_i g_i v_i dx`` with v in DG0^n: its assembled vector holds each cell's integral of
    every g_i; summing per component over the owned cells and the ranks gives the integrals, with the
    same quadrature as separate scalar forms (equal to round-off)."""
    import dolfinx.fem.petsc
    import ufl

    from nemablend import compat

    comm = comm or msh.comm
    n = len(integrands)
    V = compat.function_space(msh, "DG", 0, (n,))
    v = ufl.TestFunction(V)
    b = dolfinx.fem.petsc.assemble_vector(compat.form(sum(g * v[i] for i, g in enumerate(integrands)) * dx))
    nloc = V.dofmap.index_map.size_local
    local = b.array[: nloc * n].reshape(-1, n).sum(axis=0)
    b.destroy()
    return [float(x) for x in comm.allreduce(local, op=MPI.SUM)]


def assemble_scalar(form, comm: MPI.Comm | None = None) -> float:
    """Assemble a compiled scalar form and sum the rank-local contributions over ``comm``.

    ``dolfinx.fem.assemble_scalar`` returns only this rank's part (owned cells); forgetting the
    allreduce is the classic parallel bug, so nemablend always goes through this helper.
    """
    import dolfinx.fem

    if comm is None:
        comm = form.mesh.comm if hasattr(form, "mesh") else MPI.COMM_WORLD
    return float(comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM))


_QUIET = False


def set_quiet(quiet: bool) -> None:
    """Silence (or restore) the progress lines of :func:`print0` (``nemablend solve --quiet``)."""
    global _QUIET
    _QUIET = bool(quiet)


def print0(*args, comm: MPI.Comm = MPI.COMM_WORLD, **kwargs) -> None:
    """print() on rank 0 only, flushed (progress lines appear as they happen under mpirun)."""
    if comm.rank == 0 and not _QUIET:
        print(*args, **kwargs, flush=True)
        sys.stdout.flush()


def allmax(x: float, comm: MPI.Comm = MPI.COMM_WORLD) -> float:
    """Global maximum of a rank-local value (nan-safe: nan wins)."""
    v = comm.allgather(float(x))
    return float("nan") if any(np.isnan(v)) else float(max(v))


def allmin(x: float, comm: MPI.Comm = MPI.COMM_WORLD) -> float:
    """Global minimum of a rank-local value (nan-safe: nan wins)."""
    v = comm.allgather(float(x))
    return float("nan") if any(np.isnan(v)) else float(min(v))


class Timer:
    """Accumulates wall time per named phase, e.g. ``with timer("assemble"): ...``."""

    def __init__(self) -> None:
        self.phases: dict[str, float] = {}
        self.t0 = time.perf_counter()

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t = time.perf_counter()
        try:
            yield
        finally:
            self.phases[name] = self.phases.get(name, 0.0) + time.perf_counter() - t

    def summary(self) -> dict[str, float]:
        """Per-phase times plus ``total`` since construction (max over ranks is the caller's job)."""
        out = dict(self.phases)
        out["total"] = time.perf_counter() - self.t0
        return out


# --------------------------------------------------------------------------------------------
# Interrupts
# --------------------------------------------------------------------------------------------

_defer_depth = 0  # > 0: inside deferred_interrupts
_pending_signal: int | None = None  # a signal that arrived while deferred


def _on_signal(signum: int, frame) -> None:  # noqa: ARG001 - the signal module's signature
    global _pending_signal
    if _defer_depth > 0:
        _pending_signal = signum
        return
    raise Interrupted(signum)


def poll_interrupts(comm) -> None:
    """Raise :class:`Interrupted` on every rank of ``comm`` if a signal is held on any (collective)."""
    global _pending_signal
    signum = comm.allreduce(_pending_signal or 0, op=MPI.MAX)
    if signum:
        _pending_signal = None
        raise Interrupted(signum)


@contextmanager
def interrupt_signals() -> Iterator[None]:
    """While the block runs, SIGINT and SIGTERM raise :class:`Interrupted` on the main thread.

    A signal that is ignored (``nohup``, SIGINT of a background job) stays ignored, a handler that
    someone else installed stays installed; the previous handlers are restored at the end. Off the
    main thread (where Python cannot install handlers) the block runs unchanged.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {}
    for sig, ours in ((signal.SIGINT, (signal.default_int_handler, signal.SIG_DFL)),
                      (signal.SIGTERM, (signal.SIG_DFL,))):
        current = signal.getsignal(sig)
        if current in ours:
            saved[sig] = current
            signal.signal(sig, _on_signal)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


@contextmanager
def deferred_interrupts() -> Iterator[None]:
    """A signal that arrives during the block is raised (as :class:`Interrupted`) when the block ends,
    or earlier, on every rank together, by :func:`poll_interrupts`.

    For blocks that must complete on every rank once started: a set of files that belong together,
    or collective calls (an interrupt inside one would leave the other ranks waiting; a Python signal
    handler runs only between calls into C, so a rank blocked in a reduction would not even see it).
    Loops of collective calls (the Newton iterations) poll at a point every rank reaches. Nestable.
    """
    global _defer_depth, _pending_signal
    _defer_depth += 1
    try:
        yield
    finally:
        _defer_depth -= 1
        if _defer_depth == 0 and _pending_signal is not None:
            signum, _pending_signal = _pending_signal, None
            raise Interrupted(signum)


# --------------------------------------------------------------------------------------------
# Failing together
# --------------------------------------------------------------------------------------------

#: longest message (UTF-8 bytes) a rank can send at a synchronisation point; longer ones are cut
MESSAGE_BYTES = 1000
#: prefix of every error line
PROG = "nemablend"

_debug: bool | None = None  # set by run_main; None: the environment decides


def debug_enabled() -> bool:
    """Whether tracebacks are shown: ``run_main(..., debug=True)``, ``--debug`` or env ``NEMABLEND_DEBUG=1``."""
    if _debug is not None:
        return _debug
    return os.environ.get("NEMABLEND_DEBUG", "").strip().lower() not in ("", "0", "false", "no")


def sync_timeout() -> float:
    """Seconds a failing rank waits for the others at a synchronisation point before it aborts."""
    try:
        return max(0.0, float(os.environ.get("NEMABLEND_SYNC_TIMEOUT", "10")))
    except ValueError:
        return 10.0


def error_line(message: str, rank: int = 0) -> str:
    """The one line a failed run prints: ``nemablend: error: ...`` or ``nemablend: error (rank k): ...``."""
    where = "" if rank == 0 else f" (rank {rank})"
    return f"{PROG}: error{where}: {message}"


def _exchange_comm(comm: MPI.Comm) -> MPI.Comm:
    """COMM_WORLD when ``comm`` has the same processes in the same order (local check, no communication).

    A mesh's communicator is a duplicate of the world's: exchanging on one communicator
    everywhere lets a failure reported in the CLI wrapper meet a synchronisation point of a solver.
    """
    if comm is MPI.COMM_WORLD:
        return comm
    try:
        # unbound call: a classmethod (comm1, comm2) in mpi4py 3, a method (self, comm) in mpi4py 4
        if MPI.Comm.Compare(comm, MPI.COMM_WORLD) in (MPI.IDENT, MPI.CONGRUENT):
            return MPI.COMM_WORLD
    except (MPI.Exception, TypeError):  # pragma: no cover - inter-communicators and the like
        pass
    return comm


def _encode(message: str) -> bytes:
    raw = message.encode("utf-8", "replace")[:MESSAGE_BYTES]
    return raw.decode("utf-8", "ignore").encode("utf-8")  # do not cut a character in half


def exchange_status(comm: MPI.Comm, failure: tuple[int, str] | None,
                    timeout: float | None = None) -> list[tuple[int, int, str]] | None:
    """The synchronisation point under every mechanism here: all ranks post their status.

    Args:
        comm: the communicator (every rank of it must call this, or a failing rank times out).
        failure: ``(exit_code, one_line_message)`` if this rank failed, None if it is fine.
        timeout: seconds to wait for the other ranks; None waits indefinitely.

    Returns:
        ``[(rank, exit_code, message), ...]`` of the failed ranks in rank order (empty: all fine), the
        same list on every rank; or None when ``timeout`` passed before every rank arrived.
    """
    comm = _exchange_comm(comm)
    if comm.size == 1:
        return [] if failure is None else [(0, int(failure[0]), failure[1])]
    send = np.zeros(2 + MESSAGE_BYTES, dtype=np.uint8)
    if failure is not None:
        code, message = failure
        send[0] = 1
        send[1] = int(code) & 0xFF
        raw = _encode(message)
        send[2:2 + len(raw)] = np.frombuffer(raw, dtype=np.uint8)
    recv = np.zeros((comm.size, send.size), dtype=np.uint8)
    req = comm.Iallgather(send, recv)
    deadline = None if timeout is None else time.monotonic() + timeout
    spin_until = time.monotonic() + 1e-3  # ranks that arrive together: answer in microseconds
    pause = 5e-5
    while not req.Test():  # then poll with a growing sleep: a waiting rank does not burn a core
        now = time.monotonic()
        if deadline is not None and now > deadline:
            return None  # the request stays pending: the caller aborts the job
        if now > spin_until:
            time.sleep(pause)
            pause = min(2 * pause, 5e-3)
    out = []
    for rank, row in enumerate(recv):
        if row[0]:
            out.append((rank, int(row[1]), bytes(row[2:]).rstrip(b"\0").decode("utf-8", "replace")))
    return out


def abort(comm: MPI.Comm, message: str, code: int = EXIT_ERROR, exc: BaseException | None = None) -> None:
    """Last resort: print the error line of this rank (and the traceback in debug mode), then end the job.

    Under MPI (size > 1) this calls ``comm.Abort(code)``: every rank is killed and ``mpirun``
    exits with ``code``. Serially it raises ``SystemExit(code)``.
    """
    if exc is not None and debug_enabled():
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    sys.stdout.flush()
    if message:
        print(error_line(message, comm.rank), file=sys.stderr, flush=True)
    sys.stderr.flush()
    if comm.size > 1:
        # let mpirun's output forwarding pass the line on before the job is torn down (Open MPI 5
        # dropped the end of a long traceback's output otherwise)
        time.sleep(0.5)
        comm.Abort(int(code) or EXIT_ERROR)
    raise SystemExit(int(code))


def _raise_agreed(failures: list[tuple[int, int, str]], local: BaseException | None) -> None:
    rank, code, message = failures[0]
    if isinstance(local, CollectiveError) and (local.rank, local.message) == (rank, message):
        raise local  # already the agreed error (a nested synchronisation point)
    cls = CollectiveUserError if code == EXIT_USER else CollectiveError
    err = cls(message, rank=rank, code=code)
    if local is not None:
        raise err from local
    raise err


def _synchronise(comm: MPI.Comm, failure: tuple[int, str] | None, exc: BaseException | None = None) -> None:
    """Exchange this rank's state; raise the agreed CollectiveError on every rank if any failed."""
    failures = exchange_status(comm, failure, sync_timeout() if failure is not None else None)
    if failures is None:  # the others are blocked elsewhere (a collective this rank skipped)
        abort(comm, failure[1], failure[0], exc)
    if failures:
        _raise_agreed(failures, exc)


@contextmanager
def collective(comm: MPI.Comm | None = None, where: str = "") -> Iterator[None]:
    """A block that fails on every rank if it fails on any: ``with collective(comm, "writing x"): ...``.

    Every rank must enter and leave the block (it ends with a synchronisation point, so it also
    acts as a barrier). An ``Exception`` raised in the block on any rank makes every rank raise the
    same :class:`CollectiveError` (:class:`CollectiveUserError` if the origin was a
    :class:`UserError`), chained to the original on the rank where it happened. Its message is
    ``"{where}: {Type}: {text}"`` (a :class:`UserError`'s text stays unprefixed).

    The block may contain collective calls, but if a rank fails before one that the other ranks
    reach, those ranks cannot arrive: the failing rank then aborts the job after
    :func:`sync_timeout` seconds (same message, no hang).
    """
    comm = MPI.COMM_WORLD if comm is None else comm
    try:
        yield
    except Exception as exc:  # noqa: BLE001 - any failure is reported to every rank
        if isinstance(exc, (UserError, CollectiveError)) or not where:
            message = one_line(exc)
        else:
            message = f"{where}: {one_line(exc)}"
        _synchronise(comm, (exit_code(exc), message), exc)
        raise  # pragma: no cover - _synchronise always raises when this rank failed
    _synchronise(comm, None)


def collective_check(ok: bool, message: str, comm: MPI.Comm | None = None, *, user: bool = False) -> None:
    """Every rank states whether a condition holds; if it fails on any, every rank raises.

    Args:
        ok: this rank's verdict.
        message: the one-line message if ``ok`` is false here (ignored otherwise).
        comm: the communicator; every rank of it must call.
        user: the failure is the user's (raise :class:`CollectiveUserError`, exit code 2).

    Raises:
        CollectiveError: on every rank, with the message of the lowest failing rank.
    """
    comm = MPI.COMM_WORLD if comm is None else comm
    _synchronise(comm, None if ok else (EXIT_USER if user else EXIT_ERROR, " ".join(str(message).split())))


def run_main(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None,
             comm: MPI.Comm | None = None, *, debug: bool | None = None) -> int:
    """Run ``main(argv)`` so that any failure on any rank ends all ranks with one line and an exit code.

    Use as ``sys.exit(run_main(_main, argv))`` in the console script. Outcomes:

    - all ranks succeed: returns ``main``'s return value (None → 0) on each rank.
    - an exception on some ranks, and every rank reaches the end of ``main`` or a synchronisation
      point: rank 0 prints ``nemablend: error: <message>`` (``error (rank k)`` when rank k ≠ 0 failed
      first) to stderr, and every rank returns the same exit code.
    - the other ranks cannot arrive (blocked in a collective call): the failing rank prints that
      line itself and calls ``MPI_Abort(code)``; ``mpirun`` exits with ``code`` (after its own notice).

    Exit codes: :data:`EXIT_USER` (2) for a :class:`UserError`, :data:`EXIT_ERROR` (1) for any
    other exception, :data:`EXIT_INTERRUPT` (130) for Ctrl-C (SIGINT), :data:`EXIT_TERMINATED` (143) for
    SIGTERM (:func:`interrupt_signals`); a ``SystemExit`` keeps its code
    (argparse's own message is not repeated). Tracebacks are printed (by the rank that raised,
    before the line) only in debug mode: ``debug=True``, ``--debug`` in ``argv`` or env
    ``NEMABLEND_DEBUG=1``; a :class:`UserError` never shows one.

    Args:
        main: the real entry point, called as ``main(argv)``.
        argv: the arguments (None: ``sys.argv[1:]``, which ``main`` then reads itself).
        comm: the communicator of the run (default COMM_WORLD).
        debug: force debug mode on or off (None: ``--debug`` / ``NEMABLEND_DEBUG``).
    """
    global _debug
    comm = MPI.COMM_WORLD if comm is None else comm
    args = list(sys.argv[1:] if argv is None else argv)
    _debug = debug if debug is not None else ("--debug" in args or None)
    if _debug is None:
        _debug = debug_enabled()
    exc: BaseException | None = None
    try:
        code = main(argv)
        code = 0 if code is None else int(code)
    except CollectiveError as err:  # every rank has it already: no further exchange
        if _debug and err.__cause__ is not None:
            traceback.print_exception(type(err), err, err.__traceback__, file=sys.stderr)
        sys.stdout.flush()
        if comm.rank == 0:
            print(error_line(err.message, err.rank), file=sys.stderr, flush=True)
        return err.code
    except BaseException as err:  # noqa: BLE001 - SystemExit and Ctrl-C included: the others must know
        exc, code = err, exit_code(err)
        if _debug and not isinstance(err, (UserError, SystemExit, KeyboardInterrupt)):
            traceback.print_exception(type(err), err, err.__traceback__, file=sys.stderr)
    failure = None if code == 0 else (code, one_line(exc) if exc is not None else "")
    failures = exchange_status(comm, failure, sync_timeout() if failure is not None else None)
    if failures is None:
        abort(comm, failure[1], failure[0])  # the traceback (debug) is printed above already
    if not failures:
        return 0
    rank, code, message = failures[0]
    sys.stdout.flush()
    if comm.rank == 0 and message:
        print(error_line(message, rank), file=sys.stderr, flush=True)
    return code
