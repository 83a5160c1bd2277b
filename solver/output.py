"""What every solve writes (docs/outputs.md): summary.json, midsurface.csv, ParaView-readable XDMF
files, PNG figures, and the last good state of a continuation.

All writers are collective (call them on every rank); files are written by rank 0 only, except
the XDMF+HDF5 pair, which all ranks write together.

Nothing is ever half-written under its final name: every file goes to a temporary name in the
same folder (``.nemablend-tmp-...``) and is renamed into place when complete (``os.replace``
is atomic on one file system). An XDMF file and its HDF5 file are written together into a
temporary subfolder and then renamed (first the ``.h5``, then the ``.xdmf``): the ``.xdmf``
refers to its ``.h5`` by file name only, so the reference stays valid. A failure on the writing
rank raises the same :class:`~nemablend.solver.errors.CollectiveError` on every rank (no hang).

:func:`prepare_outdir` validates the output folder before a solve starts.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np
from mpi4py import MPI

import nemablend
from nemablend.solver.errors import UserError
from nemablend.solver.mpiutils import CollectiveError, collective

#: prefix of the temporary files and folders of the atomic writes (``clean`` removes leftovers)
TMP_PREFIX = ".nemablend-tmp-"


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


# --------------------------------------------------------------------------------------------
# Atomic writes (rank-local: the caller decides which rank writes)
# --------------------------------------------------------------------------------------------

def _tmp_sibling(path: Path) -> Path:
    # Same folder (same file system, so the rename is atomic), same suffix (savefig picks the
    # format from it), the pid so that two processes never share a temporary name.
    return path.with_name(f"{TMP_PREFIX}{os.getpid()}-{path.name}")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path`` through: renamed into place on success, removed on failure.

    ``with atomic_path(p) as tmp: fig.savefig(tmp)``. Creates the parent folder. Rank-local.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_sibling(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_figure(fig, path: str | Path, **savefig_kw) -> Path:
    """Write a matplotlib figure atomically (:func:`atomic_path`) and close it, also on failure."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, **savefig_kw)
    finally:
        plt.close(fig)
    return Path(path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename). Rank-local."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically: readers see the old file or the complete new one. Rank-local."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON atomically; non-finite floats become null. Rank-local."""
    return atomic_write_text(path, json.dumps(_jsonable(data), indent=2) + "\n")


# --------------------------------------------------------------------------------------------
# The output folder
# --------------------------------------------------------------------------------------------

#: what to do with an output folder that holds a previous run
OUTDIR_POLICIES = ("refuse", "clean", "resume")
#: how the command line asks for each policy (named in the refusal message; the CLI may reassign)
POLICY_OPTIONS = {"clean": "--overwrite"}
#: files whose presence means the folder holds a previous run (complete, or stopped mid-continuation)
RUN_MARKERS = ("summary.json", "last_good.json")


def is_output_file(name: str) -> bool:
    """Whether a file name is one nemablend writes (what policy ``clean`` may remove)."""
    return (name in ("summary.json", "midsurface.csv") or name.startswith(("last_good.", TMP_PREFIX))
            or name.endswith((".xdmf", ".h5", ".png")))


def _prepare_outdir_here(path: Path, policy: str) -> None:
    if path.exists() and not path.is_dir():
        raise UserError(f"output folder {path} exists and is not a folder; give a folder that exists or "
                        "does not exist yet")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create the output folder {path}: {exc.strerror or exc}; give a folder "
                        "in a writable place") from exc
    try:
        fd, probe = tempfile.mkstemp(dir=path, prefix=TMP_PREFIX + "probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError(f"output folder {path} is not writable ({exc.strerror or exc}); give a writable "
                        "folder") from exc
    markers = [m for m in RUN_MARKERS if (path / m).exists()]
    if policy == "refuse" and markers:
        raise UserError(f"output folder {path} holds a previous run ({', '.join(markers)}); give another "
                        f"folder, or {POLICY_OPTIONS['clean']} to remove that run's files")
    if policy == "clean":
        for entry in sorted(path.iterdir()):
            if not is_output_file(entry.name):
                continue  # never anything nemablend did not write
            if entry.is_dir() and not entry.is_symlink():
                if entry.name.startswith(TMP_PREFIX):  # a temporary XDMF folder of an interrupted write
                    shutil.rmtree(entry)
            else:
                entry.unlink()


def prepare_outdir(path: str | Path, policy: str = "refuse", comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """Validate (and create) the output folder before any solve; collective, rank 0 touches the disk.

    The folder must be a folder or not exist yet (it is created), and be writable (a temporary
    file is created and removed). If it holds a previous run (``summary.json`` or
    ``last_good.json``), ``policy`` decides:

    - ``"refuse"``: raise; the message names the folder and the allowed choices.
    - ``"clean"``: remove the files nemablend writes (``summary.json``, ``midsurface.csv``,
      ``*.xdmf``, ``*.h5``, ``*.png``, ``last_good.*``, leftover temporaries), nothing else.
    - ``"resume"``: keep everything.

    Raises:
        CollectiveUserError: on every rank, when the folder is not allowed (exit code 2).
        ValueError: an unknown ``policy`` (a programming error; raised on every rank alike).
    """
    if policy not in OUTDIR_POLICIES:
        raise ValueError(f"unknown output folder policy {policy!r}; known: {', '.join(OUTDIR_POLICIES)}")
    path = Path(path)
    with collective(comm, where=f"preparing the output folder {path}"):
        if comm.rank == 0:
            _prepare_outdir_here(path, policy)
    return path


def versions() -> dict[str, str]:
    """Versions of the stack plus nemablend's own."""
    from nemablend import compat

    out = compat.versions()
    out["nemablend"] = nemablend.__version__
    return out


def write_summary(outdir: str | Path, data: dict, comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """Write ``summary.json``; adds ``versions`` and ``ranks`` when absent. Non-finite floats → null."""
    outdir = Path(outdir)
    path = outdir / "summary.json"
    data = dict(data)
    data.setdefault("versions", versions())  # on every rank: importing dolfinx is collective (PETSc)
    data.setdefault("ranks", comm.size)
    with collective(comm, where=f"writing {path}"):
        if comm.rank == 0:
            atomic_write_json(path, data)
    return path


def gather_rows(local: np.ndarray, comm: MPI.Comm = MPI.COMM_WORLD) -> np.ndarray | None:
    """Concatenate rank-local row blocks on rank 0 (None elsewhere)."""
    parts = comm.gather(np.asarray(local), root=0)
    if comm.rank != 0:
        return None
    parts = [p for p in parts if p.size]
    return np.concatenate(parts, axis=0) if parts else np.zeros((0,) + np.asarray(local).shape[1:])


def vertex_values(u) -> tuple[np.ndarray, np.ndarray]:
    """Owned vertex coordinates and values of ``u`` interpolated into P1 (each vertex once).

    Returns rank-local arrays (coordinates N×3, values N×bs); gather them with :func:`gather_rows`.
    """
    import dolfinx.fem

    from nemablend import compat

    V = u.function_space
    msh = V.mesh
    shape = u.ufl_shape
    P1 = compat.function_space(msh, "Lagrange", 1, shape)
    w = dolfinx.fem.Function(P1)
    w.interpolate(u)
    n_owned = P1.dofmap.index_map.size_local
    bs = P1.dofmap.index_map_bs
    coords = P1.tabulate_dof_coordinates()[:n_owned]
    vals = w.x.array.reshape(-1, bs)[:n_owned]
    return coords, vals


def write_midsurface_csv(outdir: str | Path, ref_xy: np.ndarray | None, def_xyz: np.ndarray | None,
                         comm: MPI.Comm = MPI.COMM_WORLD, gathered: bool = False) -> Path:
    """Write ``midsurface.csv`` (header ``x,y,X,Y,Z``), one row per mid-surface vertex.

    Args:
        ref_xy: reference coordinates (N×2 or N×3, first two used), rank-local unless ``gathered``.
        def_xyz: deformed positions (N×3), matching rows.
        gathered: the arrays are already complete on rank 0 (other ranks may pass None).
    """
    outdir = Path(outdir)
    if not gathered:
        ref_xy = gather_rows(ref_xy, comm)
        def_xyz = gather_rows(def_xyz, comm)
    path = outdir / "midsurface.csv"
    with collective(comm, where=f"writing {path}"):
        if comm.rank == 0:
            data = np.hstack([np.asarray(ref_xy)[:, :2], np.asarray(def_xyz)[:, :3]])
            order = np.lexsort((data[:, 0], data[:, 1]))
            with atomic_path(path) as tmp:
                np.savetxt(tmp, data[order], delimiter=",", header="x,y,X,Y,Z", comments="", fmt="%.12e")
    return path


def p1_fields(msh, functions: Sequence) -> list:
    """Each of ``functions`` (dolfinx Functions or UFL expressions of rank 0 or 1) as a P1 Function.

    The UFL expressions are stacked into one vector Expression and interpolated once (one kernel
    instead of one per field: the 2D sheet's 13 output fields compile 1 kernel, not 13, in 0.33 s
    instead of 2.8 s; benchmarks/results/compile/exprs_40x4.json), then split by component: a P1
    vector space numbers its nodes like the scalar P1 space of the same mesh, so the values are the
    per-field interpolation's exactly.
    """
    import dolfinx.fem
    import ufl

    from nemablend import compat

    out: list = [None] * len(functions)
    stack: list[tuple[int, int]] = []  # (index, number of components) of the stacked expressions
    comps: list = []
    for i, f in enumerate(functions):
        w = dolfinx.fem.Function(compat.function_space(msh, "Lagrange", 1, f.ufl_shape))
        out[i] = w
        if isinstance(f, dolfinx.fem.Function):
            w.interpolate(f)
        elif len(f.ufl_shape) <= 1:
            n = f.ufl_shape[0] if f.ufl_shape else 1
            stack.append((i, n))
            comps += [f[k] for k in range(n)] if f.ufl_shape else [f]
        else:
            compat.interpolate(w, f)
    if comps:
        W = dolfinx.fem.Function(compat.function_space(msh, "Lagrange", 1, (len(comps),)))
        compat.interpolate(W, ufl.as_vector(comps))
        vals = W.x.array.reshape(-1, len(comps))
        j = 0
        for i, n in stack:
            out[i].x.array[:] = vals[:, j:j + n].ravel()
            j += n
    return out


def write_xdmf(path: str | Path, msh, functions: Sequence, names: Sequence[str] | None = None,
               time: float = 0.0) -> Path:
    """Write the mesh and functions (interpolated to P1: XDMF stores vertex values) for ParaView."""
    import dolfinx.io

    path = Path(path)
    comm = msh.comm
    h5 = path.with_suffix(".h5")  # the name dolfinx gives the data file
    tmpdir = path.parent / f"{TMP_PREFIX}{path.stem}"  # the same name on every rank (all ranks write)
    with collective(comm, where=f"preparing {tmpdir}"):
        if comm.rank == 0:
            shutil.rmtree(tmpdir, ignore_errors=True)  # a leftover of an interrupted write
            tmpdir.mkdir(parents=True)
    try:
        with collective(comm, where=f"writing {path}"):
            p1 = p1_fields(msh, functions)
            with dolfinx.io.XDMFFile(comm, str(tmpdir / path.name), "w") as xdmf:
                xdmf.write_mesh(msh)
                for i, (f, w) in enumerate(zip(functions, p1)):
                    w.name = names[i] if names else getattr(f, "name", f"f{i}")
                    xdmf.write_function(w, time)
        with collective(comm, where=f"moving {path} into place"):
            if comm.rank == 0:
                text = (tmpdir / path.name).read_text()
                if str(tmpdir) in text:  # an absolute reference to the .h5 would break on the move
                    (tmpdir / path.name).write_text(text.replace(str(tmpdir) + os.sep, ""))
                os.replace(tmpdir / h5.name, h5)
                os.replace(tmpdir / path.name, path)
                tmpdir.rmdir()
    except CollectiveError:
        if comm.rank == 0:
            shutil.rmtree(tmpdir, ignore_errors=True)
        raise
    return path


def plot_midsurface_png(path: str | Path, ref_xy: np.ndarray | None, def_xyz: np.ndarray | None,
                        values: np.ndarray | None = None, label: str = "", title: str = "",
                        comm: MPI.Comm = MPI.COMM_WORLD, gathered: bool = True,
                        triangles: np.ndarray | None = None) -> Path:
    """A PNG of the deformed mid-surface, triangulated in the reference plane, coloured by ``values``.

    ``triangles`` (rank 0, rows of ``ref_xy``): the reference triangles; None: the Delaunay
    triangulation of the points, which is right for convex domains only (ribbon, disk; an annulus
    needs its triangles). Pass ``gathered=False`` to gather rank-local arrays first.
    """
    if not gathered:
        ref_xy = gather_rows(ref_xy, comm)
        def_xyz = gather_rows(def_xyz, comm)
        values = gather_rows(values, comm) if values is not None else None
    path = Path(path)
    with collective(comm, where=f"writing {path}"):
        if comm.rank == 0:
            _plot_midsurface(path, ref_xy, def_xyz, values, label, title, triangles)
    return path


def _plot_midsurface(path: Path, ref_xy: np.ndarray, def_xyz: np.ndarray, values: np.ndarray | None,
                     label: str, title: str, triangles: np.ndarray | None = None) -> None:
    """The figure of :func:`plot_midsurface_png` (rank-local, complete arrays)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors
    from matplotlib.tri import Triangulation

    tri = Triangulation(ref_xy[:, 0], ref_xy[:, 1], triangles)
    X, Y, Z = def_xyz[:, 0], def_xyz[:, 1], def_xyz[:, 2]
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    v = np.asarray(values if values is not None else Z).reshape(-1)
    face = v[tri.triangles].mean(axis=1)
    norm = colors.Normalize(vmin=float(face.min()), vmax=float(face.max()) + 1e-300)
    surf = ax.plot_trisurf(X, Y, Z, triangles=tri.triangles, linewidth=0.05, edgecolor="k", antialiased=True)
    surf.set_array(face)
    surf.set_cmap("viridis")
    surf.set_norm(norm)
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, shrink=0.6, label=label or "Z")
    span = np.ptp(def_xyz, axis=0).max() / 2
    mid = (def_xyz.max(axis=0) + def_xyz.min(axis=0)) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] - span, mid[2] + span)
    ax.set_xlabel("X")
    ax.set_ylabel("Y")
    ax.set_zlabel("Z")
    ax.set_title(title)
    save_figure(fig, path, dpi=120, bbox_inches="tight")


#: the files of a last good state: ParaView's view, the raw state (what a resume reads), the record
LAST_GOOD = ("last_good.xdmf", "last_good.npz", "last_good.json")


def save_state(outdir: str | Path, msh, functions: Iterable, names: Sequence[str], meta: dict,
               comm: MPI.Comm = MPI.COMM_WORLD, state: dict | None = None) -> None:
    """Keep the last good state on disk: ``last_good.xdmf`` (ParaView), ``last_good.npz`` (the raw
    state of ``state``, name → Function, with ``meta`` inside: what a resume reads) and
    ``last_good.json`` (``meta``), written in that order, each atomically.

    No interrupt is held back here (Open MPI kills the ranks a second after forwarding a SIGTERM):
    a write cut off leaves each file complete, the ``.npz`` at most one step ahead of the ``.json``,
    and a resume goes on from the ``.npz``, which carries its own record.
    """
    outdir = Path(outdir)
    write_xdmf(outdir / "last_good.xdmf", msh, list(functions), names)
    if state:
        write_state_npz(outdir / "last_good.npz", state, meta, comm)
    with collective(comm, where=f"writing {outdir / 'last_good.json'}"):
        if comm.rank == 0:
            atomic_write_json(outdir / "last_good.json", meta)


def _owned_nodes(f) -> tuple[np.ndarray, np.ndarray]:
    """(coordinates N×3, values N×bs) of the nodes this rank owns: a Function's values keyed by position."""
    V = f.function_space
    n = V.dofmap.index_map.size_local
    bs = V.dofmap.index_map_bs
    return V.tabulate_dof_coordinates()[:n].copy(), f.x.array[: n * bs].reshape(n, bs).copy()


def write_state_npz(path: str | Path, state: dict, meta: dict, comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """The raw values of Functions with the coordinates of their nodes, gathered on rank 0, as one
    ``.npz`` (``<name>.x``, ``<name>.v`` and ``meta``, a JSON string): readable on any number of ranks
    (:func:`read_state_npz` maps the values back by position, not by the partition's numbering)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    for name, f in state.items():
        x, v = _owned_nodes(f)
        x, v = gather_rows(x, comm), gather_rows(v, comm)
        if comm.rank == 0:
            arrays[f"{name}.x"], arrays[f"{name}.v"] = x, v
    with collective(comm, where=f"writing {path}"):
        if comm.rank == 0:
            arrays["meta"] = np.array(json.dumps(_jsonable(meta)))
            with atomic_path(path) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **arrays)
                    fh.flush()
                    os.fsync(fh.fileno())
    return path


def read_state_npz(path: str | Path, state: dict, comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """Load :func:`write_state_npz`'s values into the Functions of ``state`` (name → Function) on any
    partition; returns the stored ``meta``. Collective; rank 0 reads the file.

    Each node is matched to the stored node at the same position (a k-d tree; positions agree to
    round-off, ~1e-15, since both meshes come from the same scene). The match must be one to one:
    every node within 1e-8 × the domain's extent of exactly one stored node, and as many nodes as
    stored.

    Raises:
        CollectiveUserError: on every rank, when the file is missing or unreadable, lacks a Function,
            or its nodes do not match the mesh (another mesh or degree).
    """
    from scipy.spatial import cKDTree

    from nemablend.solver.mpiutils import collective_check

    path = Path(path)
    data = None
    with collective(comm, where=f"reading {path}"):
        if comm.rank == 0:
            if not path.is_file():
                raise UserError(f"{path} does not exist (the raw state a resume needs)")
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            missing = [n for n in state if f"{n}.x" not in data]
            if missing:
                raise UserError(f"{path} holds no state for {', '.join(missing)}")
    data = comm.bcast(data, root=0)
    for name, f in state.items():
        xs, vs = data[f"{name}.x"], data[f"{name}.v"]
        V = f.function_space
        bs = V.dofmap.index_map_bs
        X = V.tabulate_dof_coordinates()
        n_owned = V.dofmap.index_map.size_local
        n_global = comm.allreduce(n_owned, op=MPI.SUM)
        ok = vs.ndim == 2 and vs.shape[1] == bs and len(xs) == n_global
        collective_check(ok, f"{path}: '{name}' has {len(xs)} nodes of {vs.shape[1:] or 1} values, the mesh "
                             f"{n_global} of {bs}: the state is of another mesh or degree", comm, user=True)
        tol = 1e-8 * max(1.0, float(np.ptp(xs, axis=0).max()) if len(xs) else 1.0)
        if len(X):
            k = 2 if len(xs) > 1 else 1
            dist, idx = cKDTree(xs).query(X, k=k)
            dist, idx = dist.reshape(len(X), k), idx.reshape(len(X), k)
            ok = bool(np.all(dist[:, 0] <= tol) and (k == 1 or np.all(dist[:, 1] > tol)))
        else:
            idx, ok = np.zeros((0, 1), dtype=int), True
        collective_check(ok, f"{path}: the nodes of '{name}' do not match the mesh's one to one (another mesh)",
                         comm, user=True)
        owned = gather_rows(idx[:n_owned, 0], comm)
        collective_check(comm.rank != 0 or len(np.unique(owned)) == len(xs),
                         f"{path}: the nodes of '{name}' do not match the mesh's one to one", comm, user=True)
        f.x.array[:] = vs[idx[:, 0]].reshape(-1)
        f.x.scatter_forward()
    return json.loads(str(data["meta"]))
