"""The on-disk cache of results that are expensive to recompute and only ever used as starts or estimates.

Everything lives under :func:`ocp.transcription.compiled.cache_dir` (``$REORIENT_CACHE_DIR``, else
``~/.cache/reorient``), one folder per kind (``gaits``, ``bounds``, ``loops``, ``reach``), one
file per key: a hash of every input that determines the entry. Nothing read from here is
trusted as a result: gaits are warm starts or estimates, reach verdicts only choose which
capsule pairs get planes, and every plan built on them is verified by re-simulation (every
pair's clearance included).

An entry is the same bits whichever process computed it and whether it was just computed or
read, so that no plan depends on the cache's state or on which process wrote first
(:func:`cached`):

* it is computed with numpy's and scipy's BLAS on one thread (:func:`one_blas_thread`), as
  every executor task is (:mod:`ocp.solver.executor`). scipy's BLAS thread count changes the last bits
  of SLSQP's steps: planar3-flip's loop searches end at ``omega = 3.5090241575`` (seed 0) and
  ``3.5090251964`` (seed 1) on one thread, ``3.5090241572`` and ``3.5090081069`` on two. When a
  plain call (two threads) wrote the entry that a task (one thread) had searched for itself,
  multi-start's plan on a Dask worker, which read the entry, was 2.8e-9 rad from the plan in
  the process that kept its own search;
* a process uses what it wrote as every other process reads it: the value decoded from the
  bytes written, not the object in memory;
* one process at a time computes an entry (an exclusive ``flock`` on ``<entry>.lock``); the
  others wait for it and read its entry. A process that waited :data:`LOCK_TIMEOUT_S` computes
  on its own (where there are no file locks, every process does);
* it is written under a temporary name unique to the process and thread and renamed into place,
  so nobody reads a half-written entry;
* an entry that cannot be read or decoded (truncated, a key missing, an array of the wrong
  shape) is computed again and replaced; a read-only cache only costs the computation next time.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import threading
import time
import uuid
import zipfile
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, Callable, Iterator, TypeVar

import numpy as np

__all__ = ["cache_key", "cache_path", "cached", "cached_json", "npz_bytes", "npz_arrays", "entry_lock", "write_atomic",
           "one_blas_thread", "LOCK_TIMEOUT_S", "DAMAGED"]

T = TypeVar("T")

LOCK_TIMEOUT_S = 900.0
"""How long a process waits for another one computing the same entry before it computes it on its
own (s). The longest entries take minutes (solo12's derivative library, 138 s with ``always``); a
process that dies releases its lock at once, so the wait only ends this way when one hangs."""

LOCK_POLL_S = 0.05

DAMAGED = (OSError, EOFError, KeyError, IndexError, TypeError, ValueError, zipfile.BadZipFile)
"""What reading or decoding a damaged entry raises: the entry is then computed again."""


def cache_key(*parts: Any) -> str:
    """A short hash of arrays, numbers and strings (arrays by their float64 bytes)."""
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, str):
            digest.update(part.encode())
        else:
            digest.update(np.ascontiguousarray(np.asarray(part, float)).tobytes())
        digest.update(b"|")
    return digest.hexdigest()[:24]


def cache_path(kind: str, key: str, suffix: str) -> Path:
    """Where the entry ``key`` of ``kind`` lives (the folder may not exist yet)."""
    from ocp.transcription.compiled import cache_dir
    return cache_dir() / kind / f"{key}{suffix}"


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """numpy's and scipy's BLAS limited to one thread inside the block (``threadpoolctl``).

    Their thread count changes the last bits of some dense linear algebra (SLSQP's steps among
    them, module docstring): cached entries and executor tasks (:mod:`ocp.solver.executor`) are computed
    this way wherever they run.
    """
    import scipy.linalg  # noqa: F401  (loads scipy's BLAS, so that it is pinned too)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def write_atomic(path: Path, data: bytes) -> bool:
    """Write ``data`` to ``path`` through a temporary file of this process and thread, renamed into place.

    Returns False (and leaves nothing behind) when the folder cannot be written.
    """
    # unique to this process and thread; O_EXCL: never someone else's file (mode as the umask says)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError:
        return False
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except OSError:
        with suppress(OSError):
            os.unlink(tmp)
        return False
    return True


def _lock_fd(path: Path) -> int | None:
    """An open descriptor of ``path``'s lock file, or None where there are no file locks or it cannot be made."""
    try:
        import fcntl  # noqa: F401  (POSIX only)
    except ImportError:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return os.open(path.with_name(path.name + ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return None


@contextmanager
def entry_lock(path: Path, timeout_s: float | None = None) -> Iterator[bool]:
    """Hold the exclusive lock of the entry ``path`` (``flock`` on ``<path>.lock``) inside the block.

    Waits while another process (or thread: each call opens the lock file anew) holds it, at most
    ``timeout_s`` (default :data:`LOCK_TIMEOUT_S`). Yields whether the lock is held: False after
    the timeout, where there are no file locks, or when the lock file cannot be made; the caller
    then goes on without it. The lock file stays (removing it would let two processes lock two
    different files).
    """
    fd = _lock_fd(path)
    held = False
    if fd is not None:
        import fcntl

        deadline = time.monotonic() + (LOCK_TIMEOUT_S if timeout_s is None else timeout_s)
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    break
                time.sleep(LOCK_POLL_S)
            except OSError:     # a file system without locks
                break
    try:
        yield held
    finally:
        if fd is not None:
            os.close(fd)        # releases the lock


def _read(path: Path, decode: Callable[[bytes], T]) -> T | None:
    try:
        return decode(path.read_bytes())
    except DAMAGED:
        return None


def cached(kind: str, key: str, suffix: str, compute: Callable[[], T], encode: Callable[[T], bytes],
           decode: Callable[[bytes], T], search: bool = True) -> tuple[T | None, bool]:
    """The entry ``key`` of ``kind``: read when it is there and sound, else computed (module docstring).

    Parameters
    ----------
    compute : callable
        ``() -> value``; run with BLAS on one thread, by one process at a time.
    encode, decode : callable
        ``value -> bytes`` and back; ``decode`` raises one of :data:`DAMAGED` on an entry it cannot
        use (missing keys, wrong shapes), which is then computed again.
    search : bool
        False: ``(None, False)`` instead of computing a missing entry.

    Returns
    -------
    value : object or None
        Decoded from the bytes written (or read), also when computed now.
    computed : bool
        Whether this call computed it.
    """
    path = cache_path(kind, key, suffix)
    value = _read(path, decode)
    if value is not None or not search:
        return value, False
    with entry_lock(path) as held:
        value = _read(path, decode)       # computed by the process that held the lock
        if value is not None:
            return value, False
        with one_blas_thread():
            data = encode(compute())
        if not held:    # no lock (timed out, or none here): an entry written meanwhile wins, as if we had waited
            value = _read(path, decode)
            if value is not None:
                return value, False
        write_atomic(path, data)
        return decode(data), True


def cached_json(kind: str, key: str, compute: Callable[[], T], to_dict: Callable[[T], dict],
                from_dict: Callable[[dict], T], search: bool = True) -> tuple[T | None, bool]:
    """:func:`cached` for an entry stored as a JSON object (``<key>.json``); floats are written in
    the shortest form that reads back to the same bits."""
    return cached(kind, key, ".json", compute, lambda value: json.dumps(to_dict(value)).encode("utf-8"),
                  lambda data: from_dict(json.loads(data.decode("utf-8"))), search)


def npz_bytes(**arrays: Any) -> bytes:
    """``np.savez`` of ``arrays`` into memory (an ``.npz`` entry for :func:`cached`)."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def npz_arrays(data: bytes) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` entry (no pickles)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {name: npz[name] for name in npz.files}
