"""The user's files: a one-line :class:`PathError` for a path that cannot be read, and
:func:`read_limited`, the bounded reader of scenario TOMLs here and of policies and
checkpoints (avsignal.files)."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from avsignal.config.base import ConfigError, short


# --- the user's files: one-line path errors, bounded reads -------------------------------
class PathError(ConfigError):
    """A file-system operation failed on a path the user gave; the message is one line."""


def reason(exc: OSError) -> str:
    """Why an OS call failed, with the path it failed on: 'Permission denied: /x'."""
    why = exc.strerror or str(exc) or type(exc).__name__
    return f"{why}: {exc.filename}" if exc.filename else why


def quoted(path: Any) -> str:
    """A path as it appears in a message: quoted in full (shortened only past 500 chars)."""
    text = os.fspath(path) if isinstance(path, os.PathLike) else str(path)
    return repr(text) if len(text) <= 500 else short(text)


def path_error(where: str, path: Any, allowed: str, exc: OSError) -> PathError:
    """``where=path: must be allowed (reason)`` as a PathError."""
    return PathError(f"{where}={quoted(path)}: must be {allowed} ({reason(exc)})")


def regular_file(path: Path, where: str, max_bytes: int, what: str) -> os.stat_result:
    """The stat of ``path``, a regular file of at most ``max_bytes`` bytes, else a
    ConfigError ``where='path': must be <what> (...)``."""
    shown = f"{where}={quoted(path)}: must be {what}"
    try:
        st = os.stat(path)
    except OSError as exc:
        raise path_error(where, path, what, exc) from None
    except ValueError as exc:  # an embedded NUL byte in the path
        raise ConfigError(f"{shown} ({exc})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise ConfigError(f"{shown} (it is {kind})")
    if st.st_size > max_bytes:
        raise ConfigError(f"{shown} of at most {max_bytes} bytes (it has {st.st_size})")
    return st


def read_limited(path: Path, where: str, max_bytes: int, what: str) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them, else a
    ConfigError ``where='path': must be <what> (...)``."""
    regular_file(path, where, max_bytes, what)
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        raise path_error(where, path, what, exc) from None
    if len(raw) > max_bytes:  # it grew since
        raise ConfigError(f"{where}={quoted(path)}: must be {what} of at most {max_bytes} "
                          f"bytes (it has {len(raw)})")
    return raw
