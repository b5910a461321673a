"""Atomic writes: every output is written to a temporary sibling, then renamed into place.

An interrupted stage (SIGINT, SIGKILL, a crash) therefore never leaves a half-written file or
directory where DVC or the next stage would read it.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success rename it onto ``path`` (file or dir).
    The temporary is removed whatever happens; a full disk is a DiskFullError naming the folder and
    its free space (not the errno 28 of whichever write hit it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    target = tmp / path.name
    try:
        yield target
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        os.replace(target, path)
    except OSError as e:
        if e.errno != errno.ENOSPC:
            raise
        shutil.rmtree(tmp, ignore_errors=True)
        raise DiskFullError(f"no space left on the disk of {path.parent} writing {path.name} "
                            f"({_free_mib(path.parent):.0f} MiB free); the partial output was removed: free space "
                            f"and rerun") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class DiskFullError(OSError):
    """An output that did not fit on its disk (its partial temporary is already removed)."""


def _free_mib(folder: Path) -> float:
    return shutil.disk_usage(folder).free / 2**20


def ensure_free_space(folder: str | Path, need_bytes: int, what: str) -> None:
    """Fail before the work, not after it: DiskFullError unless ``folder``'s disk has ``need_bytes`` free."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if shutil.disk_usage(folder).free < need_bytes:
        raise DiskFullError(f"{what} needs about {need_bytes / 2**20:.0f} MiB on the disk of {folder}, which has "
                            f"{_free_mib(folder):.0f} MiB free: free space and rerun (nothing was written)")


def write_json(path: str | Path, obj: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=float) + "\n")


def read_json(path: str | Path, what: str = "file") -> Any:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{what} {path} is missing: run the stage that writes it (dvc repro)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{what} {path} is not valid JSON ({e}); delete it and rerun its stage") from e


class UnsafeCheckpointError(ValueError):
    """A checkpoint that would need arbitrary code (a pickled global outside the allowlist) to load."""


class NotACheckpointError(ValueError):
    """A file that is not what torch.save writes (zero-filled, truncated at its head, another format)."""


def _numpy_globals() -> list[Any]:
    """The numpy objects a pickled ndarray / dtype / scalar refers to (and nothing callable beyond them)."""
    import importlib

    import numpy as np

    try:  # numpy >= 2 moved the pickling helpers to numpy._core
        multiarray: Any = importlib.import_module("numpy._core.multiarray")
    except ImportError:  # pragma: no cover (numpy < 1.26)
        multiarray = importlib.import_module("numpy.core.multiarray")
    kinds = (np.float16, np.float32, np.float64, np.int8, np.int16, np.int32, np.int64, np.uint8, np.bool_)
    return [multiarray._reconstruct, multiarray.scalar, np.ndarray, np.dtype, *(type(np.dtype(k)) for k in kinds)]


def load_torch(path: str | Path) -> Any:
    """``torch.load`` that cannot run code: ``weights_only=True`` (tensors, plain containers, numbers,
    strings) plus numpy arrays. Why: a ``.pt`` is a pickle, and ``weights_only=False`` executes any
    callable it names (a crafted checkpoint ran ``os.system``). Raises UnsafeCheckpointError naming
    the file and the global it wanted; other failures (truncated, not a torch file) propagate."""
    import pickle
    import zipfile

    import torch

    # torch.save writes a zip archive; anything else (zero-filled, truncated at the head, a legacy
    # tar) would get torch's advice to retry with weights_only=False, i.e. to run the file's code
    if Path(path).is_file() and not zipfile.is_zipfile(path):
        raise NotACheckpointError(f"{path} is not a checkpoint (not the zip archive torch.save writes: damaged, "
                                    f"truncated or another kind of file); delete it and rerun the stage that writes it")
    try:
        with torch.serialization.safe_globals(_numpy_globals()):
            return torch.load(path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as e:
        if "weights_only" in str(e) or "global" in str(e).lower():
            raise UnsafeCheckpointError(f"{path} is not a plain-data checkpoint (it refers to code the loader will "
                                        f"not run: {str(e).splitlines()[0][:200]}); delete it and rerun the stage "
                                        f"that writes it") from e
        raise
