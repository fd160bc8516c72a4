"""Atomic file writes: a temporary file in the target's folder, then ``os.replace`` over the target.

A process killed at any moment leaves either the old file or the new one, never a half-written
one (the rename is atomic on POSIX and Windows within one file system). Shared by the synthetic
study generator and the study's results store; :func:`atomic_write_many` writes several files so,
their fsyncs at once.

>>> import tempfile, pathlib
>>> target = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
>>> with atomic_open(target, "w") as stream:
...     _ = stream.write("hello")
>>> target.read_text()
'hello'
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: Permissions of written files: what ``open`` would give (0o666 less the umask), not mkstemp's 0o600.
FILE_MODE = 0o666 & ~_umask()


@contextmanager
def atomic_open(path, mode: str = "wb", *, encoding: str | None = None, newline: str | None = None,
                durable: bool = True):
    """Open a temporary file beside ``path`` for writing; on a clean exit it replaces ``path``.

    ``mode`` is ``"wb"`` or ``"w"`` (text, ``encoding`` defaults to UTF-8). The data are flushed
    and, when ``durable`` (the default), fsync'ed before the rename, so the new content survives a
    power loss as well as a killed process. ``durable=False`` skips the fsync (about 1-2 ms a file
    on this project's machines): the rename is still atomic for a killed process, but after a power
    loss the file may be empty or partly written, so only a file that is checked when read (the
    study's unit cache entries, each with its CRC) may be written so. On an exception the temporary
    file is removed and ``path`` keeps its old content (or stays absent).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with (os.fdopen(handle, "w", encoding=encoding or "utf-8", newline=newline) if mode == "w"
              else os.fdopen(handle, "wb")) as stream:
            os.chmod(temporary, FILE_MODE)
            yield stream
            stream.flush()
            if durable:
                os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        try:
            os.unlink(temporary)
        except FileNotFoundError:
            pass
        raise


def atomic_write_bytes(path, data: bytes, *, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (``durable``: :func:`atomic_open`); returns the path."""
    with atomic_open(path, "wb", durable=durable) as stream:
        stream.write(data)
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_many(files, *, durable: bool = True) -> list[Path]:
    """Write each ``(path, data)`` of ``files`` atomically, as :func:`atomic_write_bytes` does, in
    three steps: every temporary file written, then every one fsync'ed at once (threads: the file
    system commits them together, about the time of one fsync where one after the other takes one
    each), then each renamed over its target. Each target keeps its old content until its
    rename; a failure before the renames leaves every target as it was and removes the temporary
    files (an OSError's ``filename`` names the target it was writing). Returns the paths, in order."""
    files = [(Path(path), data) for path, data in files]
    temporaries: list[str] = []
    target = None  # the file an error is about (its filename): the one being written or renamed
    try:
        for path, data in files:
            target = path
            path.parent.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            temporaries.append(temporary)
            with os.fdopen(handle, "wb") as stream:
                os.chmod(temporary, FILE_MODE)
                stream.write(data)
        if durable:
            target = files[0][0] if files else None  # one of them could not be synced
            _fsync_all(temporaries)
        for index, (path, _) in enumerate(files):
            target = path
            os.replace(temporaries[index], path)
            temporaries[index] = ""
    except BaseException as error:
        if isinstance(error, OSError) and target is not None:
            error.filename = str(target)  # the target, not a temporary file's name
        for temporary in temporaries:
            if temporary:
                try:
                    os.unlink(temporary)
                except FileNotFoundError:
                    pass
        raise
    return [path for path, _ in files]


def _fsync_all(paths) -> None:
    """fsync every file of ``paths``, at once from a few threads (one when there is one)."""
    def sync(path):
        handle = os.open(path, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)

    if len(paths) == 1:
        sync(paths[0])
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=min(8, len(paths))) as pool:
        list(pool.map(sync, paths))
