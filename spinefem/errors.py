"""Errors a user can act on, and the exit codes the command line maps them to.

- :class:`InputError` (exit 2): bad configuration, option, CSV or task file. Its message is one line
  that names the key or line, what was wrong and the allowed range.
- :class:`ConvergenceError` (exit 3): a load step could not be converged even at the smallest
  increment; the last converged state and completed results are kept on disk.
- a write the machine could not make (disk full, over quota, read-only or failing storage: an
  ``OSError`` of :data:`STORAGE_ERRNOS`, exit 4): :func:`storage_message` is its one line. Files
  are written then renamed, so the completed results (cases) are kept and ``--resume`` continues.
"""

from __future__ import annotations

import errno
import os

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INPUT = 2
EXIT_CONVERGENCE = 3
EXIT_STORAGE = 4

#: errno values of a write that failed for want of storage, not for a fault of spinefem
STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO})


class SpinefemError(Exception):
    """Base of the errors spinefem reports to a user as one line."""

    exit_code = EXIT_FAILURE


class InputError(SpinefemError, ValueError):
    """Invalid user input: the message names the key or line and the fix."""

    exit_code = EXIT_INPUT


class ConvergenceError(SpinefemError, RuntimeError):
    """A load step did not converge down to the smallest allowed increment."""

    exit_code = EXIT_CONVERGENCE


def storage_message(exc: BaseException) -> str | None:
    """The one line for a write that failed for want of storage (None for any other error)."""
    if not isinstance(exc, OSError) or exc.errno not in STORAGE_ERRNOS:
        return None
    what = exc.filename if exc.filename is not None else "a result file"
    reason = exc.strerror or os.strerror(exc.errno)
    return (f"cannot write {what}: {reason}; free space (or choose another --out) and run the "
            "same command again with --resume: completed results are kept")
