"""Export snapshots to CSV and to a ParaView time series (VTU files + a PVD collection).

CSV layout (a contract other scripts rely on), ``RUN_DIR/export/snapshot_NNNN.csv``:

* line 1: ``# t = <seconds>`` with the time written by ``repr(float)``;
* line 2: header ``x,y[,z],kind,vx,vy[,vz],rho,p,m,T,e,free_surface,id[,extras...]``;
* then one row per particle, sorted by ``id``.

``kind`` is written as ``fluid``, ``virtual`` or ``wall``. Floats are written with ``repr``
(shortest text that reads back to the same float64 bits), integers as integers. Extra 1D
fields keep their name; an extra of shape (N, k) becomes columns ``name_0 .. name_{k-1}``;
extras with more axes or non-numeric types are left out.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..particles import KIND_NAMES
from .atomic import atomic_path, atomic_write_text
from .snapshots import PARTICLE_FIELDS, list_snapshots, read_snapshot, snapshot_index

EXPORT_DIR = "export"
VTK_DIR = "vtk"
PVD_NAME = "snapshots.pvd"
_AXES = ("x", "y", "z")
_KIND_CODES = {name: code for code, name in enumerate(KIND_NAMES)}


def _axis_names(prefix: str, dim: int) -> list[str]:
    if dim <= len(_AXES):
        return [prefix + a for a in _AXES[:dim]]
    return [f"{prefix}x_{i}" for i in range(dim)]


def _format_column(values: np.ndarray) -> list[str]:
    """Text of one numeric column: repr for floats, plain digits for integers/booleans."""
    if values.dtype.kind == "f":
        return [repr(v) for v in values.astype(np.float64).tolist()]
    return [str(int(v)) for v in values.tolist()]


def _csv_columns(data: dict[str, np.ndarray]) -> list[tuple[str, list[str]]]:
    """(name, text values) of every CSV column, in contract order; rows sorted by id."""
    n = len(data["x"])
    order = np.argsort(data["id"], kind="stable") if "id" in data else np.arange(n)
    cols: list[tuple[str, list[str]]] = []

    def add_vector(name: str, prefix: str) -> None:
        arr = np.asarray(data[name])[order]
        for j, col in enumerate(_axis_names(prefix, arr.shape[1])):
            cols.append((col, _format_column(arr[:, j])))

    add_vector("x", "")
    if "kind" in data:
        names = [KIND_NAMES[k] if 0 <= k < len(KIND_NAMES) else str(k)
                 for k in np.asarray(data["kind"])[order].tolist()]
        cols.append(("kind", names))
    if "v" in data:
        add_vector("v", "v")
    for name in ("rho", "p", "m", "T", "e", "free_surface", "id"):
        if name in data:
            cols.append((name, _format_column(np.asarray(data[name])[order])))
    for name, arr in data.items():
        if name in PARTICLE_FIELDS:
            continue
        arr = np.asarray(arr)
        if arr.dtype.kind not in "biuf" or len(arr) != n:
            continue
        arr = arr[order]
        if arr.ndim == 1:
            cols.append((name, _format_column(arr)))
        elif arr.ndim == 2:
            for j in range(arr.shape[1]):
                cols.append((f"{name}_{j}", _format_column(arr[:, j])))
    header = [name for name, _ in cols]
    if len(set(header)) != len(header):
        raise ValueError(f"duplicate CSV column names: {header}")
    return cols


def snapshot_csv_text(t: float, data: dict[str, np.ndarray]) -> str:
    """CSV text of one snapshot (see the module docstring for the layout)."""
    cols = _csv_columns(data)
    lines = [f"# t = {float(t)!r}", ",".join(name for name, _ in cols)]
    lines.extend(",".join(row) for row in zip(*(values for _, values in cols)))
    return "\n".join(lines) + "\n"


def _remove_stale(folder: Path, pattern: str, keep: set[str]) -> None:
    """Delete exported files matching ``pattern`` whose snapshot no longer exists."""
    if folder.is_dir():
        for p in folder.glob(pattern):
            if p.name not in keep and p.is_file():
                p.unlink()


def export_csv(run_dir: str | os.PathLike) -> list[Path]:
    """Write ``RUN_DIR/export/snapshot_NNNN.csv`` for every snapshot; return them oldest first.

    Stale ``snapshot_*.csv`` files with no matching snapshot are removed.
    """
    out_dir = Path(run_dir) / EXPORT_DIR
    written = []
    for snap in list_snapshots(run_dir):
        t, _, data = read_snapshot(snap)
        path = out_dir / f"snapshot_{snapshot_index(snap):04d}.csv"
        atomic_write_text(path, snapshot_csv_text(t, data))
        written.append(path)
    _remove_stale(out_dir, "snapshot_*.csv", {p.name for p in written})
    return written


def _parse_column(values: list[str]) -> np.ndarray:
    try:
        return np.array([int(v) for v in values], dtype=np.int64)
    except ValueError:
        pass
    try:
        return np.array([float(v) for v in values], dtype=np.float64)
    except ValueError:
        return np.array(values, dtype=str)


def read_csv_snapshot(path: str | os.PathLike) -> tuple[float, dict[str, np.ndarray]]:
    """``(t, columns)`` of an exported CSV file.

    Integer columns come back as int64, float columns as float64 (bit-identical to the
    snapshot), and ``kind`` as an array of words (``"fluid"``, ``"virtual"``, ``"wall"``);
    :func:`kind_codes` turns it back into integer codes.
    """
    with open(path, encoding="utf-8") as fh:
        first = fh.readline().rstrip("\n")
        header = fh.readline().rstrip("\n")
        rows = [line.rstrip("\n").split(",") for line in fh if line.strip()]
    prefix = "# t = "
    if not first.startswith(prefix):
        raise ValueError(f"{path}: first line should start with {prefix!r}, got {first!r}")
    t = float(first[len(prefix):])
    names = header.split(",")
    for i, row in enumerate(rows):
        if len(row) != len(names):
            raise ValueError(f"{path}: row {i + 1} has {len(row)} values, expected {len(names)}")
    columns: dict[str, np.ndarray] = {}
    for j, name in enumerate(names):
        values = [row[j] for row in rows]
        if name == "kind":
            columns[name] = np.array(values, dtype=str)
        elif not values:
            columns[name] = np.zeros(0, dtype=np.float64)
        else:
            columns[name] = _parse_column(values)
    return t, columns


def kind_codes(words) -> np.ndarray:
    """Integer kind codes (int8) of kind words such as a CSV ``kind`` column."""
    return np.array([_KIND_CODES[w] for w in np.asarray(words).tolist()], dtype=np.int8)


def _pad3(arr: np.ndarray) -> np.ndarray:
    """(N, k<=3) array padded with zero columns to (N, 3), as float64."""
    out = np.zeros((len(arr), 3), dtype=np.float64)
    out[:, : arr.shape[1]] = arr
    return out


def _vtk_point_data(data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Point data of one snapshot: every field but ``x``; ``v`` becomes 3D ``velocity``."""
    out = {}
    for name, arr in data.items():
        arr = np.asarray(arr)
        if name == "x" or arr.dtype.kind not in "biuf":
            continue
        if name == "v":
            out["velocity"] = _pad3(arr)
        elif arr.dtype.kind == "b":
            out[name] = arr.astype(np.int8)
        elif arr.ndim == 2 and arr.shape[1] in (2, 3):
            out[name] = _pad3(arr)
        else:
            out[name] = np.ascontiguousarray(arr)
    return out


VTK_COMPRESSIONS = {"none": None, "zlib": "zlib"}
"""The ParaView files' compression (the case key ``output.vtk_compression``) -> meshio's. Their
arrays are binary either way (base64 in the XML); zlib (meshio's level 6) makes the files smaller
and several times slower to write. Uncompressed is the default: the files of a run are written
beside the solver, mostly once it has ended, so their time is the user's wait. (The sizes and
times: docs/time_stepping.md.)"""


def vtk_compression(run_dir: str | os.PathLike) -> str:
    """The ``output.vtk_compression`` of the run in ``run_dir`` (its case.toml), "none" where the
    file does not say (a run of an earlier version)."""
    from ..config import read_toml
    path = Path(run_dir) / "case.toml"
    return read_toml(path).get("output.vtk_compression", "none") if path.is_file() else "none"


def write_vtu(run_dir: str | os.PathLike, snapshot: str | os.PathLike, compression: str = "none") -> tuple[float, str]:
    """Write the ParaView file of one snapshot, ``RUN_DIR/export/vtk/snapshot_NNNN.vtu``; return
    ``(t, its path relative to export/)`` for the collection. Points are 3D (z = 0 in 2D) with
    one vertex cell each; see :func:`export_vtk`. ``compression``: a key of
    :data:`VTK_COMPRESSIONS`."""
    import meshio

    from ..config import Param
    compression = Param("none", "", choices=tuple(VTK_COMPRESSIONS)).check("output.vtk_compression", compression)

    t, _, data = read_snapshot(snapshot)
    name = f"snapshot_{snapshot_index(Path(snapshot)):04d}.vtu"
    x = np.asarray(data["x"], dtype=np.float64)
    n = len(x)
    mesh = meshio.Mesh(
        points=_pad3(x),
        cells=[("vertex", np.arange(n, dtype=np.int64).reshape(n, 1))],
        point_data=_vtk_point_data(data),
    )
    with atomic_path(Path(run_dir) / EXPORT_DIR / VTK_DIR / name) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=VTK_COMPRESSIONS[compression])
    return float(t), f"{VTK_DIR}/{name}"


def export_vtk(run_dir: str | os.PathLike, written: dict[str, tuple[float, str]] | None = None,
               compression: str | None = None) -> Path:
    """Write ``RUN_DIR/export/vtk/snapshot_NNNN.vtu`` per snapshot and ``export/snapshots.pvd``.

    Points are 3D (z = 0 in 2D) with one vertex cell each. Point data holds every field:
    scalars by name, ``velocity`` as a 3-component vector, ``kind`` as an integer, extras of
    shape (N, 2) padded to 3 components. ``written``: the snapshots (file names) whose VTK file
    was already written during the run, with what :func:`write_vtu` returned. ``compression``: a
    key of :data:`VTK_COMPRESSIONS`; by default the run's ``output.vtk_compression``. Returns the
    path of the ``.pvd`` collection.
    """
    out_dir = Path(run_dir) / EXPORT_DIR
    vtk_dir = out_dir / VTK_DIR
    written = written or {}
    compression = vtk_compression(run_dir) if compression is None else compression
    entries = []
    for snap in list_snapshots(run_dir):
        entries.append(written[snap.name] if snap.name in written else write_vtu(run_dir, snap, compression))
    _remove_stale(vtk_dir, "snapshot_*.vtu", {Path(f).name for _, f in entries})

    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    collection = ET.SubElement(root, "Collection")
    for t, file in entries:
        ET.SubElement(collection, "DataSet", timestep=repr(float(t)), group="", part="0", file=file)
    ET.indent(root)
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    pvd = out_dir / PVD_NAME
    atomic_write_text(pvd, text)
    return pvd


def read_pvd(path: str | os.PathLike) -> list[tuple[float, Path]]:
    """``(t, absolute file path)`` of each DataSet of a ``.pvd`` collection, in file order."""
    path = Path(path)
    root = ET.parse(path).getroot()
    return [(float(ds.get("timestep")), path.parent / ds.get("file"))
            for ds in root.iter("DataSet")]
