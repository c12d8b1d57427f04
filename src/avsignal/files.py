"""File output and input, guarded.

* Atomic output: every file the project writes goes through a temp file and a rename.
* File-system errors on a path the user gave become one-line
  :class:`~avsignal.config.PathError` s naming the path and the reason (the CLI prints them
  and exits with status 2); they and the bounded reader of the user's files
  (:func:`~avsignal.config.read_limited`: regular files of limited size) are the
  configuration's, which reads scenario files with them.
* Strict JSON input (policies, checkpoints): read with ``read_limited`` and parsed with no
  NaN / Infinity, no number of more than 40 digits, no nesting deeper than the parser allows.
* Locked folders (:class:`LockedFolder`, :class:`Staging`): a run is produced in a private
  folder beside its run directory, locked while its process lives, so that the next run
  on the same ``--out`` can tell a killed run's leftovers from a live one's and remove
  them; the environment's temporary folders work the same way.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from avsignal.config import ConfigError, path_error, quoted, read_limited, short

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; stale staging folders are then kept
    fcntl = None  # type: ignore[assignment]


def file_sha256(path: str | os.PathLike[str], where: str, allowed: str) -> str:
    """The sha256 of a file's bytes; a PathError ``where=path: must be allowed (...)``."""
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise path_error(where, path, allowed, exc) from None


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> None:
    """Write ``data`` to a unique temporary file beside ``path``, then rename over it."""
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_temp_files(folder: Path) -> None:
    """Remove the temp files :func:`atomic_write` leaves when killed mid-write
    (``.<name>.<random>.tmp``); call it only where no other process writes."""
    try:
        entries = list(Path(folder).iterdir())
    except FileNotFoundError:
        return
    for p in entries:
        if p.name.startswith(".") and p.name.endswith(".tmp") and p.is_file():
            p.unlink(missing_ok=True)


def out_path(value: str | os.PathLike[str], where: str = "--out") -> Path:
    """``value`` as a run directory path; a ConfigError for '', '.', '..', '/', the current
    directory or one of its parents (a run directory is replaced as a whole)."""
    text = os.fspath(value)
    if "\0" in text:
        raise ConfigError(f"{where}={quoted(text)}: must be a path without NUL bytes")
    path = Path(text)
    if not text.strip() or path.name in ("", ".."):
        raise ConfigError(f"{where}={quoted(text)}: must name a run directory (a new or "
                          "existing folder, not '', '.', '..' or '/')")
    try:
        cwd, full = Path.cwd().resolve(), path.resolve()
    except OSError:  # no current directory: nothing to protect
        return path
    if full == cwd or full in cwd.parents:
        raise ConfigError(f"{where}={quoted(text)}: must not be the current directory or "
                          "one of its parents (a run directory is replaced as a whole)")
    check_sumo_dir(full, where)
    return path


# SUMO reads a comma in a file option as a separator of several files
NO_COMMA = "must hold no ',' (SUMO reads a comma in a file name as a list of files)"


def check_sumo_dir(path: Path, where: str) -> None:
    """A ConfigError if SUMO could not be given files in ``path`` (resolved)."""
    if "," in str(path):
        raise ConfigError(f"{where}={quoted(str(path))}: {NO_COMMA}")


MAX_DIGITS = 40  # a JSON integer's digits: 39 hold the 128-bit state of numpy's PCG64


class _Refused(ValueError):
    pass


def _parse_int(s: str) -> int:
    if len(s.lstrip("-")) > MAX_DIGITS:
        raise _Refused(f"an integer of {len(s.lstrip('-'))} digits (at most {MAX_DIGITS})")
    return int(s)


def _parse_float(s: str) -> float:
    if len(s) > MAX_DIGITS + 10:
        raise _Refused(f"a number written with {len(s)} characters")
    x = float(s)
    if x in (float("inf"), float("-inf")):
        raise _Refused(f"{short(s)}, beyond the range of a float")
    return x


def _parse_constant(s: str) -> Any:
    raise _Refused(f"{s}, not a finite number")


def read_json(path: Path, where: str, max_bytes: int, what: str) -> Any:
    """JSON from ``path``, read with :func:`read_limited` and parsed strictly."""
    raw = read_limited(path, where, max_bytes, what)
    try:
        return json.loads(raw.decode("utf-8"), parse_int=_parse_int, parse_float=_parse_float,
                          parse_constant=_parse_constant)
    except _Refused as exc:
        detail = f"it holds {exc}"
    except json.JSONDecodeError as exc:
        detail = str(exc)
    except UnicodeDecodeError as exc:
        detail = f"not UTF-8: {exc.reason} at byte {exc.start}"
    except RecursionError:
        detail = "nested deeper than any policy"
    except ValueError as exc:
        detail = str(exc).splitlines()[0][:120]
    raise ConfigError(f"{where}={quoted(path)}: must be {what} ({detail})")


# --- locked folders ----------------------------------------------------------------------
class LockedFolder:
    """A private folder ``<parent>/<prefix><token>``, locked while this process lives.

    Beside the folder sits its lock ``<prefix><token>.lock``, an flock held open until
    :meth:`release`. A lock nobody holds means its process died (``kill -9`` included):
    :meth:`clean_stale` then removes the folder (:meth:`_stale` says how).
    """

    def __init__(self, parent: Path, prefix: str) -> None:
        fd, lock = tempfile.mkstemp(prefix=prefix, suffix=".lock", dir=parent)
        self._fd: int | None = fd
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        self.lock = Path(lock)
        self.path = self.lock.with_name(self.lock.name[: -len(".lock")])
        self.path.mkdir(mode=0o700)

    @classmethod
    def clean_stale(cls, parent: Path, prefix: str, lockless: bool = False,
                    **kw: Any) -> list[Path]:
        """Remove the folders ``<prefix>*`` in ``parent`` whose lock no live process holds
        (``lockless``: also folders with no lock at all); returns the folders removed."""
        try:
            entries = [p for p in Path(parent).iterdir() if p.name.startswith(prefix)]
        except (FileNotFoundError, NotADirectoryError):
            return []
        removed = []
        names = {p.name for p in entries}
        for p in entries:
            if p.name.endswith(".lock"):
                fd = _take(p)
                if fd is None:  # its process lives (or it is gone already)
                    continue
                try:
                    folder = p.with_name(p.name[: -len(".lock")])
                    cls._stale(folder, **kw)
                    if folder.is_dir():
                        shutil.rmtree(folder, ignore_errors=True)
                        removed.append(folder)
                    p.unlink(missing_ok=True)
                finally:
                    os.close(fd)
            elif (lockless and p.is_dir() and not p.name.endswith(".old")
                  and f"{p.name}.lock" not in names):
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
        return removed

    @classmethod
    def _stale(cls, folder: Path, **kw: Any) -> None:
        """What else to tidy for a stale ``folder`` before it is removed."""

    def release(self) -> None:
        """Remove the folder (unless moved away) and the lock, and let go of it."""
        shutil.rmtree(self.path, ignore_errors=True)
        self.lock.unlink(missing_ok=True)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class Staging(LockedFolder):
    """The locked folder beside a run directory ``out`` that a run is built in.

    For a token T: ``.<out>.staging-T`` with its lock, and, while ``out`` is replaced,
    ``.<out>.staging-T.old`` (the previous run). The next run on the same ``out`` removes a
    killed run's leftovers (:meth:`clean`): its folder, and its ``.old``, which is put back
    as ``out`` if the kill fell between the two renames of :meth:`swap_into`.
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        super().__init__(self.out.parent, self.prefix(self.out))

    @staticmethod
    def prefix(out: Path) -> str:
        return f".{Path(out).name}.staging-"

    @classmethod
    def clean(cls, out: Path) -> list[Path]:
        """Remove what killed runs into ``out`` left beside it (folders an older avsignal
        made without a lock too); returns the folders removed."""
        out = Path(out)
        return cls.clean_stale(out.parent, cls.prefix(out), lockless=True, out=out)

    @classmethod
    def _stale(cls, folder: Path, out: Path | None = None, **kw: Any) -> None:
        backup = folder.with_name(folder.name + ".old")
        if out is not None and backup.is_dir():
            if out.exists():
                shutil.rmtree(backup, ignore_errors=True)
            else:  # killed between the two renames: the previous run comes back
                os.replace(backup, out)

    def swap_into(self) -> None:
        """Make the staging folder ``out``: an existing ``out`` is renamed aside first and
        removed only once the new run is in place, so no run is ever a mix of two."""
        self.path.chmod(0o755)  # made private
        backup = None
        if self.out.exists():
            backup = self.path.with_name(self.path.name + ".old")
            os.replace(self.out, backup)
        os.replace(self.path, self.out)
        if backup is not None:
            shutil.rmtree(backup)


def newest_checkpoint(out: Path, max_bytes: int) -> tuple[Path, str, Any]:
    """The newest ``checkpoints/block*.json`` of the run ``out`` (the names sort by block):
    its path, its ``--resume=...`` label for errors and its JSON, read strictly; a
    one-line ConfigError if there is none."""
    files = sorted((out / "checkpoints").glob("block*.json"))
    if not files:
        raise ConfigError(f"--resume: {str(out)!r} has no checkpoints to resume from")
    return (files[-1], f"--resume={str(files[-1])!r}",
            read_json(files[-1], "--resume", max_bytes, "a complete checkpoint"))


def _take(lock: Path) -> int | None:
    """An open descriptor holding ``lock`` if no live process holds it, else None (also
    when it cannot be opened, or without fcntl: then every lock counts as held)."""
    if fcntl is None:
        return None
    try:
        fd = os.open(lock, os.O_RDWR)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def check_out_dir(out: Path, overwrite: bool) -> None:
    """A ConfigError unless ``out`` is new, empty, or may be overwritten."""
    out = out_path(out)
    where = f"--out={str(out)!r}"
    try:
        if out.exists() and not out.is_dir():
            raise ConfigError(f"{where}: must be a directory, not a file")
        if out.is_dir():
            if os.path.ismount(out):
                raise ConfigError(f"{where}: must not be a mount point (a run directory is "
                                  "replaced as a whole; use a folder inside it)")
            if any(out.iterdir()) and not overwrite:
                raise ConfigError(f"{where}: must be a new or empty directory "
                                  "(or pass --overwrite)")
    except OSError as exc:
        raise path_error("--out", out, "a readable directory", exc) from None
    parent = out.parent
    for p in (parent, *parent.parents):  # the nearest existing ancestor must be writable
        if p.exists():
            if not p.is_dir():
                raise ConfigError(f"{where}: must be inside a directory ({str(p)!r} is a file)")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ConfigError(f"{where}: must be in a writable directory ({str(p)!r} "
                                  "is not writable)")
            break


def prepare_run_dir(out: Path, resume: bool, overwrite: bool) -> None:
    """Checks ``out`` for a new training (empty or absent; with ``overwrite``, emptied) or
    for ``resume`` (a training run's), then makes ``out/checkpoints``."""
    where = f"--out={str(out)!r}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{where}: must be a directory, not a file")
    if out.exists() and any(out.iterdir()):
        if not (out / "training.csv").exists() and not (out / "checkpoints").is_dir():
            raise ConfigError(f"{where}: must be a new, empty or training run directory")
        if not (resume or overwrite):
            raise ConfigError(f"{where}: holds a training run; pass --resume to continue it "
                              "or --overwrite to start again")
        # temp files of writes a kill interrupted (the run itself is never half-written)
        remove_temp_files(out)
        remove_temp_files(out / "checkpoints")
    if not resume and overwrite and out.exists():
        shutil.rmtree(out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)


def csv_prefix(path: Path, rows: int, header: str, what: str) -> str:
    """A CSV log's header and its first ``rows`` rows (``header`` if it does not exist
    yet), where a resumed run goes on from; a ConfigError if it has fewer than ``what``
    (its checkpoint) counts."""
    lines = path.read_text().splitlines(keepends=True) if path.exists() else []
    head, body = (lines[0] if lines else header), lines[1:rows + 1]
    if len(body) != rows:
        raise ConfigError(f"--resume: {path.name} has {len(body)} rows before {what}")
    return head + "".join(body)
