"""Is the running nemablend the code of the checkout the user is working in?

The set-up installs nemablend *editable* into ``<checkout>/.venv/<release>``: the virtual
environment's import hook and console script name the checkout by its absolute path. A copied or
moved checkout (with its ``.venv``) therefore silently runs the code of the original one.
:func:`check_checkout` detects that from three places that name a checkout -- the virtual
environment (``sys.prefix``), the script being run and the current folder -- and compares each
with the folder the nemablend packages are imported from. Standard library only (``doctor``
must work when the numerical stack does not).
"""
from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from typing import Iterable

#: the installed packages and the checkout folder each one is loaded from (see pyproject.toml)
PACKAGES = ("nemablend", "nemablend.solver", "nemablend.forms", "nemablend.meshes")


def is_checkout(folder: Path) -> bool:
    """Whether ``folder`` is the root of a nemablend checkout (its pyproject.toml names nemablend)."""
    try:
        text = (folder / "pyproject.toml").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    return (folder / "nemablend" / "__init__.py").is_file() and 'name = "nemablend"' in text


def find_checkout(start: str | os.PathLike) -> Path | None:
    """The checkout that contains ``start`` (the nearest one walking up), resolved; None if none."""
    here = Path(start).resolve()
    for folder in (here, *here.parents):
        if is_checkout(folder):
            return folder
    return None


def code_checkouts(packages: Iterable[str] = PACKAGES) -> dict[str, Path]:
    """Package name → the checkout it is imported from (found without running the packages' code).

    Every package ``<checkout>/<folder>/__init__.py`` lives one level below its checkout.
    """
    out: dict[str, Path] = {}
    for name in packages:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is not None and spec.origin:
            out[name] = Path(spec.origin).resolve().parents[1]
    return out


def _venv_prefix() -> Path | None:
    return Path(sys.prefix) if sys.prefix != getattr(sys, "base_prefix", sys.prefix) else None


def check_checkout(code: dict[str, Path] | Path | None = None, *, cwd: str | os.PathLike | None = None,
                   prefix: str | os.PathLike | None = None, script: str | os.PathLike | None = None,
                   ) -> str | None:
    """A one-line problem when the imported code is not the checkout in use, or None when it is.

    Args:
        code: where the code comes from: a checkout folder, or package name → checkout
            (default: :func:`code_checkouts`, i.e. where ``nemablend`` and its subpackages import from).
        cwd: the current folder (default: ``os.getcwd()``); checked if it is inside a checkout.
        prefix: the virtual environment (default: ``sys.prefix`` when running in one); checked if it
            lies inside a checkout, as ``<checkout>/.venv/<release>`` does.
        script: the script being run (default: ``sys.argv[0]`` if it is a file), e.g. a console
            script ``<checkout>/.venv/<release>/bin/nemablend``.
            For ``cwd``, ``prefix`` and ``script``, None takes the default and ``""`` skips the check.

    Returns:
        None if every checkout named by ``prefix``, ``script`` and ``cwd`` is the one the code comes
        from (places outside any checkout name none); otherwise the first mismatch, with its fix.
    """
    if code is None:
        code = code_checkouts()
    if isinstance(code, (str, os.PathLike)):
        code = {"nemablend": Path(code)}
    roots = sorted({Path(p).resolve() for p in code.values()})
    if not roots:
        return "cannot locate the nemablend packages; run `make setup` in the checkout"
    if len(roots) > 1:
        where = ", ".join(f"{name} from {Path(p).resolve()}" for name, p in sorted(code.items()))
        return f"nemablend is imported from several checkouts ({where}); run `make setup` in the checkout you use"
    root = roots[0]
    if prefix is None:
        prefix = _venv_prefix()
    if script is None and sys.argv and sys.argv[0] and Path(sys.argv[0]).is_file():
        script = sys.argv[0]
    claims = [
        ("the virtual environment", prefix),
        ("the script", script),
        ("the current folder", os.getcwd() if cwd is None else cwd),
    ]
    for what, place in claims:
        if not place:  # None or "": this place names no checkout
            continue
        other = find_checkout(place)
        if other is None or other == root:
            continue
        if what == "the current folder":
            return (f"the current folder ({place}) is in the checkout {other}, but the nemablend code running is "
                    f"that of {root}; use the environment of {other} (run `make setup` there)")
        return (f"{what} ({place}) belongs to the checkout {other}, but the nemablend code running is that of "
                f"{root} (the checkout was copied or moved after its set-up); run `make setup` in {other}")
    return None


def loaded_blas() -> str | None:
    """The BLAS library this process has loaded (its path from ``/proc/self/maps``), or None if unknown.

    Debian resolves ``libblas.so.3`` through its alternatives: the reference BLAS (package libblas3) or
    OpenBLAS (libopenblas0-serial, which ``make setup`` installs); MUMPS's dense kernels run several
    times faster with the latter (docs/performance.md).
    """
    try:
        with open("/proc/self/maps") as fh:
            paths = {ln.split()[-1] for ln in fh if "blas" in ln.rsplit("/", 1)[-1]}
    except OSError:
        return None
    return ", ".join(sorted(os.path.realpath(p) for p in paths)) or None
