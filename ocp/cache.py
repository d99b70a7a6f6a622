"""The on-disk cache of results that are expensive to recompute and only ever used as starts or estimates.

Everything lives under :func:`ocp.transcription.compiled.cache_dir` (``$REORIENT_CACHE_DIR``, else
``~/.cache/reorient``), one folder per kind (``gaits``, ``bounds``, ``loops``, ``reach``), one
file per key: a hash of every input that determines the entry. Files are written under a temporary name and renamed, so
parallel processes never read a half-written entry; an unreadable entry is recomputed and
replaced; a read-only cache only costs the computation next time. Nothing read from here is
trusted as a result: gaits are warm starts or estimates, reach verdicts only choose which
capsule pairs get planes, and every plan built on them is verified by re-simulation (every
pair's clearance included).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["cache_key", "cache_path", "load_json", "save_json"]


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


def load_json(kind: str, key: str) -> dict | None:
    """The JSON entry, or None when it is missing or unreadable."""
    path = cache_path(kind, key, ".json")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def save_json(kind: str, key: str, data: dict) -> None:
    """Write the JSON entry atomically; a cache that cannot be written is skipped."""
    path = cache_path(kind, key, ".json")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data), encoding="utf-8")
        tmp.replace(path)
    except OSError:
        pass
