"""Exceptions that the command line turns into one-line messages (exit code 2)."""


class InputError(ValueError):
    """Bad user input: names the file, row, column or option and what was expected."""


class ConvergenceError(RuntimeError):
    """A solver could not converge; carries what was computed before the failure.

    Attributes
    ----------
    partial : object or None
        Whatever the failing solver had already computed (e.g. the accepted time steps),
        so that a caller can keep it.
    """

    def __init__(self, message: str, partial: object | None = None):
        super().__init__(message)
        self.partial = partial
