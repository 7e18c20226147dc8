"""Output files written atomically, with one clear error when the disk says no.

Every file vesph writes (snapshots, checkpoints, the master files of
distributed sets, parameters_used.yml, errors.json) goes to a temporary name
beside its final one, is fsynced and renamed, so a file under its final name
is always complete. When a write fails (disk full, a file-size limit, a
read-only file system, permissions) the temporary file is removed and
:class:`vesph.errors.OutputError` names the file and the cause; files written
earlier are untouched.

HDF5 files are written through :class:`_Sink`, a file object that h5py's
``fileobj`` driver writes into. The HDF5 library does not survive a failed
write: it reports errors from object destructors and then crashes at exit
(a segfault after ENOSPC or EFBIG). The sink therefore never fails a write
towards HDF5; it remembers the first error, drops what follows, and the error
is raised once the library has closed the file cleanly.
"""

from __future__ import annotations

import contextlib
import io
import os
import uuid
from pathlib import Path

import h5py

from .errors import OutputError


def temporary_name(path) -> Path:
    """The temporary file beside `path` that an atomic write of it uses."""
    path = Path(path)
    return path.with_name("." + path.name + ".tmp")


def output_error(path, e: OSError) -> OutputError:
    """The one-line error for a failed write of `path`."""
    why = e.strerror or str(e) or type(e).__name__
    return OutputError(f"cannot write {path}: {why}")


class _Sink(io.RawIOBase):
    """A seekable binary file over a file descriptor whose writes never raise.

    The first OSError is kept in ``error`` and every later write is dropped;
    reads of what was never written give zeros."""

    def __init__(self, fd: int):
        super().__init__()
        self.fd, self.pos, self.error = fd, 0, None

    def readable(self):
        return True

    def writable(self):
        return True

    def seekable(self):
        return True

    def seek(self, offset, whence=io.SEEK_SET):
        if whence == io.SEEK_SET:
            self.pos = offset
        elif whence == io.SEEK_CUR:
            self.pos += offset
        else:
            self.pos = os.fstat(self.fd).st_size + offset
        return self.pos

    def tell(self):
        return self.pos

    def write(self, b):
        mv = memoryview(b).cast("B")
        n = len(mv)
        if self.error is None:
            try:
                done = 0
                while done < n:
                    done += os.pwrite(self.fd, mv[done:], self.pos + done)
            except OSError as e:
                self.error = e
        self.pos += n
        return n

    def readinto(self, buf):
        mv = memoryview(buf).cast("B")
        try:
            data = os.pread(self.fd, len(mv), self.pos)
        except OSError as e:
            self.error = self.error or e
            data = b""
        mv[:len(data)] = data
        mv[len(data):] = bytes(len(mv) - len(data))
        self.pos += len(mv)
        return len(mv)

    def truncate(self, size=None):
        size = self.pos if size is None else size
        if self.error is None:
            try:
                os.ftruncate(self.fd, size)
            except OSError as e:
                self.error = e
        return size

    def flush(self):
        pass


def _open_temporary(path: Path):
    tmp = temporary_name(path)
    try:
        return tmp, os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o666)
    except OSError as e:
        raise output_error(path, e) from None


def _finish(path: Path, tmp: Path, fd: int, error) -> None:
    """fsync and close `fd`, then rename `tmp` to `path`; on any error remove `tmp` and raise."""
    try:
        if error is None:
            os.fsync(fd)
    except OSError as e:
        error = e
    finally:
        os.close(fd)
    try:
        if error is None:
            os.replace(tmp, path)
            return
    except OSError as e:
        error = e
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    raise output_error(path, error)


@contextlib.contextmanager
def hdf5_file(path):
    """``with hdf5_file(path) as f:`` writes an h5py.File to `path` atomically.

    Raises OutputError naming `path` if anything could not be written (and leaves no
    temporary file); an exception in the body also removes the temporary file."""
    path = Path(path)
    tmp, fd = _open_temporary(path)
    sink = _Sink(fd)
    try:
        with h5py.File(sink, "w") as f:
            yield f
    except BaseException:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if sink.error is not None:
            raise output_error(path, sink.error) from None
        raise
    _finish(path, tmp, fd, sink.error)


def write_text(path, text: str) -> Path:
    """Writes `text` to `path` atomically; OutputError naming `path` if it cannot."""
    path = Path(path)
    tmp, fd = _open_temporary(path)
    error = None
    try:
        data = text.encode("utf-8")
        done = 0
        while done < len(data):
            done += os.write(fd, data[done:])
    except OSError as e:
        error = e
    _finish(path, tmp, fd, error)
    return path


def append_text(path, text: str) -> None:
    """Appends `text` to `path`; on failure the file is cut back to its old length
    (no partial line) and OutputError names it."""
    path = Path(path)
    data = memoryview(text.encode("utf-8"))
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    except OSError as e:
        raise output_error(path, e) from None
    try:
        start = os.fstat(fd).st_size
        done = 0
        while done < len(data):
            done += os.write(fd, data[done:])
    except OSError as e:
        with contextlib.suppress(OSError, UnboundLocalError):
            os.ftruncate(fd, start)
        raise output_error(path, e) from None
    finally:
        os.close(fd)


def check_writable(directory) -> Path:
    """Creates `directory` (and its parents) and writes and removes a probe file in it.

    Raises OutputError naming the directory if either fails: checked before a run
    starts, so that an unwritable --out stops it before the first step."""
    d = Path(directory)
    probe = d / f".vesph-probe-{uuid.uuid4().hex}"   # unique across hosts and ranks sharing the directory
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            os.write(fd, b"vesph")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as e:
        why = e.strerror or str(e)
        if isinstance(e, (FileExistsError, NotADirectoryError)) or (d.exists() and not d.is_dir()):
            why = f"{why} (a path on the way is a file, not a directory)"
        raise OutputError(f"output directory {d} is not writable: {why}") from None
    return d
