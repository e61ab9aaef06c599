"""Errors that reach the user as one line (see SPEC §4: bad input never gives a traceback)."""

__all__ = ["ReflectfitError", "InputError"]


class ReflectfitError(Exception):
    """An error with a message meant for the user: the command prints it on one line and exits non-zero."""


class InputError(ReflectfitError):
    """A file or argument given by the user is missing, unreadable or inconsistent."""
