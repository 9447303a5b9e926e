"""Finished jobs' results on disk, keyed by what the job computes.

A job's key is a sha256 over the function's qualified name, the job (dask's :func:`dask.base.tokenize`, which
hashes dataclasses, arrays, frames and sets by content, so equal jobs get equal keys in every process and
on every machine) and a fingerprint of the project's Python source: a result computed by other code is
never reused. What a job reads by path (a network's weights in ``model_dir``) is not part of the key;
clear the cache when such a file changes (docs/cluster.md).

Each result is one pickle, ``<dir>/<key[:2]>/<key>.pkl``, written to a temporary file and renamed, so an
interrupted write never leaves a truncated result and concurrent sweeps can share a folder.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
import tempfile
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

SOURCE_PACKAGES = ("backend", "models", "analysis")
"""The packages whose source a cached result depends on."""


@cache
def code_fingerprint() -> str:
    """sha256 of every ``.py`` file of :data:`SOURCE_PACKAGES` (relative path and content), once per process."""
    digest = hashlib.sha256()
    for package in SOURCE_PACKAGES:
        spec = importlib.util.find_spec(package)
        roots = list(spec.submodule_search_locations or []) if spec is not None else []
        for root in roots:
            for path in sorted(Path(root).rglob("*.py")):
                digest.update(f"{package}/{path.relative_to(root).as_posix()}\0".encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()


@cache
def _tokenize() -> Callable[..., str]:
    """dask's tokenize, taught to hash a frozenset by content (it orders sets but pickles frozensets, whose
    order follows the process's string hash seed). Imported here so that processes that only limit their
    threads never import dask."""
    from dask.base import normalize_token, tokenize

    @normalize_token.register(frozenset)
    def _normalize_frozenset(items: frozenset[object]) -> tuple[str, object]:
        return "frozenset", normalize_token(sorted(items, key=str))

    return tokenize


def job_key(function: Callable[..., Any], job: object) -> str:
    """The key of ``function(job)``: stable across processes, machines and hash seeds."""
    name = f"{function.__module__}.{function.__qualname__}"
    token = _tokenize()(job, ensure_deterministic=True)
    return hashlib.sha256(f"{name}\0{code_fingerprint()}\0{token}".encode()).hexdigest()


class JobCache:
    """Results by job key in one folder (created on the first write)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def _path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.pkl"

    def get(self, key: str) -> tuple[bool, Any]:
        """``(True, result)`` for a stored key, ``(False, None)`` otherwise (also for an unreadable file)."""
        try:
            with self._path(key).open("rb") as handle:
                return True, pickle.load(handle)
        except FileNotFoundError:
            return False, None
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            return False, None  # written by code that no longer has the result's class: compute it again

    def put(self, key: str, result: object) -> None:
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as out:
                pickle.dump(result, out, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(temporary, path)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise

    def __len__(self) -> int:
        return sum(1 for _ in self.folder.glob("*/*.pkl")) if self.folder.is_dir() else 0
