"""Errors the command line turns into exit statuses (2: bad input, 3: solver stopped)."""

__all__ = ["InputError", "SolverStopped"]


class InputError(ValueError):
    """Bad input: a scene, parameter or mesh file that cannot be used.

    The message is one line naming the file, the key and what was expected.
    """

    def __init__(self, key: str, expected: str, source: str | None = None):
        self.key, self.expected, self.source = key, expected, source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key}: {expected}")


class SolverStopped(RuntimeError):
    """The incremental solve could not go on; converged steps are on disk."""
