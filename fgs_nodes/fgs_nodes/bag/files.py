"""Writing result files safely: :func:`atomic_write_text`, the one helper (stdlib only, no ROS).

A summary (``summary.json``, HIL's ``report.json``, ``metrics.json``, a repaired
``metadata.yaml``) is written to a temporary file in the same folder, flushed
and fsynced, then renamed over the target (``os.replace``, atomic on POSIX) and
the folder fsynced: a reader sees the old file or the new one, never half of
one. When anything fails (a full disk, a read-only folder) the temporary file
is removed, the target is left as it was and the ``OSError`` propagates.
"""
from __future__ import annotations

import os
from pathlib import Path


def fsync_dir(folder) -> None:
    """fsync a folder (so a rename in it is durable); a no-op where folders cannot be opened."""
    try:
        fd = os.open(str(folder), os.O_RDONLY | getattr(os, 'O_DIRECTORY', 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        The folder is missing, read-only or full; ``path`` is unchanged and no
        temporary file is left behind.
    """
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        fd = os.open(str(tmp), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            view = memoryview(data)
            while view:
                n = os.write(fd, view)
                view = view[n:]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    fsync_dir(path.parent)
    return path


def atomic_write_text(path, text: str, encoding: str = 'utf-8') -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded (UTF-8 by default)."""
    return atomic_write_bytes(path, text.encode(encoding))
