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
