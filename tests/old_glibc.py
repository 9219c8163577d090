"""Debian chroots with an older glibc, for checks of what the FMUs carry (not a test module).

``chroot("bullseye")`` (glibc 2.31) makes a minimal chroot with debootstrap once, under
``$PUMA_COSIM_CHROOTS`` or /var/cache/pumacosim-chroots, and reuses it afterwards (about
30 s and 215 MB here); None where it cannot be had (not root, no debootstrap, no mirror).
``run_in(root, argv, binds)`` runs a command in it with host paths bind-mounted read-only,
in a private mount namespace (``unshare -m``) with /proc, a tmpfs /dev/shm and a devpts,
so nothing stays mounted afterwards (the empty mount points do).
``python tests/old_glibc.py [release]`` makes one by hand.
"""
from __future__ import annotations

import fcntl
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

MIRROR = "http://deb.debian.org/debian"
ENV = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "LANG": "C.UTF-8"}


def cache_dir() -> Path:
    return Path(os.environ.get("PUMA_COSIM_CHROOTS") or "/var/cache/pumacosim-chroots")


def usable() -> bool:
    """Root, with debootstrap, unshare and chroot on PATH."""
    return os.geteuid() == 0 and all(shutil.which(t) for t in ("debootstrap", "unshare", "chroot"))


def chroot(release: str = "bullseye", create: bool = True, timeout: float = 1800) -> Path | None:
    """The chroot of ``release`` (made now if ``create`` and it is missing), or None."""
    root = cache_dir() / release
    if (root / "etc/debian_version").is_file():
        return root
    if not create or not usable():
        return None
    cache_dir().mkdir(parents=True, exist_ok=True)
    with open(cache_dir() / f".{release}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one debootstrap per release at a time
        if (root / "etc/debian_version").is_file():
            return root
        partial = root.with_name(f"{release}.partial")
        shutil.rmtree(partial, ignore_errors=True)
        try:
            subprocess.run(["debootstrap", "--variant=minbase", release, str(partial), MIRROR],
                           check=True, capture_output=True, timeout=timeout)
        except (subprocess.SubprocessError, OSError):
            shutil.rmtree(partial, ignore_errors=True)
            return None
        partial.rename(root)  # complete only once renamed
    return root


def run_in(root: Path, argv: list[str], binds=(), env: dict | None = None, timeout: float = 120,
           **kwargs) -> subprocess.CompletedProcess:
    """Run ``argv`` chrooted in ``root``; binds: (host path, path inside) pairs or a dict,
    mounted read-only. Output captured as text unless kwargs say otherwise."""
    binds = binds.items() if isinstance(binds, dict) else binds
    r = shlex.quote(str(root))
    # /proc, /dev/shm, /dev/pts as on a booted system: glibc < 2.34 finds the folder of
    # sem_open/shm_open by its file system type (else ENOSYS); openpty needs a devpts
    lines = ["set -e", f"mount -t proc proc {r}/proc", f"mount -t tmpfs -o mode=1777 tmpfs {r}/dev/shm",
             f"mount -t devpts -o newinstance,ptmxmode=0666 devpts {r}/dev/pts",
             f"mount --bind {r}/dev/pts/ptmx {r}/dev/ptmx"]
    for host, inside in binds:
        host, target = Path(host).resolve(), Path(root) / str(inside).lstrip("/")
        h, t = shlex.quote(str(host)), shlex.quote(str(target))
        make = f"mkdir -p {t}" if host.is_dir() else \
            f"mkdir -p {shlex.quote(str(target.parent))}; [ -e {t} ] || : > {t}"
        lines += [make, f"mount --bind {h} {t}", f"mount -o remount,bind,ro {t}"]
    lines.append(f'exec chroot {r} "$@"')
    kwargs.setdefault("capture_output", True)
    kwargs.setdefault("text", True)
    return subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", "\n".join(lines),
                           "sh", *argv], env=dict(ENV if env is None else env), timeout=timeout, **kwargs)


if __name__ == "__main__":
    print(chroot(sys.argv[1] if len(sys.argv) > 1 else "bullseye") or "cannot make a chroot here")
