"""The project's exception family.

Every error a user can cause (bad config, impossible trim, corrupt log, diverging
aircraft) is an :class:`F16rlError`; the CLI prints its message on one line and exits
with status 2. ``assert`` is only used for internal invariants.
"""


class F16rlError(Exception):
    """Base of all user-facing errors: the message is one line that says what is wrong."""


class ConfigError(F16rlError, ValueError):
    """A configuration value is invalid; the message names the field and the allowed values."""


class TrimError(F16rlError):
    """A flight condition cannot be trimmed."""


class PlantError(F16rlError):
    """The plant cannot be built or stepped as asked (unknown plant, bad dynamics change)."""


class LogError(F16rlError):
    """An MCAP log is missing, empty, truncated, corrupt, of another format, or lacks a record."""


class ReplayMismatch(F16rlError):
    """A replayed episode differs from its log."""


def os_error_message(exc: OSError, where: str | None = None) -> str:
    """One line for an OSError met while reading inputs or writing outputs: the file it names
    (or ``where``, e.g. the output folder, when it names none) and what went wrong. A full
    disk reads "no space left on device while writing ..."."""
    import errno

    target = exc.filename if exc.filename is not None else (where or "the outputs")
    if exc.errno == errno.ENOSPC:
        return f"no space left on device while writing {target}"
    if exc.errno == errno.EDQUOT:
        return f"disk quota exceeded while writing {target}"
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is None:
        return f"{reason} while writing {target}"
    return f"cannot use {target}: {reason}"
