"""Lower the glibc a built ELF file needs, by editing its symbol versions in place.

The bundled CPython (libpython, lib-dynload/*.so, a few Debian libraries) is linked on a
new glibc and asks for versions up to GLIBC_2.35. :func:`lower_glibc` makes a copy load
on an older glibc (default floor 2.28) without relinking: an undefined dynamic symbol
whose required version is newer than the floor loses its version (its ``.gnu.version``
entry becomes 1, VER_NDX_GLOBAL), and every glibc ``Vernaux`` no symbol uses any more is
flagged VER_FLG_WEAK, which glibc's ``dl-version.c`` does not fail on, and renamed to
GLIBC_2.2.5 where the file names that version (else the loader of a program warns). An unversioned
reference binds, on whatever glibc is present, to the symbol's base version if it has one
(``pthread_create@GLIBC_2.2.5``, ``exp@GLIBC_2.2.5``: the same code on a new glibc), else
to its only version. A symbol is cleared only if this machine's glibc also has it at a
version <= floor, or if the polyfill (``native/compat/glibc_compat.c``,
:data:`COMPAT_SYMBOLS`) defines it; any other keeps its version. Only bytes of
``.gnu.version`` and ``.gnu.version_r`` change; the size never does.

What the loader of such a bundle must do (``native/interpreter.c``):

* dlopen ``libpthread.so.0``, ``libdl.so.2``, ``libutil.so.1``, ``librt.so.1`` with
  RTLD_GLOBAL (ignoring failure) before anything of the bundle. Before glibc 2.34 the
  moved symbols (pthread_*, sem_*, dl*, forkpty/openpty/login_tty, shm_open/shm_unlink)
  lived there, and files linked on glibc >= 2.34 have no DT_NEEDED for these libraries
  (libpython needs only libc.so.6 and libm.so.6), so nothing else brings them in. On a
  new glibc they are empty stubs.
* then dlopen the polyfill RTLD_NOW | RTLD_GLOBAL (after libpthread: its sem_clockwait
  calls sem_timedwait, a weak reference bound at load time), then the other libraries,
  then libpython RTLD_NOW | RTLD_GLOBAL. On a new glibc, libc.so.6 comes first in the
  global scope (it is a dependency of the program), so glibc's own definitions win and
  the polyfill is used only where glibc lacks the symbol.
* the program itself must find ``dlopen`` (an FMU host that loads FMUs does: before 2.34
  it links libdl).

Files with DT_RELR relocations (GLIBC_ABI_DT_RELR, glibc 2.36) cannot be lowered: the
old loader would not apply them. Non-numeric versions (GLIBC_PRIVATE) are always kept.
"""
from __future__ import annotations

import functools
import os
import struct
import subprocess
from pathlib import Path

from puma_cosim.building import BuildError

GLIBC_LIBS = frozenset({"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "libutil.so.1",
                        "librt.so.1", "libresolv.so.2", "ld-linux-x86-64.so.2"})
# What native/compat/glibc_compat.c defines: symbols absent from glibc <= 2.28 (there
# the stat family were inline wrappers of __xstat in libc_nonshared.a).
COMPAT_SYMBOLS = frozenset({
    "stat", "fstat", "lstat", "fstatat", "stat64", "fstat64", "lstat64", "fstatat64",
    "mknod", "mknodat", "close_range", "sem_clockwait", "arc4random_buf"})
COMPAT_SOURCE = Path(__file__).parent / "native" / "compat" / "glibc_compat.c"
SYSTEM_LIBDIRS = ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64")

VER_NDX_GLOBAL = 1
VER_FLG_BASE = 0x1
VER_FLG_WEAK = 0x2
_SHT_DYNSYM, _SHT_DYNAMIC = 11, 6
_SHT_VERDEF, _SHT_VERNEED, _SHT_VERSYM = 0x6FFFFFFD, 0x6FFFFFFE, 0x6FFFFFFF
_DT_RELR = (35, 36, 37)  # DT_RELRSZ, DT_RELR, DT_RELRENT


def _version(name: str) -> tuple[int, ...] | None:
    """(2, 34) of "GLIBC_2.34"; None of a non-numeric version such as GLIBC_PRIVATE."""
    if not name.startswith("GLIBC_"):
        return None
    try:
        return tuple(int(p) for p in name[6:].split("."))
    except ValueError:
        return None


class _Elf:
    """The dynamic symbol table and version sections of an ELF64 little-endian file."""

    def __init__(self, data: bytes | bytearray, path: str = "?"):
        if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
            raise BuildError(f"{path}: not an ELF64 little-endian file")
        self.data = data
        shoff, = struct.unpack_from("<Q", data, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
        self.sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize)
                         for i in range(shnum)]
        by_type = {s[1]: s for s in self.sections}
        self.dynsym = by_type.get(_SHT_DYNSYM)
        self.versym = by_type.get(_SHT_VERSYM)
        self.verneed = by_type.get(_SHT_VERNEED)
        self.verdef = by_type.get(_SHT_VERDEF)
        self.dynamic = by_type.get(_SHT_DYNAMIC)
        self.dynstr = self.sections[self.dynsym[6]][4] if self.dynsym else 0

    def str(self, off: int) -> str:
        end = self.data.index(b"\0", self.dynstr + off)
        return bytes(self.data[self.dynstr + off:end]).decode()

    def symbols(self):
        """(index, name, defined, versym offset, versym value) of each dynamic symbol."""
        if not self.dynsym:
            return
        off, size, entsize = self.dynsym[4], self.dynsym[5], self.dynsym[9] or 24
        for i in range(1, size // entsize):
            st_name, _, _, shndx, _, _ = struct.unpack_from("<IBBHQQ", self.data, off + i * entsize)
            vo = self.versym[4] + 2 * i if self.versym else None
            vs = struct.unpack_from("<H", self.data, vo)[0] if vo is not None else 0
            yield i, self.str(st_name), shndx != 0, vo, vs

    def needed_versions(self):
        """(file, version name, flags, index, offset of vna_flags) of each Vernaux."""
        if not self.verneed:
            return
        off = self.verneed[4]
        for _ in range(self.verneed[7]):
            _, cnt, file, aux, nxt = struct.unpack_from("<HHIII", self.data, off)
            a = off + aux
            for _ in range(cnt):
                _, flags, other, name, anext = struct.unpack_from("<IHHII", self.data, a)
                yield self.str(file), self.str(name), flags, other, a + 4
                a += anext
            if not nxt:
                break
            off += nxt

    def defined_versions(self) -> dict[int, str]:
        """Index -> name of each Verdef but the file's base entry."""
        out = {}
        if not self.verdef:
            return out
        off = self.verdef[4]
        for _ in range(self.verdef[7]):
            _, flags, ndx, _, _, aux, nxt = struct.unpack_from("<HHHHIII", self.data, off)
            if not flags & VER_FLG_BASE:
                out[ndx] = self.str(struct.unpack_from("<I", self.data, off + aux)[0])
            if not nxt:
                break
            off += nxt
        return out

    def has_relr(self) -> bool:
        if not self.dynamic:
            return False
        off, size = self.dynamic[4], self.dynamic[5]
        return any(struct.unpack_from("<q", self.data, off + i)[0] in _DT_RELR for i in range(0, size, 16))


def _requirements(elf: _Elf):
    """{versym index: (file, name, flags, flags offset)} of the glibc Vernaux entries."""
    return {idx: (file, name, flags, fo) for file, name, flags, idx, fo in elf.needed_versions()
            if file in GLIBC_LIBS}


def _needs(elf: _Elf) -> tuple[int, ...]:
    req = _requirements(elf)
    used = {vs & 0x7FFF for _, _, defined, _, vs in elf.symbols() if not defined}
    versions = [_version(req[i][1]) for i in used if i in req and not req[i][2] & VER_FLG_WEAK]
    return max((v for v in versions if v), default=())


def _base_version(elf: _Elf, req: dict, floor: tuple[int, ...]) -> tuple[int, int] | None:
    """(vna_hash, vna_name) of GLIBC_2.2.5, the x86-64 base every glibc library defines,
    if the file names it; unused newer entries are renamed to it."""
    for _, name, _, fo in req.values():
        if name == "GLIBC_2.2.5" and (2, 2, 5) <= floor:
            return struct.unpack_from("<I", elf.data, fo - 4)[0], struct.unpack_from("<I", elf.data, fo + 4)[0]
    return None


def glibc_needs(path) -> tuple[int, ...]:
    """Highest GLIBC_x.y a symbol of the file requires from glibc (non-weak); () if none."""
    return _needs(_Elf(Path(path).read_bytes(), str(path)))


@functools.lru_cache(maxsize=None)
def system_glibc(libdirs: tuple[str, ...] = SYSTEM_LIBDIRS) -> dict[str, frozenset]:
    """Symbol -> versions (tuples) at which this machine's glibc libraries define it."""
    out: dict[str, set] = {}
    for lib in sorted(GLIBC_LIBS):
        path = next((p for d in libdirs if os.path.isfile(p := os.path.join(d, lib))), None)
        if path is None:
            continue
        elf = _Elf(Path(path).read_bytes(), path)
        names = elf.defined_versions()
        for _, name, defined, _, vs in elf.symbols():
            v = _version(names.get(vs & 0x7FFF, ""))
            if defined and v:
                out.setdefault(name, set()).add(v)
    return {k: frozenset(v) for k, v in out.items()}


def lower_glibc(path, floor: tuple[int, ...] = (2, 28), compat=COMPAT_SYMBOLS) -> dict:
    """Edit the file so that it needs glibc <= floor where possible (see the module doc).

    Returns {"cleared": [...], "polyfilled": [...], "kept": [...], "weakened": [...],
    "before": needs, "after": needs}; symbols are "name@VERSION", polyfilled is the part
    of cleared that only the polyfill defines on glibc <= floor.
    """
    path = Path(path)
    data = bytearray(path.read_bytes())
    elf = _Elf(data, str(path))
    before = _needs(elf)
    if elf.has_relr() and before > floor:
        raise BuildError(f"{path}: has DT_RELR relocations, which glibc < 2.36 cannot apply: "
                         f"it cannot be lowered to glibc {'.'.join(map(str, floor))}")
    req, system = _requirements(elf), system_glibc()
    cleared, polyfilled, kept, weakened = [], [], [], []
    for _, name, defined, vo, vs in elf.symbols():
        entry = req.get(vs & 0x7FFF)
        if defined or entry is None:
            continue
        v = _version(entry[1])
        if v is not None and v <= floor:
            continue
        label = f"{name}@{entry[1]}"
        old = any(w <= floor for w in system.get(name, ()))
        if v is not None and (old or name in compat):
            struct.pack_into("<H", data, vo, VER_NDX_GLOBAL)
            cleared.append(label)
            if not old:
                polyfilled.append(label)
        else:
            kept.append(label)
    used = {vs & 0x7FFF for _, _, defined, _, vs in elf.symbols() if not defined}
    base = _base_version(elf, req, floor)
    for idx, (file, name, flags, fo) in req.items():
        if idx not in used and not flags & VER_FLG_WEAK:
            struct.pack_into("<H", data, fo, flags | VER_FLG_WEAK)
            if base:        # and named as an old version: the loader has nothing to warn about
                struct.pack_into("<I", data, fo - 4, base[0])
                struct.pack_into("<I", data, fo + 4, base[1])
            weakened.append(f"{file}:{name}")
    if cleared or weakened:
        with open(path, "r+b") as f:  # same size: rewrite in place
            f.write(data)
    return {"cleared": sorted(cleared), "polyfilled": sorted(polyfilled), "kept": sorted(kept),
            "weakened": sorted(weakened), "before": before, "after": _needs(elf)}


def compile_compat(out: Path, cc: str = "cc") -> Path:
    """Compile the polyfill to ``out``; it needs no versioned libc symbol at all."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # -nostdlib: its two libc references (__errno_location, sem_timedwait) stay
    # unversioned, so it loads on any glibc.
    args = [cc, "-shared", "-fPIC", "-O2", "-nostdlib", "-fno-stack-protector", "-fno-builtin",
            f"-Wl,-soname,{out.name}", "-o", str(out), str(COMPAT_SOURCE)]
    proc = subprocess.run(args, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the glibc polyfill failed ({' '.join(args)}):\n{proc.stderr}")
    return out
