"""Replace output files atomically: each output is written in full to a temporary file beside its
target, synced to disk, and only then renamed over the target, so a full disk, an error, a signal
or a crash never leaves a partial file in the target's place nor costs the old one."""
import contextlib
import contextvars
import errno
import json
import os
import secrets
import signal
import threading
from typing import NamedTuple

from ..errors import UserError

# Temporary files are hidden and recognisable (one may remain after a crash or SIGKILL).
TEMP_PREFIX = ".tmp-"
# Bytes per os.write / os.pread call when copying: bounded memory for any file size.
CHUNK = 1 << 22
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)  # POSIX only

# The temporary files of the current all_or_nothing() block, waiting to be renamed: [(tmp, path)].
_pending = contextvars.ContextVar("gouraud_pending_outputs", default=None)


class Temp(NamedTuple):
    """A temporary file being written: `fd` open for writing at offset 0, `name` its path."""
    fd: int
    name: str


def write_json(path, data, allow_nan=True):
    """Write `data` as indented JSON to path, atomically."""
    write_text(path, json.dumps(data, indent=2, allow_nan=allow_nan) + "\n")


def write_text(path, text):
    """Write a str to path as UTF-8, atomically."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path, data):
    """Write bytes (or any buffer) to path, atomically."""
    with replacing(path) as tmp:
        check_size(tmp.fd, write_all(tmp.fd, data))


def write_all(fd, data):
    """Write every byte of `data` to fd (os.write may write fewer than asked; a full disk raises
    OSError ENOSPC on the next call). Returns the count written."""
    view = memoryview(data).cast("B")
    done = 0
    while done < len(view):
        n = os.write(fd, view[done:done + CHUNK])
        if n <= 0:
            raise OSError(errno.EIO, "write made no progress")
        done += n
    return done


def copy_fd(src, dst):
    """Copy the whole of file src (from offset 0, its own offset untouched) to dst with checked
    writes, then check dst's size against src's. Returns the count copied."""
    done = 0
    while chunk := os.pread(src, CHUNK, done):
        done += write_all(dst, chunk)
    check_size(dst, os.fstat(src).st_size)
    return done


def check_size(fd, expected):
    """Raise OSError unless the file open at fd holds exactly `expected` bytes."""
    size = os.fstat(fd).st_size
    if size != expected:
        raise OSError(errno.EIO, f"the file holds {size} of the {expected} bytes written")


@contextlib.contextmanager
def replacing(path, suffix=None):
    """Yield a Temp: a new, empty temporary file beside path, named .tmp-<random><suffix> (default
    suffix: path's extension, which some writers need). When the block ends normally the file is
    fsynced, closed and renamed over path, and the folder fsynced (inside all_or_nothing() the
    rename waits for the end of that block). When the block raises (KeyboardInterrupt included)
    or a step here fails, the temporary file is removed and path is left as it was; an OSError
    (a full disk, EIO, ...) becomes a one-line UserError naming path and the cause. The file gets
    the permissions a plain open() would give it."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    suffix = os.path.splitext(path)[1] if suffix is None else suffix
    tmp = fd = None
    try:
        while fd is None:
            # The name is bound before the file exists, so an interrupt at any point leaves no
            # file the cleanup below does not know about.
            tmp = os.path.join(folder, f"{TEMP_PREFIX}{secrets.token_hex(6)}{suffix}")
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _CLOEXEC, 0o666)
            except FileExistsError:  # another writer's name: not ours to remove
                tmp = None
        yield Temp(fd, tmp)
        os.fsync(fd)
        fd, closing = None, fd
        os.close(closing)  # reports a write error a file system defers to close (NFS)
        pending = _pending.get()
        if pending is not None:
            pending.append((tmp, path))
        else:
            os.replace(tmp, path)
            tmp = None
            _sync_folder(folder)
    except BaseException as exc:
        _discard(fd, [tmp])
        if isinstance(exc, OSError):
            raise _user_error(path, exc) from exc
        raise


@contextlib.contextmanager
def all_or_nothing():
    """Outputs finished inside this block wait as temporary files and are renamed into place
    together when it ends normally; if it raises, every one is removed and no target changes.
    A rename needs no data blocks, and signals wait for the renames, so a run changes all of its
    outputs or none. Nested blocks join the outermost."""
    if _pending.get() is not None:
        yield
        return
    pending = []
    token = _pending.set(pending)
    path = None  # the target being renamed, once the block is done
    try:
        try:
            yield
        finally:
            _pending.reset(token)
        with _signals_held():  # a Ctrl-C now waits until every output is in place
            for tmp, path in pending:
                os.replace(tmp, path)
        for folder in dict.fromkeys(os.path.dirname(os.path.abspath(p)) for _, p in pending):
            _sync_folder(folder)
    except BaseException as exc:
        _discard(None, [tmp for tmp, _ in pending])  # the ones already renamed are gone
        if isinstance(exc, OSError) and path is not None:
            raise _user_error(path, exc) from exc
        raise


def _user_error(path, exc):
    cause = exc.strerror or str(exc)
    return UserError(f"{path}: cannot write: {cause[:1].lower()}{cause[1:]}")


def _sync_folder(folder):
    """fsync a folder, so that a rename in it survives a crash."""
    if os.name != "posix":
        return
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP):  # file systems that cannot
            raise
    finally:
        os.close(fd)


def _discard(fd, names):
    """Close fd and remove the named files, ignoring what is already gone; a second Ctrl-C or
    SIGTERM waits until this is done."""
    with _signals_held():
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)
        for name in names:
            if name is not None:
                with contextlib.suppress(OSError):
                    os.remove(name)


@contextlib.contextmanager
def _signals_held():
    """Record SIGINT and SIGTERM during the block and deliver them after it. Blocking them with
    pthread_sigmask would not do: the kernel hands a process's signal to any thread that does not
    block it (Numba's and OpenImageIO's workers), and Python then runs the handler in the main
    thread all the same. Only the main thread may set handlers; handlers installed outside Python
    (getsignal gives None) and ignored signals are left alone."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught, previous = [], {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(sig)
            if handler not in (None, signal.SIG_IGN):
                previous[sig] = handler
                signal.signal(sig, lambda signum, frame: caught.append(signum))
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(caught):
            signal.raise_signal(sig)
