"""The ``nemablend`` command line.

    nemablend doctor                         versions of the stack, MUMPS, MPI ranks; non-zero exit if broken
    nemablend scenes                         the built-in scenes (--show NAME, --keys)
    nemablend solve NAME_OR_FILE [--set k=v] one solve of a scene (docs/scenes.md, docs/outputs.md)
    nemablend solve NAME_OR_FILE --resume DIR  continue an interrupted solve from DIR's last good state
    nemablend study thickness [ARGS]         the h-study (3D slab vs the 2D models)

e.g. ``mpirun -n 2 nemablend solve ribbon --set model=2d-blended-free --set h=0.005 --out results/r2d``.
"""
from __future__ import annotations

import argparse
import importlib
import os
import platform
import sys

#: (import name, what it is for); all are required
REQUIRED = [
    ("numpy", "arrays"),
    ("mpi4py", "MPI"),
    ("petsc4py", "PETSc linear algebra"),
    ("ufl", "variational forms"),
    ("basix", "finite elements"),
    ("ffcx", "form compiler"),
    ("dolfinx", "finite-element library"),
    ("gmsh", "mesh generation"),
    ("meshio", "mesh I/O"),
]


def doctor(argv: list[str] | None = None) -> int:
    """Print the versions of the numerical stack and check MUMPS; return 0 if all is usable."""
    problems: list[str] = []
    lines = [f"python      {platform.python_version()} ({sys.executable})"]
    mods = {}
    for name, what in REQUIRED:
        try:
            mods[name] = importlib.import_module(name)
            ver = getattr(mods[name], "__version__", "?")
            lines.append(f"{name:<11} {ver}")
        except Exception as exc:  # noqa: BLE001 - report any import failure
            lines.append(f"{name:<11} MISSING ({what}): {exc}")
            problems.append(f"cannot import {name} ({what}): {exc}")
    nranks = 1
    if "petsc4py" in mods:
        from petsc4py import PETSc

        lines.append("PETSc       " + ".".join(str(v) for v in PETSc.Sys.getVersion()))
        has_mumps = PETSc.Sys.hasExternalPackage("mumps")
        lines.append(f"MUMPS       {'yes' if has_mumps else 'NO'}")
        if not has_mumps:
            problems.append("PETSc was built without MUMPS (needed for the inertia-controlled Newton)")
        from nemablend.solver.environment import loaded_blas

        blas = loaded_blas()
        lines.append(f"BLAS        {blas or 'unknown'}" + (" (the reference BLAS: factorisations run several times "
                                                         "slower; make setup installs OpenBLAS)" if blas and
                                                         "openblas" not in blas else ""))
    if "mpi4py" in mods:
        from mpi4py import MPI

        nranks = MPI.COMM_WORLD.size
        lines.append(f"MPI         {MPI.Get_library_version().splitlines()[0].strip()}")
        lines.append(f"ranks       {nranks}")
        rank = MPI.COMM_WORLD.rank
    else:
        rank = 0
    if "dolfinx" in mods and not problems:
        try:
            from nemablend import compat

            lines.append(f"jit cache   {compat.jit_cache_dir()}")
        except Exception as exc:  # noqa: BLE001
            problems.append(f"nemablend.compat failed: {exc}")
    try:  # a copied or moved checkout runs the original's code (the editable install names it)
        from nemablend.solver.environment import check_checkout, code_checkouts

        lines.append(f"checkout    {', '.join(sorted({str(p) for p in code_checkouts().values()}))}")
        problem = check_checkout()
        if problem:
            problems.append(problem)
    except Exception as exc:  # noqa: BLE001
        problems.append(f"cannot check the checkout: {exc}")
    if rank == 0:
        print("\n".join(lines))
        for p in problems:
            print(f"doctor: PROBLEM: {p}", file=sys.stderr)
        print("doctor: OK" if not problems else "doctor: the stack is incomplete (see above); run `make setup`")
    return 0 if not problems else 1


#: exit codes of ``nemablend solve`` (docs/scenes.md); 130 / 143 after SIGINT / SIGTERM (solver/errors.py)
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_UNSTABLE = 0, 1, 2, 3
#: exit code when stdout was closed early (``nemablend scenes --keys | head``): 128 + SIGPIPE, the status
#: a shell reports for a writer its reader left
EXIT_PIPE = 141


def scenes(argv: list[str]) -> int:
    """``nemablend scenes``: the built-in scenes, one line each; ``--show NAME`` prints one; ``--keys``
    lists every scene key with its default."""
    from nemablend.solver import scene as scn

    ap = argparse.ArgumentParser(prog="nemablend scenes", description="the built-in scenes")
    ap.add_argument("--show", metavar="NAME", help="print the TOML of one built-in scene")
    ap.add_argument("--keys", action="store_true", help="every scene key with its default")
    a = ap.parse_args(argv)
    if a.keys:
        print(scn.describe_keys())
        return EXIT_OK
    if a.show:
        if a.show not in scn.builtin_names():
            raise scn.SceneError(f"scene {a.show!r}: not a built-in scene ({', '.join(scn.builtin_names())})")
        print((scn.SCENE_DIR / f"{a.show}.toml").read_text(), end="")
        return EXIT_OK
    for name in scn.builtin_names():
        sc = scn.load(name)
        print(f"{name:<16} {sc.model:<16} {sc.description}")
    return EXIT_OK


def solve_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="nemablend solve", description="solve a built-in scene or a scene file")
    ap.add_argument("scene", help="a built-in scene (nemablend scenes) or a TOML file")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scene key by its dotted path, e.g. --set h=0.005 --set director.alpha_deg=30")
    ap.add_argument("--out", default=None, help="output folder (default results/<scene name>)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON on stdout (implies --quiet)")
    ap.add_argument("--allow-unstable", action="store_true",
                    help="exit 0 also when the final state is converged but not a certified minimum")
    ap.add_argument("--overwrite", action="store_true",
                    help="the output folder may hold a previous run: remove that run's files first "
                         "(without it such a folder is refused, before anything is computed)")
    ap.add_argument("--resume", metavar="DIR", default=None,
                    help="continue the interrupted continuation whose last good state is in DIR (the same "
                         "scene and --set options; refused if they differ); the results go to DIR")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    return ap


def _shape_line(s: dict) -> str:
    """The final state's shape in a few words: flat, the defect's cone or e-cone against its prediction,
    else the fitted sphere (the ribbon's measure)."""
    mid, ref = s.get("midsurface") or {}, s.get("reference") or {}
    if mid.get("flat"):
        return "flat"
    if "half_angle_deg" in ref:
        return f"cone half-angle {ref['half_angle_deg']:.4g}° (predicted {ref['prediction']['half_angle_deg']:.4g}°)"
    ec = ref.get("econe") or {}
    if "n_folds" in ec:
        return (f"{ec['n_folds']}-fold e-cone, largest latitude {ec['latitude_max_deg']:.4g}° "
                f"(thin limit {ec['latitude_max_predicted_deg']:.4g}°)")
    return f"sphere fit R = {mid['sphere_radius']:.5g}" if "sphere_radius" in mid else ""


def solve(argv: list[str]) -> int:
    """``nemablend solve``: load and validate the scene (before any mesh or form), solve, write."""
    import json

    from nemablend.solver import scene as scn
    from nemablend.solver.mpiutils import print0, set_quiet

    from nemablend.solver.errors import UserError

    a = solve_parser().parse_args(argv)
    if a.resume is not None and a.overwrite:
        raise UserError("--resume keeps the folder's files and --overwrite removes them: give one of them")
    if a.resume is not None and a.out is not None and os.path.abspath(a.out) != os.path.abspath(a.resume):
        raise UserError(f"--resume {a.resume} writes into {a.resume}; --out {a.out} names another folder: drop --out")
    sc = scn.load(a.scene, a.overrides)
    if a.quiet or a.json:
        set_quiet(True)
        sc.solver.verbose = False
    out = a.resume or a.out or f"results/{sc.name}"
    from nemablend.solver.run import solve as run

    res = run(sc, out, existing="clean" if a.overwrite else "refuse", resume=a.resume is not None)
    s = res.summary
    if a.json:
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            from nemablend.solver.output import _jsonable

            print(json.dumps(_jsonable(s), indent=2))
    shape = _shape_line(s)
    print0(f"{sc.name}: converged = {s['converged']}, stable = {s['stable']}, "
           f"E = {s['energy']['total']:.10e}, {shape}; {s['newton_iterations']['total']} Newton its; results in {out}/")
    if not s["converged"]:
        print0(f"{sc.name}: FAILED at {s['failure']}")
        return EXIT_FAILED
    if s["stable"] is False and not a.allow_unstable:
        print0(f"{sc.name}: the final state is not a certified minimum ({s['negative_eigenvalues']} negative "
               "eigenvalues); exit code 3 (--allow-unstable: 0)")
        return EXIT_UNSTABLE
    return EXIT_OK


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nemablend", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("doctor", help="check the numerical stack")
    sub.add_parser("scenes", help="list the built-in scenes", add_help=False)
    sub.add_parser("solve", help="solve a scene (nemablend solve --help)", add_help=False)
    study = sub.add_parser("study", help="parameter studies")
    study_sub = study.add_subparsers(dest="study", required=True)
    from nemablend.solver import thickness

    thickness.add_parser(study_sub)
    args, rest = parser.parse_known_args(argv)
    if args.command == "doctor":
        return doctor(rest)
    if args.command == "scenes":
        return scenes(rest)
    if args.command == "solve":
        return solve(rest)
    if args.command == "study" and args.study == "thickness":
        return int(thickness.main(args, rest) or 0)
    parser.error(f"unknown command {args.command}")  # pragma: no cover
    return EXIT_USAGE


def _main_piped(argv: list[str] | None = None) -> int:
    """:func:`_main`, quiet when stdout is a pipe whose reader has gone (``| head``): no traceback, no
    error line, exit code :data:`EXIT_PIPE`."""
    try:
        code = _main(argv)
        sys.stdout.flush()  # a pending write fails here, not in the interpreter's final flush
        return code
    except BrokenPipeError:
        # the interpreter flushes stdout once more at exit: point it at /dev/null so that fails quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return EXIT_PIPE


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``nemablend`` console script: any error on any rank ends every rank with one
    line and an exit code (1 failure, 2 bad input, 130/143 SIGINT/SIGTERM; ``--debug`` shows the
    traceback), never a hang."""
    from nemablend.solver.mpiutils import run_main

    return run_main(_main_piped, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
