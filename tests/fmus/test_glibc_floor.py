"""glibc_floor: the bundled Python's files lowered to glibc 2.28, the polyfill, and a run
of the lowered libpython here and (if tests/old_glibc.py has one made) on glibc 2.31."""
import ctypes
import errno
import os
import platform
import shutil
import stat
import subprocess
import sys
import sysconfig
import threading
import time
from pathlib import Path

import pytest

import old_glibc
from puma_cosim.building import glibc_floor as gf

LIBDIR = Path(sysconfig.get_config_var("LIBDIR") or "/nonexistent")
LIBPYTHON = LIBDIR / (sysconfig.get_config_var("INSTSONAME") or "libpython.so")
DYNLOAD = Path(sysconfig.get_config_var("DESTSHARED") or "/nonexistent")
STDLIB = Path(sysconfig.get_config_var("LIBDEST") or "/nonexistent")
SUFFIX = sysconfig.get_config_var("EXT_SUFFIX")
MODULES = ["math", "cmath", "_ctypes", "_posixsubprocess", "_multiprocessing", "_posixshmem", "_statistics"]
DEBIAN_LIBS = ["libffi.so.8", "libz.so.1", "libbz2.so.1.0", "liblzma.so.5", "libuuid.so.1", "libexpat.so.1",
               "libcrypto.so.3", "libssl.so.3", "libsqlite3.so.0", "libcrypt.so.1"]  # dependencies first
FLOOR = (2, 28)

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux" or platform.machine() != "x86_64", reason="x86-64 Linux only"),
    pytest.mark.skipif(not LIBPYTHON.is_file(), reason="this Python has no shared libpython"),
]
needs_cc = pytest.mark.skipif(not shutil.which("cc"), reason="no C compiler")

# What the FMU's loader does (native/interpreter.c), as a program: glibc's pre-2.34
# libraries, the polyfill RTLD_GLOBAL, the bundle's libraries, libpython; then Python.
LOADER_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
/* argv: compat libpython pythonhome code [library loaded RTLD_LOCAL first]... */
int main(int argc, char **argv)
{
    static const char *const parts[] = {"libpthread.so.0", "libdl.so.2", "libutil.so.1", "librt.so.1"};
    if (argc < 5) return 64;
    for (int i = 0; i < 4; i++) dlopen(parts[i], RTLD_NOW | RTLD_GLOBAL);
    if (!dlopen(argv[1], RTLD_NOW | RTLD_GLOBAL)) { fprintf(stderr, "compat: %s\n", dlerror()); return 65; }
    for (int i = 5; i < argc; i++)
        if (!dlopen(argv[i], RTLD_NOW | RTLD_LOCAL)) {
            fprintf(stderr, "library: %s\n", dlerror());
            return 66;
        }
    void *py = dlopen(argv[2], RTLD_NOW | RTLD_GLOBAL);
    if (!py) { fprintf(stderr, "libpython: %s\n", dlerror()); return 67; }
    void (*init)(int) = (void (*)(int))dlsym(py, "Py_InitializeEx");
    int (*run)(const char *) = (int (*)(const char *))dlsym(py, "PyRun_SimpleString");
    int (*fini)(void) = (int (*)(void))dlsym(py, "Py_FinalizeEx");
    int *nosite = (int *)dlsym(py, "Py_NoSiteFlag");
    if (!init || !run || !fini || !nosite) { fprintf(stderr, "no Python C API\n"); return 68; }
    setenv("PYTHONHOME", argv[3], 1);
    setenv("PYTHONDONTWRITEBYTECODE", "1", 1);
    *nosite = 1;
    init(0);
    int rc = run(argv[4]);
    return fini() != 0 ? 69 : rc ? 1 : 0;
}
"""

# Bit patterns of the functions whose references were lowered (exp, log, pow: 2.29;
# hypot: 2.35), the stat family, a lock timeout (sem_clockwait).
CODE = """\
import math, os, hashlib, threading
os.stat('/'); os.lstat('/'); os.fstat(0)
xs = [i / 7 - 40 for i in range(600)]
v = [f(x) for x in xs for f in (math.exp, math.exp2)] + [math.log(abs(x) + 1e-3) for x in xs]
v += [math.pow(abs(x) + 0.5, 1.37) for x in xs] + [math.hypot(x, 1 / (abs(x) + 1)) for x in xs]
lock = threading.Lock(); lock.acquire()
print(math.exp(1.5).hex(), math.hypot(3, 4).hex(),
      hashlib.sha256(' '.join(x.hex() for x in v).encode()).hexdigest(), lock.acquire(timeout=0.05))
"""


def expected() -> str:
    """CODE's output from the normal interpreter."""
    return subprocess.run([sys.executable, "-I", "-c", CODE], capture_output=True, text=True,
                          check=True).stdout


def changed_ranges(a: bytes, b: bytes, block: int = 1 << 16):
    """Offsets of the bytes that differ."""
    out = []
    for start in range(0, len(a), block):
        if a[start:start + block] != b[start:start + block]:
            out += [start + i for i, (x, y) in enumerate(zip(a[start:start + block], b[start:start + block]))
                    if x != y]
    return out


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("glibc_floor")


@pytest.fixture(scope="module")
def lowered(work) -> dict:
    """{file name: (original path, lowered copy, report)} of libpython and MODULES."""
    out = {}
    for src in [LIBPYTHON] + [DYNLOAD / f"{m}{SUFFIX}" for m in MODULES]:
        dst = work / "lowered" / src.name
        dst.parent.mkdir(exist_ok=True)
        shutil.copyfile(src, dst)
        out[src.name] = (src, dst, gf.lower_glibc(dst))
    return out


@pytest.fixture(scope="module")
def compat(work) -> Path:
    if not shutil.which("cc"):
        pytest.skip("no C compiler")
    return gf.compile_compat(work / "libpuma_glibc_compat.so")


@pytest.fixture(scope="module")
def loader(work) -> Path:
    """LOADER_C compiled, linked to libdl.so.2 as a program of an old glibc is, lowered."""
    if not shutil.which("cc"):
        pytest.skip("no C compiler")
    (work / "loader.c").write_text(LOADER_C)
    exe = work / "loader"
    subprocess.run(["cc", "-O2", "-o", str(exe), str(work / "loader.c"), "-Wl,--no-as-needed",
                    "-l:libdl.so.2"], check=True, capture_output=True)
    gf.lower_glibc(exe)
    return exe


def python_home(where: Path, dynload: dict[str, Path]) -> Path:
    """A PYTHONHOME: the stdlib's entries linked (not site-packages, test, lib-dynload),
    lib-dynload of the given lowered modules and links to the other ones."""
    lib = where / "lib" / STDLIB.name
    (lib / "lib-dynload").mkdir(parents=True)
    for entry in STDLIB.iterdir():
        if entry.name not in ("site-packages", "test", "lib-dynload"):
            (lib / entry.name).symlink_to(entry)
    for entry in DYNLOAD.iterdir():
        target = lib / "lib-dynload" / entry.name
        if entry.name in dynload:
            shutil.copyfile(dynload[entry.name], target)
        else:
            target.symlink_to(entry)
    return where


def test_lowered_files_need_the_floor_and_only_version_bytes_changed(lowered):
    assert lowered[LIBPYTHON.name][2]["before"] > (2, 34)
    for name, (src, dst, report) in lowered.items():
        a, b = src.read_bytes(), dst.read_bytes()
        assert len(a) == len(b), name
        assert gf.glibc_needs(dst) <= FLOOR and report["after"] == gf.glibc_needs(dst), (name, report)
        assert report["before"] == gf.glibc_needs(src) and not report["kept"], (name, report)
        elf = gf._Elf(a)
        allowed = [(s[4], s[4] + s[5]) for s in (elf.versym, elf.verneed) if s]
        diff = changed_ranges(a, b)
        assert all(any(lo <= o < hi for lo, hi in allowed) for o in diff), name
        assert bool(diff) == bool(report["cleared"] or report["weakened"]), name
        again = gf.lower_glibc(dst)
        assert not again["cleared"] and not again["weakened"] and dst.read_bytes() == b  # idempotent


def test_what_libpython_gets_cleared(lowered):
    report = lowered[LIBPYTHON.name][2]
    cleared = {s.split("@")[0] for s in report["cleared"]}
    assert {"pthread_create", "dlopen", "exp", "hypot", "stat64", "close_range", "sem_clockwait"} <= cleared
    assert {s.split("@")[0] for s in report["polyfilled"]} <= gf.COMPAT_SYMBOLS
    assert {"pthread_create@GLIBC_2.34", "hypot@GLIBC_2.35"}.isdisjoint(report["polyfilled"])
    assert "libc.so.6:GLIBC_2.34" in report["weakened"]


def test_without_the_polyfill_the_missing_symbols_keep_their_version(work):
    dst = work / "nocompat" / LIBPYTHON.name
    dst.parent.mkdir()
    shutil.copyfile(LIBPYTHON, dst)
    report = gf.lower_glibc(dst, compat=frozenset())
    assert {"close_range@GLIBC_2.34", "sem_clockwait@GLIBC_2.34", "stat64@GLIBC_2.33"} <= set(report["kept"])
    assert "pthread_create@GLIBC_2.34" in report["cleared"] and not report["polyfilled"]
    assert report["after"] == gf.glibc_needs(dst) == (2, 34)


def test_the_polyfill_defines_exactly_its_symbols_and_needs_no_version(compat):
    elf = gf._Elf(compat.read_bytes())
    defined = {name for _, name, is_defined, _, _ in elf.symbols() if is_defined}
    assert defined == gf.COMPAT_SYMBOLS
    assert elf.verneed is None and gf.glibc_needs(compat) == ()


@needs_cc
def test_lowered_libpython_runs_here_bit_for_bit(lowered, compat, loader, work):
    modules = {dst.name: dst for _, dst, _ in lowered.values() if dst.name != LIBPYTHON.name}
    home = python_home(work / "home", modules)
    # glibc's own definitions come first: the polyfill's stat64 is not the one found
    code = CODE + ("import ctypes; a = lambda lib: ctypes.cast(lib.stat64, ctypes.c_void_p).value\n"
                   "print(a(ctypes.CDLL(None)) == a(ctypes.CDLL('libc.so.6')))\n")
    r = subprocess.run([str(loader), str(compat), str(lowered[LIBPYTHON.name][1]), str(home), code],
                       env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout == expected() + "True\n"


def _lib(path) -> ctypes.CDLL:
    return ctypes.CDLL(str(path), use_errno=True)


def _call(fn, *args):
    ctypes.set_errno(0)
    return fn(*args), ctypes.get_errno()


BUF = object()


def test_polyfill_stat_family_equals_glibc(compat, tmp_path):
    ours, libc = _lib(compat), _lib("libc.so.6")
    f = tmp_path / "f"
    f.write_bytes(b"12345")
    (tmp_path / "l").symlink_to(f)

    def same(name, *args):  # the struct's buffer is the argument BUF, else the last
        a, b = ctypes.create_string_buffer(256), ctypes.create_string_buffer(256)
        args = args if BUF in args else (*args, BUF)
        ra = _call(getattr(ours, name), *[a if x is BUF else x for x in args])
        rb = _call(getattr(libc, name), *[b if x is BUF else x for x in args])
        assert ra == rb and a.raw == b.raw, name
        return ra  # (result, errno)

    for name in ("stat64", "stat", "lstat64", "lstat"):
        for p in (f, tmp_path / "l", tmp_path):
            assert same(name, str(p).encode()) == (0, 0)
        assert same(name, str(tmp_path / "missing").encode()) == (-1, errno.ENOENT)
    fd = os.open(f, os.O_RDONLY)
    dirfd = os.open(tmp_path, os.O_RDONLY)
    try:
        for name in ("fstat64", "fstat"):
            assert same(name, fd) == (0, 0)
            assert same(name, 9999) == (-1, errno.EBADF)
        for flags in (0, 0x100):  # AT_SYMLINK_NOFOLLOW
            for name in ("fstatat64", "fstatat"):
                assert same(name, dirfd, b"l", BUF, flags) == (0, 0)
        buf = ctypes.create_string_buffer(256)
        ours.stat64(str(f).encode(), buf)
        st = os.stat(f)
        assert int.from_bytes(buf.raw[48:56], "little") == st.st_size == 5  # st_size of x86-64's struct stat
    finally:
        os.close(fd)
        os.close(dirfd)


def test_polyfill_mknod(compat, tmp_path):
    ours = _lib(compat)
    mknod, mknodat = ours.mknod, ours.mknodat
    mknod.argtypes = [ctypes.c_char_p, ctypes.c_uint, ctypes.c_uint64]
    mknodat.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_uint, ctypes.c_uint64]
    assert _call(mknod, str(tmp_path / "fifo").encode(), stat.S_IFIFO | 0o600, 0)[0] == 0
    assert stat.S_ISFIFO(os.stat(tmp_path / "fifo").st_mode)
    assert _call(mknod, str(tmp_path / "fifo").encode(), stat.S_IFIFO | 0o600, 0) == (-1, errno.EEXIST)
    dirfd = os.open(tmp_path, os.O_RDONLY)
    try:
        assert _call(mknodat, dirfd, b"fifo2", stat.S_IFIFO | 0o600, 0)[0] == 0
        assert stat.S_ISFIFO(os.stat(tmp_path / "fifo2").st_mode)
    finally:
        os.close(dirfd)
    assert _call(mknod, str(tmp_path / "big").encode(), stat.S_IFIFO | 0o600, 1 << 40) == (-1, errno.EINVAL)


def test_polyfill_close_range(compat):
    ours = _lib(compat)
    base = max(map(int, os.listdir("/proc/self/fd"))) + 16   # free: dup2 must replace no fd in use
    fds = list(range(base, base + 4))
    src = os.open("/dev/null", os.O_RDONLY)
    try:
        for fd in fds:
            os.dup2(src, fd, inheritable=True)
        assert _call(ours.close_range, base + 2, base + 3, 4) == (0, 0)  # CLOSE_RANGE_CLOEXEC
        assert not os.get_inheritable(base + 2) and os.get_inheritable(base + 1)
        assert _call(ours.close_range, base, base + 3, 0) == (0, 0)
        for fd in fds:
            with pytest.raises(OSError):
                os.fstat(fd)
        assert _call(ours.close_range, 5, 4, 0) == (-1, errno.EINVAL)
    finally:
        os.close(src)
        for fd in fds:
            try:
                os.close(fd)
            except OSError:
                pass


class Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _deadline(clock: int, seconds: float) -> Timespec:
    ns = time.clock_gettime_ns(clock) + int(seconds * 1e9)
    return Timespec(ns // 10**9, ns % 10**9)


@pytest.mark.parametrize("clock", [time.CLOCK_MONOTONIC, time.CLOCK_REALTIME])
def test_polyfill_sem_clockwait(compat, clock):
    ours, libc = _lib(compat), _lib("libc.so.6")
    sem = ctypes.create_string_buffer(64)  # sem_t: 32 bytes
    assert libc.sem_init(sem, 0, 0) == 0
    try:
        for impl in (ours, libc):  # times out, within 0.1 s after the deadline
            start = time.monotonic()
            deadline = ctypes.byref(_deadline(clock, 0.2))
            assert _call(impl.sem_clockwait, sem, clock, deadline) == (-1, errno.ETIMEDOUT)
            assert 0.2 - 0.002 <= time.monotonic() - start <= 0.3
        libc.sem_post(sem)
        assert _call(ours.sem_clockwait, sem, clock, ctypes.byref(_deadline(clock, 0.2)))[0] == 0
        timer = threading.Timer(0.1, libc.sem_post, (sem,))
        timer.start()
        start = time.monotonic()  # a post wakes it long before the deadline
        assert _call(ours.sem_clockwait, sem, clock, ctypes.byref(_deadline(clock, 5)))[0] == 0
        assert time.monotonic() - start < 2
        timer.join()
        for impl in (ours, libc):
            assert _call(impl.sem_clockwait, sem, time.CLOCK_PROCESS_CPUTIME_ID,
                         ctypes.byref(_deadline(clock, 0.1))) == (-1, errno.EINVAL)
            bad, past = ctypes.byref(Timespec(0, 10**9)), ctypes.byref(Timespec(0, 0))
            assert _call(impl.sem_clockwait, sem, clock, bad) == (-1, errno.EINVAL)
            assert _call(impl.sem_clockwait, sem, clock, past) == (-1, errno.ETIMEDOUT)
    finally:
        libc.sem_destroy(sem)


def test_polyfill_arc4random_buf(compat):
    ours = _lib(compat)
    a, b = ctypes.create_string_buffer(64), ctypes.create_string_buffer(64)
    ours.arc4random_buf(a, ctypes.c_size_t(64))
    ours.arc4random_buf(b, ctypes.c_size_t(64))
    assert a.raw != b.raw and a.raw != bytes(64)


@pytest.fixture(scope="module")
def bullseye():
    root = old_glibc.chroot("bullseye", create=False)  # made by `python tests/old_glibc.py`
    if root is None or not old_glibc.usable():
        pytest.skip("no bullseye chroot (python tests/old_glibc.py bullseye makes one, as root)")
    return root


@needs_cc
def test_lowered_bundle_runs_on_glibc_2_31(bullseye, compat, loader, work):
    bundle = work / "bundle"
    (bundle / "lib").mkdir(parents=True)
    for src in [LIBPYTHON] + [Path("/lib/x86_64-linux-gnu") / n for n in DEBIAN_LIBS]:
        shutil.copyfile(src, bundle / "lib" / src.name)
        assert gf.lower_glibc(bundle / "lib" / src.name)["after"] <= FLOOR
    dynload = {}
    for src in DYNLOAD.iterdir():
        dynload[src.name] = bundle / "dynload" / src.name
        dynload[src.name].parent.mkdir(exist_ok=True)
        shutil.copyfile(src, dynload[src.name])
        gf.lower_glibc(dynload[src.name])
    shutil.copyfile(compat, bundle / "lib" / compat.name)
    shutil.copyfile(loader, bundle / "loader")
    os.chmod(bundle / "loader", 0o755)
    python_home(bundle / "home", dynload)
    mods = ["math", "_ctypes", "zlib", "_ssl", "_hashlib", "_sqlite3", "pyexpat", "_uuid", "_bz2", "_lzma"]
    code = (f"import importlib, os\nfor m in {mods!r}: importlib.import_module(m)\n"
            "print(os.confstr('CS_GNU_LIBC_VERSION'))\n" + CODE)
    inside = Path("/opt/pumacosim-bundle")
    r = old_glibc.run_in(bullseye, [str(inside / "loader"), str(inside / "lib" / compat.name),
                                    str(inside / "lib" / LIBPYTHON.name), str(inside / "home"), code,
                                    *[str(inside / "lib" / n) for n in DEBIAN_LIBS]],
                         {bundle: inside, STDLIB: STDLIB})  # the home's links point into STDLIB
    assert r.returncode == 0, r.stderr
    assert r.stdout == "glibc 2.31\n" + expected()
