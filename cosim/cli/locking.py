"""An exclusive lock on an output folder, so that two runs never write into the same one.

``OutLock(folder)`` takes ``folder/.lock`` with ``fcntl.flock`` (exclusive, non-blocking)
and writes the owner's PID into it. The kernel releases a flock when its process dies,
however it dies (SIGKILL included), so a lock file left behind by a dead run is simply
taken over; the PID in the file is only for the message. On release the file is removed.

Removing a lock file while another process may have it open is made safe by checking,
after the flock succeeds, that the locked file is still the one at ``folder/.lock``
(same inode); if it is not, the lock is taken again on the new file.
"""
from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path

from puma_cosim.errors import CosimError

LOCK_NAME = ".lock"


class LockError(CosimError):
    """The folder is in use by another live run; the message names it and the owner's PID."""


class OutLock:
    """Exclusive lock on ``folder`` for the lifetime of one run (a context manager).

    Parameters
    ----------
    folder : the output folder (created if missing)
    """

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None
        self._made = False

    @property
    def held(self) -> bool:
        """True while this object holds the lock."""
        return self._fd is not None

    def acquire(self) -> "OutLock":
        """Take the lock; :class:`LockError` if another live process holds it."""
        if self._fd is not None:
            return self
        self._made = not self.folder.exists()   # removed again if the command leaves it empty
        self.folder.mkdir(parents=True, exist_ok=True)
        for _ in range(100):  # each retry means the file was replaced under us
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise LockError(f"{self.folder} is in use by another run "
                                f"({self._owner()}; lock file {self.path}); wait for it "
                                "to finish or choose another --out") from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:  # released and removed by its owner between open and flock
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self._fd = fd
            return self
        raise LockError(f"{self.path}: could not take the lock (the file keeps changing)")

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent); a folder the lock made
        is removed too if nothing else was written into it."""
        if self._fd is None:
            return
        try:
            if os.path.samestat(os.fstat(self._fd), os.stat(self.path)):
                os.unlink(self.path)
        except FileNotFoundError:
            pass
        finally:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None
        if self._made:
            try:
                self.folder.rmdir()     # only if empty: a refused command leaves no folder
            except OSError:
                pass

    def _owner(self) -> str:
        try:
            text = self.path.read_text().strip()
        except OSError:
            text = ""
        return f"PID {text}" if text.isdigit() else "PID unknown"

    def __enter__(self) -> "OutLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def lock_out(folder: Path) -> OutLock:
    """``folder`` locked for one command (acquired), or a one-line UsageError saying why not."""
    from puma_cosim.cli.common import UsageError, folder_error

    try:
        return OutLock(folder).acquire()
    except LockError as error:
        raise UsageError(str(error)) from None
    except OSError as error:
        raise folder_error(folder, error) from None
