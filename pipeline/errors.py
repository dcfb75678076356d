"""The package's exceptions: every error a user can cause or meet derives from HeapfoamError."""


class HeapfoamError(Exception):
    """Base of every error the CLI reports as a one-line message (exit status 2)."""


class SceneError(HeapfoamError, ValueError):
    """A scene file is missing, unreadable or holds a value outside what is allowed."""


class OptionError(HeapfoamError, ValueError):
    """A command-line or API option is outside what is allowed."""


class StabilityError(HeapfoamError, ArithmeticError):
    """A computation left its stable range (non-finite values, a blown-up solution)."""


class SolverError(HeapfoamError, RuntimeError):
    """An OpenFOAM tool failed; the message names it and carries the tail of its log."""
