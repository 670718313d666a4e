"""Atomic file output: a file appears complete under its final name or not at all."""
from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError


def ensure_dir(path, source: str = "--out") -> Path:
    """Create the output folder, or raise InputError naming it if it cannot be written."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{source}: {str(path)!r} cannot be created ({exc.strerror}); "
                         "allowed: a writable folder") from None
    if not path.is_dir():
        raise InputError(f"{source}: {str(path)!r} is not a folder; allowed: a writable folder")
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{source}: {str(path)!r} is not writable; allowed: a writable folder")
    return path


def check_overwrite(path, overwrite: bool, source: str = "--out") -> None:
    if Path(path).exists() and not overwrite:
        raise InputError(f"{source}: {str(path)!r} exists; allowed: a new path, or pass --overwrite")


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` when the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp creates the file 0600; give the result the permissions of an ordinary file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def json_ready(o):
    """``o`` with numpy scalars and arrays as plain Python values and NaN / infinities as None,
    so that it serialises as strict JSON."""
    import math

    import numpy as np
    if isinstance(o, dict):
        return {str(k): json_ready(x) for k, x in o.items()}
    if isinstance(o, (list, tuple, np.ndarray)):
        return [json_ready(x) for x in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o


def write_json_atomic(path, obj) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o):
    import numpy as np
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")
