"""The one place where dolfinx 0.5.2 (Debian 12) and 0.9.0 (Debian 13) differ.

Everything is chosen by *feature detection* (does the attribute / keyword exist?), not by
comparing version strings, so intermediate releases work too. The rest of nemablend never
imports a version-specific name: it calls the functions below.

Covered: function spaces (scalar, vector, mixed), elements, PETSc vector access of a
Function, form compilation keywords, interpolation points / Expressions, gmsh import,
``apply_lifting``'s scale keyword, the JIT cache location and mesh cell names.
"""
from __future__ import annotations

import inspect
import logging
import os
from pathlib import Path
from typing import Any, Sequence

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import ufl
from mpi4py import MPI as _MPI

DOLFINX_VERSION: str = dolfinx.__version__

# The JIT's build step logs every compiler call at INFO on the root logger: keep runs readable.
if logging.getLogger().level < logging.WARNING:
    logging.getLogger().setLevel(logging.WARNING)

try:  # dolfinx >= 0.7: elements come from basix.ufl
    import basix.ufl as _basix_ufl

    _HAS_BASIX_UFL = hasattr(_basix_ufl, "element")
except ImportError:  # pragma: no cover - depends on the installed stack
    _basix_ufl = None
    _HAS_BASIX_UFL = False

_HAS_LOWER_FUNCTIONSPACE = hasattr(dolfinx.fem, "functionspace")
_FORM_PARAMS = inspect.signature(dolfinx.fem.form).parameters
_FC_KEY = "form_compiler_options" if "form_compiler_options" in _FORM_PARAMS else "form_compiler_params"
_JIT_KEY = "jit_options" if "jit_options" in _FORM_PARAMS else "jit_params"
_EXPR_JIT_KEY = "jit_options" if "jit_options" in inspect.signature(dolfinx.fem.Expression).parameters else "jit_params"
_SPACE_PARAMS = inspect.signature(dolfinx.fem.FunctionSpace).parameters if not _HAS_LOWER_FUNCTIONSPACE else {}
_SPACE_JIT_KEY = next((k for k in ("jit_options", "jit_params") if k in _SPACE_PARAMS), None)
_SETBC_KEY = "alpha" if "alpha" in inspect.signature(dolfinx.fem.petsc.set_bc).parameters else "scale"
_LIFT_KEY = "alpha" if "alpha" in inspect.signature(dolfinx.fem.petsc.apply_lifting).parameters else "scale"


# --------------------------------------------------------------------------- JIT cache
def jit_cache_dir() -> Path:
    """Directory of the FFCx/dolfinx JIT cache (persistent, per dolfinx version).

    ``NEMABLEND_CACHE`` overrides the root (default ``~/.cache/nemablend``). dolfinx compiles
    on rank 0 and the other ranks wait for it, so two ranks never write the same module; the
    version in the path keeps 0.5 and 0.9 modules apart.
    """
    root = Path(os.environ.get("NEMABLEND_CACHE", Path.home() / ".cache" / "nemablend"))
    path = root / f"jit-dolfinx-{DOLFINX_VERSION}"
    path.mkdir(parents=True, exist_ok=True)
    return path


JIT_CFLAGS_DEFAULT = ["-O2"]  #: C flags of the kernels (benchmarks/bench_compile.py compares the levels)


def jit_cflags() -> list[str]:
    """The C compiler flags of the JIT: ``NEMABLEND_JIT_CFLAGS`` (space-separated) or the default.

    The flags are part of every kernel's cache key, so kernels built with other flags live side by
    side in the cache.
    """
    env = os.environ.get("NEMABLEND_JIT_CFLAGS")
    return env.split() if env is not None and env.strip() else list(JIT_CFLAGS_DEFAULT)


def jit_options(extra: dict | None = None) -> dict:
    """JIT options with the project's cache directory and optimising C flags.

    ``timeout``: how long a process waits for *another process* compiling the same form (dolfinx'
    default, 10 s, is far shorter than the 2D bending kernels take: two studies started together
    failed with "JIT compilation timed out").
    """
    opts: dict[str, Any] = {"cache_dir": str(jit_cache_dir()), "cffi_extra_compile_args": jit_cflags(),
                            "timeout": JIT_TIMEOUT}
    _clean_stale_jit(opts["cache_dir"])
    if extra:
        opts.update(extra)
    return opts


JIT_TIMEOUT = 600  #: seconds a process waits for another one compiling the same form


def _quiet_mpi_jit(local_jit):
    """dolfinx' MPI wrapper of the JIT (rank 0 compiles, then the others load from the cache),
    with the other ranks waiting *asleep* instead of in a spinning ``allreduce``.

    A spinning MPI wait keeps a core busy for as long as rank 0 compiles: on a machine with as
    many cores as ranks the compiler then gets half a core (measured, 2 ranks on 2 busy cores:
    the 2D ribbon's 19 solve kernels compiled in 22.7 s with the spinning wait, 13.0 s with this
    one, 11.4 s serially).
    """
    import functools
    import time as _time

    root_logger = logging.getLogger()

    show = bool(os.environ.get("NEMABLEND_JIT_LOG"))  # the compiler's command lines, when asked

    def quiet_local(*args, **kwargs):
        # cffi's verbose build (distutils) lowers the root logger to INFO on every compilation and
        # logs every compiler command line: silence INFO records during the build, restore the level
        level = root_logger.level
        if not show:
            logging.disable(logging.INFO)
        try:
            return local_jit(*args, **kwargs)
        finally:
            if not show:
                logging.disable(logging.NOTSET)
            root_logger.setLevel(level)

    @functools.wraps(local_jit)
    def mpi_jit(comm, *args, **kwargs):
        if comm.size == 1:
            return quiet_local(*args, **kwargs)
        status, msg, out = 0, "Compilation failed on root node.", None
        if comm.rank == 0:
            try:
                out = quiet_local(*args, **kwargs)
            except Exception as e:  # reported on every rank below
                status, msg = 1, str(e)
        req = comm.Ibarrier()
        while not req.Test():
            _time.sleep(0.002)
        if comm.allreduce(status, op=_MPI.MAX):
            raise RuntimeError(f"Failed just-in-time compilation of form: {msg}")
        load_failed = 0
        if comm.rank != 0:
            try:
                out = quiet_local(*args, **kwargs)
            except Exception as e:  # a rank that cannot load fails all ranks together
                load_failed, msg = 1, str(e)
        if comm.allreduce(load_failed, op=_MPI.MAX):
            raise RuntimeError(f"JIT cache load failed on at least one rank: {msg if load_failed else ''}")
        return out

    return mpi_jit


def _install_quiet_jit() -> None:
    """Replace ``dolfinx.jit.ffcx_jit`` by :func:`_quiet_mpi_jit` of its undecorated function, where
    dolfinx exposes it (``functools.wraps`` gives ``__wrapped__``); ``NEMABLEND_JIT_SPIN=1`` keeps
    dolfinx' own wrapper."""
    import dolfinx.jit as djit

    fn = getattr(djit, "ffcx_jit", None)
    local = getattr(fn, "__wrapped__", None)
    if local is None or os.environ.get("NEMABLEND_JIT_SPIN") == "1" or getattr(fn, "_nemablend_quiet", False):
        return
    quiet = _quiet_mpi_jit(local)
    quiet._nemablend_quiet = True
    djit.ffcx_jit = quiet


_install_quiet_jit()

_CLEANED: set[str] = set()


def _clean_stale_jit(cache_dir: str) -> None:
    """Remove *stale* claims of the JIT cache, once per process and directory.

    FFCx claims a form by creating ``<module>.c`` and marks it done with ``<module>.c.cached``;
    every other process waits (up to ``timeout``) for the marker. A compiling process that was
    killed leaves the claim behind, and every later process waited the full timeout for it and
    then failed (measured: a test run stalled for 17 min on two claims left hours earlier). A
    claim older than twice the timeout without its marker cannot belong to a live compile (the
    largest forms here compile in ~3 min): it is removed so the form is compiled anew.
    """
    if cache_dir in _CLEANED:
        return
    _CLEANED.add(cache_dir)
    import time as _time

    d = Path(cache_dir)
    if not d.is_dir():
        return
    now = _time.time()
    for c in d.glob("*.c"):
        try:
            if not c.with_suffix(".c.cached").exists() and now - c.stat().st_mtime > 2 * JIT_TIMEOUT:
                os.remove(c)
        except OSError:  # another process removed or completed it meanwhile
            pass


# --------------------------------------------------------------------------- elements and spaces
def _cell_name(msh) -> str:
    return msh.topology.cell_name() if hasattr(msh.topology, "cell_name") else msh.ufl_cell().cellname()


def element(msh, family: str, degree: int, shape: tuple[int, ...] = ()) -> Any:
    """A (scalar, vector or tensor) Lagrange-type element on the mesh's cell.

    Args:
        msh: the mesh.
        family: "Lagrange", "DG", "HHJ", ...
        degree: polynomial degree.
        shape: () for scalar, (n,) for an n-vector, (n, n) for a tensor.
    """
    if _HAS_BASIX_UFL:
        return _basix_ufl.element(family, _cell_name(msh), degree, shape=shape if shape else None)
    cell = msh.ufl_cell()
    if shape == ():
        return ufl.FiniteElement(family, cell, degree)
    if len(shape) == 1:
        return ufl.VectorElement(family, cell, degree, dim=shape[0])
    return ufl.TensorElement(family, cell, degree, shape=shape)


def mixed_element(elements: Sequence[Any]) -> Any:
    """A mixed element of the given sub-elements."""
    if _HAS_BASIX_UFL:
        return _basix_ufl.mixed_element(list(elements))
    return ufl.MixedElement(list(elements))


def function_space(msh, family: str | Any, degree: int | None = None, shape: tuple[int, ...] = ()):
    """A function space from (family, degree, shape) or from an element made by :func:`element`."""
    canonical_domain(msh)
    el = element(msh, family, degree, shape) if isinstance(family, str) else family
    if _HAS_LOWER_FUNCTIONSPACE:
        return dolfinx.fem.functionspace(msh, el)
    # 0.5 JIT-compiles each element: keep those modules in the project's cache as well
    return dolfinx.fem.FunctionSpace(msh, el, **({_SPACE_JIT_KEY: jit_options()} if _SPACE_JIT_KEY else {}))


# --------------------------------------------------------------------------- stable kernel hashes
def canonical_domain(obj) -> None:
    """Give a legacy UFL mesh the coordinate element FFCx 0.5 would give it (idempotent).

    FFCx 0.5 (``ffcx.analysis._analyze_form``) replaces, *in place*, the coordinate element of
    the mesh of every form it generates code for by its ``variant="equispaced"`` version (the
    same P1 geometry). That changes the signature of every form and Expression built on the mesh
    afterwards, so a kernel's cache key depended on whether some kernel had been compiled earlier
    in the same process: warm runs recompiled a form or two each time, and under MPI the ranks
    disagreed (rank 0 compiles and mutates, the others only load) and compiled their own copies
    (measured: 1-3 new modules on every repeated run of the 2D ribbon). Doing the replacement up
    front, before any form is built, makes the signatures independent of history. Meshes whose
    coordinate element is a basix element (dolfinx >= 0.6; FFCx >= 0.6 no longer mutates) and
    meshes already equispaced (gmsh input) are left alone.

    Args:
        obj: a dolfinx mesh, a ``ufl.Mesh``, or a UFL form/expression (its integration domains).
    """
    if isinstance(obj, ufl.Form):
        domains = [itg.ufl_domain() for itg in obj.integrals()]
    elif isinstance(obj, ufl.core.expr.Expr):
        try:
            domains = list(ufl.domain.extract_domains(obj))
        except Exception:  # pragma: no cover - an Expr without domains
            domains = []
    else:
        domains = [obj.ufl_domain() if hasattr(obj, "ufl_domain") else obj]
    for d in domains:
        el = getattr(d, "_ufl_coordinate_element", None)
        sub = getattr(el, "_sub_element", None)
        if sub is None or not hasattr(ufl, "VectorElement") or not isinstance(el, ufl.VectorElement):
            continue
        if getattr(sub, "_variant", "") is None:
            equi = ufl.FiniteElement(sub.family(), sub.cell(), sub.degree(), sub.quadrature_scheme(),
                                     variant="equispaced")
            d._ufl_coordinate_element = ufl.VectorElement(equi, dim=el.value_shape()[0])


# --------------------------------------------------------------------------- forms and vectors
def form(a: ufl.Form, form_compiler_options: dict | None = None, jit: dict | None = None):
    """Compile a UFL form with the project's JIT options (keywords renamed in 0.6+)."""
    canonical_domain(a)
    kwargs = {_JIT_KEY: jit_options(jit)}
    if form_compiler_options:
        kwargs[_FC_KEY] = form_compiler_options
    return dolfinx.fem.form(a, **kwargs)


def petsc_vec(u: dolfinx.fem.Function):
    """The PETSc Vec that wraps a Function's dof array (``u.vector`` in 0.5, ``u.x.petsc_vec`` later)."""
    x = u.x
    return x.petsc_vec if hasattr(x, "petsc_vec") else u.vector


def apply_lifting(b, a, bcs, x0=None, scale: float = 1.0) -> None:
    """``dolfinx.fem.petsc.apply_lifting`` with the scale keyword renamed (scale → alpha)."""
    dolfinx.fem.petsc.apply_lifting(b, a, bcs=bcs, x0=x0 if x0 is not None else [], **{_LIFT_KEY: scale})


def set_bc(b, bcs, x0=None, scale: float = 1.0) -> None:
    """``dolfinx.fem.petsc.set_bc`` with the scale keyword renamed (scale → alpha)."""
    dolfinx.fem.petsc.set_bc(b, bcs, x0, **{_SETBC_KEY: scale})


def interpolation_points(V):
    """Reference interpolation points of a space's element (property in 0.5, method later)."""
    pts = V.element.interpolation_points
    return pts() if callable(pts) else pts


def _expression_domain(e: ufl.core.expr.Expr):
    """The mesh domain of a UFL expression, None for a constant one (``extract_unique_domain`` in newer UFL)."""
    find = getattr(ufl.domain, "extract_unique_domain", None)
    return find(e) if find is not None else e.ufl_domain()


def expression(e: ufl.core.expr.Expr, V) -> dolfinx.fem.Expression:
    """An Expression evaluable at V's interpolation points (for ``Function.interpolate``).

    A constant expression (a uniform director) has no domain, which dolfinx's Expression needs: it
    gets V's mesh through a zero-valued ``Constant`` term (UFL would fold a literal 0 away)."""
    if _expression_domain(e) is None and len(e.ufl_shape) <= 1:
        zero = dolfinx.fem.Constant(V.mesh, 0.0) * ufl.SpatialCoordinate(V.mesh)[0]
        e = e + (ufl.as_vector([zero] * e.ufl_shape[0]) if e.ufl_shape else zero)
    canonical_domain(V.mesh)
    canonical_domain(e)
    return dolfinx.fem.Expression(e, interpolation_points(V), **{_EXPR_JIT_KEY: jit_options()})


def interpolate(u: dolfinx.fem.Function, e) -> None:
    """Interpolate a UFL expression, a Function or a callable into ``u``."""
    if isinstance(e, ufl.core.expr.Expr) and not isinstance(e, dolfinx.fem.Function):
        u.interpolate(expression(e, u.function_space))
    else:
        u.interpolate(e)
    u.x.scatter_forward()


def collapse(V):
    """``V.collapse()`` returning (space, dof map) in every version."""
    out = V.collapse()
    return out if isinstance(out, tuple) else (out, None)


# --------------------------------------------------------------------------- meshes
def gmsh_model_to_mesh(model, comm, rank: int = 0, gdim: int = 3):
    """Convert a gmsh model (living on ``rank``) to (mesh, cell_tags, facet_tags) on ``comm``.

    dolfinx 0.5 and 0.9 return a 3-tuple; newer versions return a MeshData object.
    """
    from dolfinx.io import gmshio

    kw = {}
    # interior-facet integrals (the 2D sheet's jumps, the 3D mid-plane) need the facets on partition
    # boundaries ghosted: 0.5's gmshio does it by default; 0.9's takes a partitioner (default: no ghosts)
    if "partitioner" in inspect.signature(gmshio.model_to_mesh).parameters:
        import dolfinx.mesh

        kw["partitioner"] = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet)
    out = gmshio.model_to_mesh(model, comm, rank, gdim=gdim, **kw)
    if isinstance(out, tuple):
        return out[0], out[1], out[2]
    return out.mesh, out.cell_tags, out.facet_tags  # pragma: no cover - dolfinx >= 0.10


def mesh_cell_count(msh) -> int:
    """Global number of cells."""
    tdim = msh.topology.dim
    return msh.topology.index_map(tdim).size_global


def versions() -> dict[str, str]:
    """Versions of the numerical stack (for summaries and ``nemablend doctor``)."""
    import basix
    import ffcx
    import mpi4py
    import petsc4py
    from petsc4py import PETSc

    return {
        "dolfinx": DOLFINX_VERSION,
        "ufl": getattr(ufl, "__version__", "?"),
        "basix": basix.__version__,
        "ffcx": ffcx.__version__,
        "petsc4py": petsc4py.__version__,
        "PETSc": ".".join(str(v) for v in PETSc.Sys.getVersion()),
        "mpi4py": mpi4py.__version__,
    }


def eval_points(u: dolfinx.fem.Function, points) -> "np.ndarray":
    """Evaluate ``u`` at physical points (M×3) found in this rank's cells; NaN rows elsewhere.

    dolfinx 0.5 has ``BoundingBoxTree(msh, tdim)`` and ``compute_collisions(tree, x)``; 0.6+ has
    ``bb_tree`` and ``compute_collisions_points``. Reduce over ranks yourself (e.g. keep the
    non-NaN rows of a gather): a point on a partition boundary is found by several ranks.
    """
    import numpy as np
    import dolfinx.geometry as geo

    msh = u.function_space.mesh
    tdim = msh.topology.dim
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    if hasattr(geo, "bb_tree"):
        tree = geo.bb_tree(msh, tdim)
        cand = geo.compute_collisions_points(tree, pts)
    else:
        tree = geo.BoundingBoxTree(msh, tdim)
        cand = geo.compute_collisions(tree, pts)
    cells = geo.compute_colliding_cells(msh, cand, pts)
    bs = int(np.prod(u.ufl_shape)) if u.ufl_shape else 1
    out = np.full((len(pts), bs), np.nan)
    n_local = msh.topology.index_map(tdim).size_local
    idx, cc = [], []
    for i in range(len(pts)):
        c = cells.links(i)
        c = c[c < n_local] if len(c) else c  # owned cells only: ghosts are evaluated by their owner
        if len(c):
            idx.append(i)
            cc.append(c[0])
    if idx:
        out[idx] = u.eval(pts[idx], np.asarray(cc, dtype=np.int32)).reshape(len(idx), bs)
    return out
