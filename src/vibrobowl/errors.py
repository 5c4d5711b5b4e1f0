"""Errors a user can act on.

Every failure caused by the user's input (a config key, a value, a file) is raised as a
:class:`UserError`; the command line prints its message (no traceback) and exits with
:attr:`UserError.exit_code`.
"""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input; the message says what is wrong and what is allowed."""

    exit_code = 2


class ConfigError(UserError):
    """A config file that is missing, unparsable, or holds a bad key or value."""


class ModelError(UserError):
    """A scenario that is valid key by key but cannot be run (e.g. a motor too weak to start)."""
