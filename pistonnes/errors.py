"""Errors that the command line reports as one line, without a traceback."""


class PistonnesError(Exception):
    """Base of every error that is the user's to fix (bad config, missing file, ...)."""


class ConfigError(PistonnesError):
    """A configuration key, value or file that cannot be used.

    The message names the key, the value and what was expected; ``key`` is the dotted
    name (``piston.m_pis``) when the problem is one key, so that a loader can add the
    file and line where that key was written.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


class DeviceError(PistonnesError):
    """A compute device that was asked for and is not there."""


class OutputError(PistonnesError):
    """A results folder that cannot be written, or holds another run's results."""


class QueryError(PistonnesError):
    """A question about finished results that they cannot answer: a map or slice outside
    the swept axes or values, a metric the dataset does not hold."""
