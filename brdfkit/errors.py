"""Exceptions raised by brdfkit.

Library functions raise these; only :func:`brdfkit.cli.main` turns them into
exit codes (2 for bad usage or input, 1 for failed checks).
"""


class BrdfkitError(Exception):
    """Base class of every error brdfkit raises on purpose."""


class ParameterError(BrdfkitError, ValueError):
    """A parameter is outside its allowed range or of the wrong kind.

    The message names the parameter, the value received and what is allowed.
    """

    def __init__(self, name, value, allowed):
        self.name, self.value, self.allowed = name, value, allowed
        super().__init__(f"{name}={value!r} is not allowed: {name} must be {allowed}")


class EnvironmentProblem(BrdfkitError, RuntimeError):
    """The machine lacks something brdfkit needs (libLLVM, a variant, a GPU)."""
