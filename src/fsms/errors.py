"""The errors fsms reports to a user.

Every problem with what a user gave fsms (a rig file, an option, a data file, a DAQ
configuration) raises a subclass of :class:`FsmsError`; the command line reports those in
one line with exit code 2. Anything else that escapes is a bug in fsms and is reported as
an internal error. The subclasses keep the built-in base (``ValueError`` or
``RuntimeError``) they always had, so ``except ValueError`` in user code still works.
"""

from __future__ import annotations

__all__ = ["DAQConfigError", "DAQError", "DataError", "FsmsError", "InputError", "ParamsError"]


class FsmsError(Exception):
    """Base of every error fsms reports to a user (a one-line message)."""


class InputError(FsmsError, ValueError):
    """An argument or option value that fsms cannot use; the message names it."""


class ParamsError(InputError):
    """Invalid rig parameters; the message lists every problem found."""


class DataError(InputError):
    """A problem with measured data; the message is one line."""


class DAQConfigError(InputError):
    """Unknown back end, bad configuration, missing driver or device (exit 2, one line)."""


class DAQError(FsmsError, RuntimeError):
    """The device or driver failed during a run (the loop stops with this as the reason)."""
