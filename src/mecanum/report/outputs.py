"""Output files that appear whole, with the user's permissions, and a run's files that appear together.

One file — :func:`atomic_file`: the bytes go to a new temporary file beside the target, created
with mode ``0o666`` so the kernel applies the umask (``0644`` under ``022``, as ``open`` would; not
``mkstemp``'s ``0600``), are flushed and ``fsync``'d, renamed over the target (``os.replace``,
atomic on POSIX) and the folder is ``fsync``'d. A reader sees the old file or the new one, never a
truncated one, and a temporary never carries a final name.

A run's files — :class:`OutputFolder`: POSIX cannot rename several files at once, so a run's files
are made to appear together by a commit protocol inside the output folder ``out``:

An output may be a folder (a rosbag2 bag): it is renamed in as a whole, the previous run's folder
of that name set aside into the commit folder first (a folder cannot be renamed over a non-empty
one); the manifest gives its bytes as the sum of its files'.

1. every file is written into a hidden staging folder ``out/.mecanum-stage-<id>/`` that holds a
   lock (``flock``) for as long as its process lives; with the files, the staging folder gets the
   run's manifest ``<command>.manifest.json`` (names and sizes in bytes) and ``.remove`` (the files
   of the previous run of the same command that this run does not rewrite);
2. **commit**: the staging folder is renamed ``out/.mecanum-commit-<id>/`` (one atomic rename);
3. the previous manifest is removed, then the files listed in ``.remove``, then each new file is
   renamed into ``out``, the new manifest last; the commit folder is removed.

A kill (even ``kill -9``) before step 2 leaves the previous outputs untouched (the staging folder is
removed by the next command writing into ``out``); after it, the next command rolls the commit
forward (:func:`recover`), so its outputs are exactly the new run's. In between, the folder is
complete whenever ``<command>.manifest.json`` is there: then every file it lists is there, whole,
with that size, and no other output of that command's previous run is left beside them. While a
commit folder is in ``out`` and the manifest is missing, the folder is in transition (a window of a
few renames). Commits into one folder are serialised by an ``flock`` on the folder.

Only the standard library is used here, so the command line can prepare ``out`` before loading
numpy or matplotlib.
"""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import shutil
import signal
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

try:  # POSIX; elsewhere, staging folders are not locked (and never taken for stale)
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "STAGE_PREFIX",
    "COMMIT_PREFIX",
    "manifest_name",
    "atomic_file",
    "fsync_dir",
    "OutputFolder",
    "recover",
    "read_manifest",
]

STAGE_PREFIX = ".mecanum-stage-"
COMMIT_PREFIX = ".mecanum-commit-"
_LOCK = ".lock"
_REMOVE = ".remove"
#: Temporaries of earlier versions, written beside their target: ``.<name>.<random>.tmp|png|gif``.
_LEGACY_TEMP = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{6,}\.(tmp|png|gif)$")


def manifest_name(command: str) -> str:
    """The manifest of ``command``'s outputs in its folder, e.g. ``simulate.manifest.json``."""
    return f"{command}.manifest.json"


def fsync_dir(folder: str | Path) -> None:
    """``fsync`` a folder, so the renames and removals in it survive a crash (no-op where the OS
    cannot open folders)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - file systems without directory fsync
        pass
    finally:
        os.close(fd)


def _new_temp(folder: Path, name: str) -> tuple[int, Path]:
    """Create a new hidden file ``.<name>.<random>.tmp`` in ``folder`` with mode 0o666 & ~umask."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = folder / f".{name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:  # pragma: no cover - 2**-32 per try
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(folder))  # pragma: no cover


@contextmanager
def atomic_file(path: str | Path) -> Iterator[IO[bytes]]:
    """A binary file whose bytes replace ``path`` as a whole when the block completes.

    The temporary file is created beside ``path`` with the umask's permissions, ``fsync``'d before
    the rename, and the folder after it. When the block raises (an exception, Ctrl-C), the
    temporary file is removed and ``path`` is left as it was.
    """
    target = Path(path)
    fd, tmp = _new_temp(target.parent, target.name)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(target.parent)


def handled_signals() -> list[int]:
    """The signals a command cleans up after (SIGTERM, SIGHUP, SIGINT), those this platform has."""
    return [getattr(signal, n) for n in ("SIGTERM", "SIGHUP", "SIGINT") if hasattr(signal, n)]


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGTERM, SIGHUP and SIGINT wait until the block is done (then reach their handlers): a
    commit is not cut in two by a signal (``kill -9`` still can: :func:`recover` finishes it)."""
    wanted = handled_signals()
    pending: list[int] = []
    try:
        previous = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in wanted}
    except ValueError:  # not the main thread: signals go to the main thread's handlers anyway
        previous = {}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in pending:
            signal.raise_signal(s)


def _lock(path: Path, blocking: bool) -> int | None:
    """An exclusive ``flock`` on ``path`` (a file or folder): the open descriptor, or None when
    another process holds it (non-blocking) or locks are not available."""
    if fcntl is None:  # pragma: no cover
        return None
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except OSError:
        os.close(fd)
        if blocking:  # pragma: no cover - a file system without flock: go on unlocked
            return -1
        return None
    return fd


def _unlock(fd: int | None) -> None:
    if fd is not None and fd >= 0:
        os.close(fd)  # closing the descriptor releases the flock


def read_manifest(folder: str | Path, command: str) -> dict | None:
    """The manifest of ``command``'s outputs in ``folder`` (``{"command", "files": [{"name",
    "bytes"}]}``), or None when there is none (no run yet, or a commit in transition)."""
    try:
        doc = json.loads((Path(folder) / manifest_name(command)).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and isinstance(doc.get("files"), list) else None


def _manifest_files(doc: dict | None) -> list[str]:
    if doc is None:
        return []
    names = [f.get("name") for f in doc["files"] if isinstance(f, dict)]
    return [n for n in names if isinstance(n, str) and n and "/" not in n and n not in (".", "..")]


def _set_aside(path: Path, commit: Path) -> None:
    """Move an output folder of ``out`` (the previous run's) into the commit folder as
    ``.old-<name>``, where it is removed with the commit folder (one rename: a kill leaves it
    whole in one place or the other)."""
    if not path.is_dir() or path.is_symlink():
        if path.is_symlink():
            path.unlink(missing_ok=True)
        return
    old = commit / f".old-{path.name}"
    shutil.rmtree(old, ignore_errors=True)
    os.replace(path, old)


def _size(path: Path) -> int:
    """Bytes of a file, or of the files in a folder (recursively)."""
    if path.is_dir() and not path.is_symlink():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink())
    return path.stat().st_size


def _roll_forward(out: Path, commit: Path) -> None:
    """Finish a commit (step 3 of the module's protocol); idempotent, so a kill during it is
    finished by the next call."""
    manifests = [p.name for p in commit.glob("*.manifest.json")]
    try:
        remove = json.loads((commit / _REMOVE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        remove = []
    for name in manifests:  # the folder is "in transition" from here on
        (out / name).unlink(missing_ok=True)
    for name in remove:
        if isinstance(name, str) and "/" not in name:
            try:
                (out / name).unlink()
            except (IsADirectoryError, PermissionError):  # an output folder (a bag): set aside, removed
                _set_aside(out / name, commit)  # with the commit folder (nothing for anything else)
            except FileNotFoundError:
                pass
    for entry in sorted(commit.iterdir()):
        if not entry.name.startswith(".") and entry.name not in manifests:  # not .lock, .remove, .old-*
            if entry.is_dir() and not entry.is_symlink():
                _set_aside(out / entry.name, commit)  # a folder cannot be renamed over a folder
            os.replace(entry, out / entry.name)
    fsync_dir(out)
    for name in manifests:  # the manifest last: the folder is complete again
        os.replace(commit / name, out / name)
    fsync_dir(out)
    shutil.rmtree(commit, ignore_errors=True)


def recover(out: str | Path, names: Iterable[str] = ()) -> list[str]:
    """Tidy ``out`` after killed runs: finish their committed outputs, remove their staging folders
    and the temporaries of ``names`` (outputs of earlier versions, ``.<name>.<random>.tmp``).

    Folders whose lock is held by a live process are left alone. Returns what was done, one line
    each. The caller should hold the folder's lock (as :class:`OutputFolder` does).
    """
    out = Path(out)
    done: list[str] = []
    wanted = set(names)
    try:
        entries = sorted(out.iterdir())
    except OSError:
        return done
    for entry in entries:
        name = entry.name
        if name.startswith((STAGE_PREFIX, COMMIT_PREFIX)) and entry.is_dir() and not entry.is_symlink():
            lock = entry / _LOCK
            fd = _lock(lock, blocking=False) if lock.exists() else -1
            if fd is None:
                continue  # a live run's
            try:
                if name.startswith(COMMIT_PREFIX):
                    _roll_forward(out, entry)
                    done.append(f"finished the outputs of an interrupted run ({name})")
                else:
                    shutil.rmtree(entry, ignore_errors=True)
                    done.append(f"removed the staging folder of an interrupted run ({name})")
            finally:
                _unlock(fd)
        else:
            m = _LEGACY_TEMP.match(name)
            if m and m.group("name") in wanted and entry.is_file() and not entry.is_symlink():
                entry.unlink(missing_ok=True)
                done.append(f"removed the temporary file {name} of an interrupted run")
    return done


class OutputFolder:
    """The staging folder of one run's outputs in ``out`` (see the module's protocol).

    Use as a context manager: ``stage`` is where the run writes its files; :meth:`commit` makes them
    appear in ``out`` together. Leaving the block without a commit (an exception, an exit, a
    signal turned into an exception) removes the staging folder and leaves ``out`` as it was.

    Parameters
    ----------
    out : Path
        The output folder (it must exist).
    command : str or None
        The command whose outputs these are: names its manifest. None: no manifest (a run writing
        one file, which appears by a single rename anyway).
    outputs : iterable of str
        Every file name the command may write into ``out``; those of the previous run that this
        run does not write are removed at the commit, so no stale output is left beside new ones.
    """

    def __init__(self, out: str | Path, command: str | None, outputs: Iterable[str] = ()) -> None:
        self.out = Path(out)
        self.command = command
        self.outputs = tuple(outputs)
        self.stage: Path = self.out
        self.recovered: list[str] = []
        self._stage_lock: int | None = None

    def __enter__(self) -> OutputFolder:
        folder_lock = _lock(self.out, blocking=True)
        try:
            self.recovered = recover(self.out, self.outputs)
            stage = self.out / f"{STAGE_PREFIX}{secrets.token_hex(6)}"
            # a signal between the folder's creation and its recording here would leave it behind:
            # signals wait until it is recorded (then :meth:`__exit__` removes it)
            with _signals_deferred():
                stage.mkdir(mode=0o700)
                self.stage = stage
                try:  # locked before the folder's lock is released: never taken for a stale one
                    (stage / _LOCK).touch()
                    self._stage_lock = _lock(stage / _LOCK, blocking=True)
                except BaseException:
                    shutil.rmtree(stage, ignore_errors=True)
                    self.stage = self.out
                    raise
        finally:
            _unlock(folder_lock)
        return self

    def commit(self) -> list[str]:
        """Make the staged files appear in ``out`` together; returns their names."""
        stage = self.stage
        files = sorted(p.name for p in stage.iterdir() if p.name not in (_LOCK, _REMOVE) and not p.name.startswith("."))
        for p in stage.iterdir():  # temporaries a writer left behind have no business in out
            if p.name.startswith(".") and p.name not in (_LOCK, _REMOVE):
                p.unlink(missing_ok=True)
        with _signals_deferred():
            return self._commit(files)

    def _commit(self, files: list[str]) -> list[str]:
        stage = self.stage
        folder_lock = _lock(self.out, blocking=True)
        try:
            if self.command is not None:
                previous = _manifest_files(read_manifest(self.out, self.command))
                stale = sorted((set(previous) | set(self.outputs)) - set(files))
                with atomic_file(stage / _REMOVE) as fh:
                    fh.write(json.dumps(stale).encode())
                doc = {
                    "command": self.command,
                    "files": [{"name": n, "bytes": _size(stage / n)} for n in files],
                }
                with atomic_file(stage / manifest_name(self.command)) as fh:
                    fh.write((json.dumps(doc, indent=2) + "\n").encode())
            fsync_dir(stage)
            commit = self.out / (COMMIT_PREFIX + stage.name[len(STAGE_PREFIX):])
            os.replace(stage, commit)  # the commit point
            fsync_dir(self.out)
            self.stage = commit
            _roll_forward(self.out, commit)
        finally:
            _unlock(folder_lock)
        return files

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            if self.stage.name.startswith(STAGE_PREFIX):
                shutil.rmtree(self.stage, ignore_errors=True)
        finally:
            _unlock(self._stage_lock)
            self._stage_lock = None
