"""The package's exceptions: every error a user can cause or meet derives from HeapfoamError.

Each class carries the CLI's exit status (docs/design.md, "Exit statuses"): 2 for bad usage and
bad scenes,
1 for failures at run time (a solver, I/O, a held lock)."""


class HeapfoamError(Exception):
    """Base of every error the CLI reports as a message (exit status `exit_status`)."""

    exit_status = 2
    keeps_lines = False  # False: the CLI prints the message on one line


class SceneError(HeapfoamError, ValueError):
    """A scene file is missing, unreadable or holds a value outside what is allowed."""


class OptionError(HeapfoamError, ValueError):
    """A command-line or API option is outside what is allowed."""


class StabilityError(HeapfoamError, ArithmeticError):
    """A computation left its stable range (non-finite values, a blown-up solution)."""

    exit_status = 1


class SolverError(HeapfoamError, RuntimeError):
    """An OpenFOAM tool failed; the message names it and carries the tail of its log, whose
    lines the CLI prints as they are."""

    exit_status = 1
    keeps_lines = True


class LockError(HeapfoamError, RuntimeError):
    """A case or run folder is held by another process; the message names it."""

    exit_status = 1


class RecordError(HeapfoamError, RuntimeError):
    """A file of a run is missing or damaged (a sample cut short, a case's `parameters` gone,
    an unreadable record), or was made from other inputs than today's and is too costly to
    replace unasked; the message names it, what differs and how to make it again."""

    exit_status = 1
