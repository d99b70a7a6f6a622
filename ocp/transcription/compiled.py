"""Compiled CasADi functions with an on-disk cache: C code generation, the C compiler, ``external``.

CasADi's SX virtual machine evaluates our per-interval derivative functions about 8x slower than
the same code compiled with ``-O1``. Compiling costs seconds, so a compiled library is kept in a
cache directory, named by a hash of its C source, the flags and the CasADi version; the next
process (or sweep task) that needs the same functions loads it in milliseconds.

Cache directory: ``$REORIENT_CACHE_DIR``, else ``$XDG_CACHE_HOME/reorient``, else
``~/.cache/reorient``. Compiler: ``$CC``, else ``gcc``, else ``cc``. One process at a time
compiles a library (:func:`ocp.cache.entry_lock`); the others wait and load it. A library is
written under a temporary name and renamed into place, then its SHA-256 beside it
(``reorient_<hash>.so.sha256``); it is loaded only when its bytes match that digest, so a
truncated or half-copied file is compiled again, never loaded.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca

from ocp.errors import InputError, ReorientError

__all__ = ["cache_dir", "find_compiler", "compile_functions", "library_complete", "should_compile", "maybe_compiled",
           "CompiledLibrary", "COMPILE_FLAGS"]

COMPILE_FLAGS = ("-O0", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Where compiled libraries are kept (see the module docstring)."""
    if os.environ.get("REORIENT_CACHE_DIR"):
        return Path(os.environ["REORIENT_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "reorient"


def find_compiler() -> str | None:
    """Path of the C compiler to use, or None when there is none."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@dataclass(frozen=True)
class CompiledLibrary:
    """Compiled functions (same names, inputs and outputs as the originals) and how they were got."""

    functions: tuple[ca.Function, ...]
    path: Path
    cached: bool          # True: loaded from the cache; False: compiled now
    seconds: float        # code generation + compilation (or loading) time


def compile_functions(functions: Sequence[ca.Function], compiler: str | None = None,
                      flags: Sequence[str] = COMPILE_FLAGS) -> CompiledLibrary:
    """Compile ``functions`` into one shared library (cached) and load them as ``ca.external``.

    Parameters
    ----------
    functions : sequence of casadi.Function
        SX or MX functions with distinct names.
    compiler : str, optional
        C compiler; default :func:`find_compiler`.
    flags : sequence of str
        Compiler flags (must produce a shared library).

    Raises
    ------
    InputError
        No compiler.
    ReorientError
        The compiler failed (its last message is quoted).
    """
    started = time.perf_counter()
    compiler = compiler or find_compiler()
    if compiler is None:
        raise InputError("no C compiler found; install gcc or set CC, or use --compile never / compile='never'",
                         field="compile")
    gen = ca.CodeGenerator("reorient_functions.c", {"with_header": False})
    for fn in functions:
        gen.add(fn)
    source = gen.dump()
    digest = hashlib.sha256("\n".join([source, " ".join(flags), ca.__version__]).encode()).hexdigest()[:24]
    path = cache_dir() / f"reorient_{digest}.so"
    cached = library_complete(path)
    if not cached:
        from ocp.cache import entry_lock

        with entry_lock(path):
            cached = library_complete(path)     # compiled by the process that held the lock
            if not cached:
                _compile(compiler, flags, source, path)
    loaded = tuple(ca.external(fn.name(), str(path)) for fn in functions)
    return CompiledLibrary(functions=loaded, path=path, cached=cached, seconds=time.perf_counter() - started)


def _digest_path(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def library_complete(path: Path) -> bool:
    """Whether the library ``path`` is there and its bytes match the digest written beside it."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest() == _digest_path(path).read_text(encoding="ascii").strip()
    except (OSError, ValueError):
        return False


def _compile(compiler: str, flags: Sequence[str], source: str, path: Path) -> None:
    """Compile ``source`` into ``path`` (a private folder, then renamed into place) and write its digest."""
    from ocp.cache import write_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        c_file = Path(tmp) / "functions.c"
        c_file.write_text(source, encoding="utf-8")
        so_tmp = Path(tmp) / "functions.so"
        proc = subprocess.run([compiler, *flags, str(c_file), "-o", str(so_tmp), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
            raise ReorientError(f"compiling the derivative functions failed: {last}")
        digest = hashlib.sha256(so_tmp.read_bytes()).hexdigest()
        os.replace(so_tmp, path)
    # the digest last: until it is there, readers take the library as missing (and wait on the lock);
    # where it cannot be written, this process still loads the library it just made
    write_atomic(_digest_path(path), digest.encode("ascii"))


def should_compile(mode: str = "auto") -> bool:
    """Whether ``mode`` compiles: ``never`` no, ``always`` yes (and fails without a compiler),
    ``auto`` when a C compiler is found, unless ``$REORIENT_COMPILE`` is ``never``."""
    if mode == "auto":
        return os.environ.get("REORIENT_COMPILE", "").lower() != "never" and find_compiler() is not None
    return mode == "always"


def maybe_compiled(function: ca.Function, mode: str = "auto") -> ca.Function:
    """``function`` compiled (cached) when :func:`should_compile` says so, else itself."""
    return compile_functions([function]).functions[0] if should_compile(mode) else function
