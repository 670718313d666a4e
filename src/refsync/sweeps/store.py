"""The result store of a sweep: one NetCDF file per chunk plus an index, crash-safe.

Layout of a store folder (``docs/sweeps.md``)::

    DIR/manifest.json        the sweep's fingerprint: format, fixed parameters (n, t_end, seed,
                             burn-in, metric, method, dt, chunk), the grid, every plant's
                             parameters and the task list; written once, atomically, before
                             any task runs (and rewritten atomically by ``extend``)
    DIR/chunks/NAME.nc       one chunk's results: per-trajectory values, the chunk's own f and
                             CI, dwell-time data, provenance (NetCDF4 through xarray)
    DIR/chunks/NAME.done     completion marker, written last: size and sha256 of NAME.nc
    DIR/log.jsonl            one JSON line per run start / chunk computed / run end
    DIR/summary.nc           per-task results combined from the chunks (rebuilt at the end
                             of every run that completes the grid; derived data)
    DIR/workers.log          what the local cluster's worker processes print on stderr
    DIR/.lock                held (flock) by the sweep writing the store

A chunk counts as complete only when its marker exists and matches the file's size and hash,
so a file cut short by ``kill -9`` (or its marker missing) is recomputed, never read.
Every file is written under a temporary name, flushed to disk and renamed into place.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import socket
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import InputError

FORMAT = "refsync-sweep-store/1"
MANIFEST = "manifest.json"
CHUNKS = "chunks"
LOG = "log.jsonl"
SUMMARY = "summary.nc"
LOCK = ".lock"


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{time.monotonic_ns()}.part")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _json(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=True, default=_json_default, allow_nan=True)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _differences(old: dict, new: dict, prefix="") -> list[str]:
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "<absent>"), new.get(k, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: {_short(b)} here, {_short(a)} in the store")
    return out


def _short(x) -> str:
    s = json.dumps(x, default=_json_default)
    return s if len(s) <= 60 else s[:57] + "..."


def manifest_of(spec) -> dict:
    """The fingerprint of a sweep (what a store is checked against)."""
    return {
        "format": FORMAT,
        "fixed": spec.fixed(),
        "grid": spec.grid(),
        "plants": spec.plant_parameters(),
        "tasks": [{"task_id": t.task_id, **t.coords(), "seed": t.seed} for t in spec.tasks()],
        "created": {"refsync": __version__, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")},
    }


class SweepStore:
    """A store folder opened for one sweep (see the module docstring).

    Use :meth:`open`; it validates the folder against the sweep before touching anything.
    """

    def __init__(self, path: Path, manifest: dict, lock_fd: int | None):
        self.path = Path(path)
        self.manifest = manifest
        self._lock_fd = lock_fd
        # The chunks this object wrote, as read_chunk would read them back (decoded from the
        # very dataset written): the summary at the end of a run reads them from memory,
        # not from disk (21 ms a chunk of 100 trajectories over 1e6 s, docs/performance.md).
        self._written: dict = {}

    # -- opening ------------------------------------------------------------------------
    @classmethod
    def open(cls, path, spec, *, extend: bool = False, source: str = "argument store",
             lock: bool = True) -> "SweepStore":
        """Open (or create) the store at ``path`` for ``spec``.

        Raises :class:`InputError` (and leaves the folder untouched) when the folder is not a
        sweep store, or holds a sweep made with other parameters. With ``extend=True`` a store
        whose fixed parameters and shared plants match gains the new grid points.
        """
        path = Path(path)
        new = manifest_of(spec)
        mpath = path / MANIFEST

        def decide():
            """(manifest, write it?) or InputError; reads only."""
            if path.exists() and not path.is_dir():
                raise InputError(f"{source}: {str(path)!r} is not a folder; allowed: a sweep "
                                 "store folder or a new path")
            if mpath.exists():
                old = cls._read_manifest(mpath, source)
                manifest = cls._check(old, new, extend, source, path)
                return manifest, manifest is not old
            if path.exists() and any(p.name not in (CHUNKS, LOCK) for p in path.iterdir()):
                raise InputError(f"{source}: {str(path)!r} is a non-empty folder without "
                                 f"{MANIFEST}; allowed: a sweep store folder or a new path")
            return new, True

        decide()  # refuse before creating anything
        try:
            (path / CHUNKS).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{source}: {str(path)!r} cannot be created ({exc.strerror}); "
                             "allowed: a writable folder") from None
        fd = cls._lock(path, source) if lock else None
        try:
            # Again under the lock: another sweep may have created the store meanwhile.
            manifest, write = decide()
            if write:
                _atomic_write_bytes(mpath, (_json(manifest) + "\n").encode())
        except BaseException:
            if fd is not None:
                os.close(fd)
            raise
        store = cls(path, manifest, fd)
        store._clean_partials()
        return store

    @staticmethod
    def _read_manifest(mpath: Path, source: str) -> dict:
        try:
            old = json.loads(mpath.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{source}: {str(mpath)!r} is unreadable ({exc}); allowed: a sweep "
                             "store made by refsync sweep") from None
        if not isinstance(old, dict) or old.get("format") != FORMAT:
            raise InputError(f"{source}: {str(mpath)!r} is not a {FORMAT} manifest; allowed: a "
                             "sweep store made by refsync sweep")
        return old

    @staticmethod
    def _check(old: dict, new: dict, extend: bool, source: str, path: Path) -> dict:
        """The manifest to use: ``old`` when the sweeps match, a merged one when extending."""
        where = f"{source}: {str(path)!r} was made with other parameters"
        hint = "allowed: the store's parameters, a new --store folder" + \
            ("" if extend else ", or --extend to add grid points")
        kinds = (old["fixed"].get("kind", "sweep"), new["fixed"].get("kind", "sweep"))
        if kinds[0] != kinds[1]:  # refsync sweep and refsync design stores
            raise InputError(f"{source}: {str(path)!r} holds a {kinds[0]} store, not a "
                             f"{kinds[1]} store; allowed: a {kinds[1]} store or a new folder")
        diff = _differences(old["fixed"], new["fixed"], "")
        if diff:
            raise InputError(f"{where} ({'; '.join(diff[:3])}); allowed: the store's parameters "
                             "or a new --store folder")
        shared = set(old["plants"]) & set(new["plants"])
        for key in sorted(shared):
            if old["plants"][key] != new["plants"][key]:
                d = _differences(old["plants"][key], new["plants"][key], f"plant {key} ")
                raise InputError(f"{where} ({d[0] if d else 'plant ' + key}); allowed: the store's "
                                 "parameters or a new --store folder")
        old_ids = [t["task_id"] for t in old["tasks"]]
        new_ids = [t["task_id"] for t in new["tasks"]]
        if set(new_ids) <= set(old_ids) and (extend or set(new_ids) == set(old_ids)):
            return old
        if not extend:
            d = _differences(old["grid"], new["grid"], "")
            raise InputError(f"{where} ({d[0] if d else 'another grid'}); {hint}")
        merged = dict(old)
        merged["tasks"] = old["tasks"] + [t for t in new["tasks"] if t["task_id"] not in old_ids]
        merged["plants"] = {**old["plants"], **new["plants"]}
        grid = {}
        for k in old["grid"]:
            seen = list(old["grid"][k])
            for x in new["grid"][k]:
                if x not in seen:
                    seen.append(x)
            grid[k] = seen
        merged["grid"] = grid
        return merged

    @staticmethod
    def _lock(path: Path, source: str) -> int:
        fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError(f"{source}: {str(path)!r} is in use by another running sweep; "
                             "allowed: a store no other sweep is writing") from None
        return fd

    def close(self) -> None:
        if self._lock_fd is not None:
            try:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            finally:
                os.close(self._lock_fd)
                self._lock_fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _clean_partials(self) -> None:
        """Remove temporary files that a killed run left (we hold the lock: none is live)."""
        for d in (self.path, self.path / CHUNKS):
            for p in d.glob(".*.part"):
                try:
                    p.unlink()
                except OSError:
                    pass

    # -- chunks -------------------------------------------------------------------------
    def chunk_path(self, name: str) -> Path:
        return self.path / CHUNKS / f"{name}.nc"

    def marker_path(self, name: str) -> Path:
        return self.path / CHUNKS / f"{name}.done"

    def is_complete(self, name: str) -> bool:
        """True when the chunk's marker exists and matches its file (size and sha256)."""
        nc, marker = self.chunk_path(name), self.marker_path(name)
        try:
            m = json.loads(marker.read_text())
            if nc.stat().st_size != m["bytes"]:
                return False
            return _sha256(nc) == m["sha256"]
        except (OSError, ValueError, KeyError, TypeError):
            return False

    def write_chunk(self, result: dict) -> Path:
        """Write one chunk's results (a dict from the task function) and then its marker.

        The file is the one ``chunk_dataset(result).to_netcdf(engine="netcdf4")`` writes,
        byte for byte (``tests/test_sweep_store.py``), written through netCDF4 directly: the
        xarray Dataset cost 14 ms of CPU a chunk (0.46 s the first, importing xarray's
        backends), taken from the kernel's cores (docs/performance.md)."""
        name = result["name"]
        nc = self.chunk_path(name)
        tmp = nc.with_name(f".{nc.name}.{os.getpid()}.{time.monotonic_ns()}.part")
        layout = _chunk_layout(result)
        try:
            if layout is None:  # dtypes the direct writer does not cover: through xarray
                chunk_dataset(result).to_netcdf(tmp, engine="netcdf4")
            else:
                _write_netcdf(tmp, *layout)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            size, digest = tmp.stat().st_size, _sha256(tmp)
            os.replace(tmp, nc)
        except BaseException:
            try:
                tmp.unlink()
            except OSError:
                pass
            raise
        _fsync_dir(nc.parent)
        _atomic_write_bytes(self.marker_path(name), (json.dumps(
            {"bytes": size, "sha256": digest, "written": time.time()}) + "\n").encode())
        self._written[name] = decoded_chunk(result) if layout is not None else \
            dataset_chunk(chunk_dataset(result))
        return nc

    def read_chunk(self, name: str) -> dict:
        """The dict :meth:`write_chunk` was given (arrays as numpy arrays)."""
        if name in self._written:
            return self._written[name]
        import xarray as xr
        with xr.open_dataset(self.chunk_path(name), engine="netcdf4") as ds:
            ds.load()
            return dataset_chunk(ds)

    # -- log and summary ----------------------------------------------------------------
    def log(self, event: str, **fields) -> None:
        """Append one JSON line (a line cut short by a crash is skipped by :meth:`read_log`)."""
        line = json.dumps({"event": event, "time": time.time(), "pid": os.getpid(),
                           "host": socket.gethostname(), **fields}, default=_json_default)
        fd = os.open(self.path / LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, (line + "\n").encode())
        finally:
            os.close(fd)

    def read_log(self) -> list[dict]:
        return read_log(self.path)

    def write_summary(self, ds) -> Path:
        """Write summary.nc: ``ds`` an ``xarray.Dataset``, or the (attributes, dimensions,
        variables) of :func:`netcdf_layout` (written as xarray would write that Dataset)."""
        path = self.path / SUMMARY
        tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
        if isinstance(ds, tuple):
            _write_netcdf(tmp, *ds)
        else:
            ds.to_netcdf(tmp, engine="netcdf4")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path


def read_log(path) -> list[dict]:
    """The store's log lines (``event`` = run-start, chunk, run-end, ...)."""
    out = []
    try:
        text = (Path(path) / LOG).read_text()
    except OSError:
        return out
    for line in text.splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out


# -- chunk results <-> NetCDF ----------------------------------------------------------------
# A chunk result is a dict:
#   name, task_id, coords {plant, cases, epsilon, clock}, start, stop, seed,
#   per_trajectory {var: array of length stop - start},
#   arrays {var: 1-D array of any length} (e.g. dwell-time samples),
#   f, ci_low, ci_high (of this chunk alone), dwell {summary: float},
#   meta {provenance, host, pid, seconds, ...} (JSON)

def _chunk_attrs(result: dict) -> dict:
    """The file attributes of a chunk (JSON strings for the nested parts)."""
    return {
        "name": result["name"], "task_id": result["task_id"], "start": int(result["start"]),
        "stop": int(result["stop"]),
        "seed": str(int(result["seed"])),  # uint64-safe in NetCDF attributes
        "coords": json.dumps(result["coords"], default=_json_default),
        "dwell": json.dumps(result.get("dwell", {}), default=_json_default, allow_nan=True),
        "meta": json.dumps(result.get("meta", {}), default=_json_default, allow_nan=True),
        "refsync_version": __version__,
    }


def _chunk_scalar(result: dict, key: str) -> float:
    return float(result[key]) if result.get(key) is not None else np.nan


def chunk_dataset(result: dict):
    """The chunk as an ``xarray.Dataset`` (what its file holds; :func:`dataset_chunk` back)."""
    import xarray as xr
    start, stop = int(result["start"]), int(result["stop"])
    data = {}
    for k, arr in result.get("per_trajectory", {}).items():
        data[f"traj_{k}"] = ("trajectory", np.asarray(arr))
    for k, arr in result.get("arrays", {}).items():
        arr = np.asarray(arr)
        data[f"array_{k}"] = (f"array_{k}_dim", arr.reshape(-1))
    for k in ("f", "ci_low", "ci_high"):
        data[k] = ((), _chunk_scalar(result, k))
    return xr.Dataset(data, coords={"trajectory": np.arange(start, stop)},
                      attrs=_chunk_attrs(result))


# dtypes the direct writer handles as xarray encodes them: floats with a NaN _FillValue,
# integers without one, unicode strings as variable-length strings (a bool, say, xarray
# stores as int8 with a dtype attribute; such arrays go through xarray)
_DIRECT_DTYPES = (np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.int8))


def netcdf_layout(attrs: dict, variables: list):
    """(attributes, dimensions, variables) for :func:`_write_netcdf`: ``variables`` a list of
    (name, dimension names, array) in the order of the Dataset's variables; the dimensions
    in the order the variables name them (as xarray creates them). None when an array has
    a dtype the direct writer does not cover."""
    dims = {}
    for name, names, arr in variables:
        if arr.dtype not in _DIRECT_DTYPES and arr.dtype.kind != "U":
            return None
        for d, size in zip(names, arr.shape):
            if dims.setdefault(d, size) != size:
                raise ValueError(f"{name}: dimension {d} has sizes {dims[d]} and {size}")
    return attrs, dims, variables


def _chunk_layout(result: dict):
    """(attributes, dimensions, variables) of a chunk's file, in the order xarray's
    ``to_netcdf`` creates them (attributes, then the dimensions in the order the variables
    name them, then the variables: data, then the ``trajectory`` coordinate); each variable
    is (name, dimensions, array). None when an array has a dtype outside
    :data:`_DIRECT_DTYPES`."""
    start, stop = int(result["start"]), int(result["stop"])
    variables = []
    for k, arr in result.get("per_trajectory", {}).items():
        variables.append((f"traj_{k}", ("trajectory",), np.asarray(arr)))
    for k, arr in result.get("arrays", {}).items():
        variables.append((f"array_{k}", (f"array_{k}_dim",), np.asarray(arr).reshape(-1)))
    for k in ("f", "ci_low", "ci_high"):
        variables.append((k, (), np.asarray(_chunk_scalar(result, k))))
    variables.append(("trajectory", ("trajectory",), np.arange(start, stop)))
    if any(arr.dtype.kind == "U" for _, _, arr in variables):
        return None  # decoded_chunk does not cover them
    return netcdf_layout(_chunk_attrs(result), variables)


def _write_netcdf(path: Path, attrs: dict, dims: dict, variables: list) -> None:
    """A NetCDF4 file as xarray's netcdf4 engine writes it (its defaults: contiguous
    storage, no compression, a NaN _FillValue for floats, none for integers)."""
    import netCDF4
    ds = netCDF4.Dataset(os.fspath(path), mode="w", clobber=True, diskless=False,
                         persist=False, format="NETCDF4")
    try:
        for k, x in attrs.items():
            ds.setncattr(k, x)
        for d, size in dims.items():
            ds.createDimension(d, size=size)
        for name, names, arr in variables:
            text = arr.dtype.kind == "U"
            var = ds.createVariable(
                varname=name, datatype=str if text else arr.dtype, dimensions=names,
                zlib=False, complevel=4,
                shuffle=True, fletcher32=False, contiguous=False, chunksizes=None,
                endian="native", least_significant_digit=None,
                fill_value=np.nan if arr.dtype.kind == "f" else None)
            var.set_auto_maskandscale(False)
            var[...] = arr.astype(object) if text else arr
    finally:
        ds.close()


def decoded_chunk(result: dict) -> dict:
    """What :meth:`SweepStore.read_chunk` reads back from the file of ``result`` (as
    :func:`dataset_chunk` decodes it), without writing or reading a file."""
    attrs = _chunk_attrs(result)
    out = {
        "name": attrs["name"], "task_id": attrs["task_id"], "start": attrs["start"],
        "stop": attrs["stop"], "seed": int(attrs["seed"]), "coords": json.loads(attrs["coords"]),
        "dwell": json.loads(attrs["dwell"]), "meta": json.loads(attrs["meta"]),
        "per_trajectory": {}, "arrays": {},
    }
    for k in ("f", "ci_low", "ci_high"):
        x = _chunk_scalar(result, k)
        out[k] = None if np.isnan(x) else x
    # The result's own arrays, not copies: the writer drops the result after the write, and a
    # copy of a chunk's 1.2 MB of dwell samples cost the writing thread 1 ms a chunk (the
    # allocation's page faults included), beside the kernels.
    for k, arr in result.get("per_trajectory", {}).items():
        out["per_trajectory"][k] = np.asarray(arr)
    for k, arr in result.get("arrays", {}).items():
        out["arrays"][k] = np.asarray(arr).reshape(-1)
    return out


def dataset_chunk(ds) -> dict:
    out = {
        "name": ds.attrs["name"], "task_id": ds.attrs["task_id"],
        "start": int(ds.attrs["start"]), "stop": int(ds.attrs["stop"]),
        "seed": int(ds.attrs["seed"]), "coords": json.loads(ds.attrs["coords"]),
        "dwell": json.loads(ds.attrs["dwell"]), "meta": json.loads(ds.attrs["meta"]),
        "per_trajectory": {}, "arrays": {},
    }
    for k in ("f", "ci_low", "ci_high"):
        x = float(ds[k].values)
        out[k] = None if np.isnan(x) else x
    for name, var in ds.data_vars.items():
        if name.startswith("traj_"):
            out["per_trajectory"][name[5:]] = var.values
        elif name.startswith("array_"):
            out["arrays"][name[6:]] = var.values
    return out
