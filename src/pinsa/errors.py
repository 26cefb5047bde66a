"""The errors pinsa raises; the CLI turns each into one line on stderr and a non-zero exit."""

#: Exit status of a ``pinsa`` command stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED_EXIT_CODE = 130

#: Exit status when stdout's reader went away (``pinsa bench | head``): 128 + SIGPIPE.
BROKEN_PIPE_EXIT_CODE = 141


class PinsaError(Exception):
    """Base of every error that is meant for a user, not a traceback."""

    exit_code = 1


class InputError(PinsaError):
    """A file, array or argument the user gave is missing, malformed or out of range."""

    exit_code = 2


class ConfigError(InputError):
    """A station file or config value is invalid."""


class PerceptionError(PinsaError):
    """The camera data does not show what is needed (no dough, no markers, no board plane)."""

    exit_code = 3


class SafetyError(PinsaError):
    """A motion target lies outside the safe envelope; nothing was moved."""

    exit_code = 4


class HardwareError(PinsaError):
    """A camera or robot failed (timeout, protective stop, lost connection, render failure)."""

    exit_code = 5
