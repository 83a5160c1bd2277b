"""The exceptions that decide how a nemablend run ends (no MPI, no dolfinx: importable anywhere).

- :class:`UserError`: the input is wrong (a bad option, a missing file, an output folder that
  is not allowed). The run ends with exit code :data:`EXIT_USER` and one line, no traceback.
- :class:`CollectiveError`: raised on *every* rank, with the same message, when any rank failed
  at a synchronisation point (:func:`nemablend.solver.mpiutils.collective`). It carries the rank
  where the failure happened and the exit code the run should end with.
- :class:`Interrupted` (a ``KeyboardInterrupt``): SIGINT or SIGTERM during a solve (the handlers of
  :func:`nemablend.solver.mpiutils.interrupt_signals`); exit code :data:`EXIT_INTERRUPT` (SIGINT)
  or :data:`EXIT_TERMINATED` (SIGTERM), the shell's 128 + signal number.
- Anything else is a bug or a numerical failure: exit code :data:`EXIT_ERROR`.
"""
from __future__ import annotations

#: exit code of a run that failed on an exception that is not a :class:`UserError`
EXIT_ERROR = 1
#: exit code of a run refused because of its input (:class:`UserError`); argparse uses 2 as well
EXIT_USER = 2
#: exit code after Ctrl-C (the shell convention 128 + SIGINT)
EXIT_INTERRUPT = 130
#: exit code after SIGTERM (128 + SIGTERM)
EXIT_TERMINATED = 143
#: signal numbers → names of the signals that end a solve gracefully (POSIX numbers; no ``signal`` import)
SIGNAL_NAMES = {2: "SIGINT", 15: "SIGTERM"}


class UserError(ValueError):
    """Wrong input: the message alone tells the user what to change (no traceback is shown)."""


class CollectiveError(RuntimeError):
    """A failure on some rank, raised identically on every rank of the communicator.

    Attributes:
        message: the one-line message (``str(err)`` is the same).
        rank: the rank where the failure happened (the lowest one if several failed).
        code: the exit code the run should end with (:data:`EXIT_USER` or :data:`EXIT_ERROR`).
    """

    def __init__(self, message: str, rank: int = 0, code: int = EXIT_ERROR) -> None:
        super().__init__(message)
        self.message = message
        self.rank = int(rank)
        self.code = int(code)


class CollectiveUserError(CollectiveError, UserError):
    """A :class:`CollectiveError` whose origin was a :class:`UserError` (``except UserError`` catches it)."""

    def __init__(self, message: str, rank: int = 0, code: int = EXIT_USER) -> None:
        super().__init__(message, rank, code)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (raised by the handler on the main thread, like Ctrl-C's KeyboardInterrupt).

    A ``KeyboardInterrupt`` so that no ``except Exception`` swallows it and every ``except
    KeyboardInterrupt`` treats SIGTERM like Ctrl-C.

    Attributes:
        signum: the signal number (2: SIGINT, 15: SIGTERM).
        message: the one-line message (empty: "interrupted (SIGNAME)").
    """

    def __init__(self, signum: int = 2, message: str = "") -> None:
        self.signum = int(signum)
        self.message = message or f"interrupted ({self.signal_name})"
        super().__init__(self.message)

    @property
    def signal_name(self) -> str:
        return SIGNAL_NAMES.get(self.signum, f"signal {self.signum}")

    @property
    def code(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def exit_code(exc: BaseException) -> int:
    """The exit code a run should end with after ``exc``."""
    if isinstance(exc, CollectiveError):
        return exc.code
    if isinstance(exc, UserError):
        return EXIT_USER
    if isinstance(exc, Interrupted):
        return exc.code
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPT
    if isinstance(exc, SystemExit):
        if exc.code is None:
            return 0
        return exc.code if isinstance(exc.code, int) else EXIT_ERROR
    return EXIT_ERROR


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line: a user's message as is, otherwise prefixed by the type.

    ``UserError("...")`` gives its text; ``KeyError('x')`` gives ``KeyError: 'x'``. Newlines and
    runs of blanks (PETSc's multi-line messages) collapse to single spaces.
    """
    if isinstance(exc, SystemExit):
        text = exc.code if isinstance(exc.code, str) else ""
    elif isinstance(exc, Interrupted):
        text = exc.message
    elif isinstance(exc, KeyboardInterrupt):
        text = "interrupted (SIGINT)"
    elif isinstance(exc, UserError):
        text = str(exc)
    else:
        text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return " ".join(str(text).split())
