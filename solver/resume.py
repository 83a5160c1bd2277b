"""The record of a solve in progress: what an interrupt's summary says, and what a resume starts from.

:func:`~nemablend.solver.run.solve` makes a :class:`RunRecord` the solve in progress
(:func:`recording`); the start and continuation fill it from collective results only, so every rank
holds the same record and the summary of an interrupt (:func:`interrupted`) needs no communication.
After every converged continuation step :meth:`RunRecord.save` writes ``last_good.*``;
``--resume DIR`` checks the saved scene key (:func:`check_resume`, before any mesh) and
:func:`continuation_setup` loads the state and the step size, so the resumed continuation tries the
uninterrupted run's parameter values (docs/scenes.md, "Interrupting and resuming a solve").
"""
from __future__ import annotations

import dataclasses
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from nemablend.solver.errors import Interrupted
from nemablend.solver.mpiutils import print0
from nemablend.solver.scene import Scene


@dataclasses.dataclass
class RunRecord:
    """The solve in progress: what an interrupt's summary reports, and the state a resume starts from.

    Every rank holds the same record (it is filled from collective results only), so the summary of
    an interrupt needs no communication.
    """

    sc: Scene
    outdir: Path
    resume: dict | None = None  #: last_good.json of the run being resumed
    phase: str = "setup"  #: "setup" (mesh, forms), "solve" (start, continuation), "output"
    start: str | None = None
    parameter: str | None = None
    param: Any = None  #: the continued fem.Constant (its value: the step being solved)
    steps: list = dataclasses.field(default_factory=list)
    last_good: str | None = None
    t0: float = dataclasses.field(default_factory=time.perf_counter)

    def save(self, msh, functions, names, named: dict, parameter: str, x, steps: list, extra: dict, comm) -> None:
        """Write the last good state after a converged step (what a resume needs to go on exactly)."""
        from nemablend.solver import output

        sc = self.sc
        meta = {parameter: x.value, "parameter": parameter, "value": x.value, "step": x.index,
                "next_step": x.next_step, "h": sc.h, "model": sc.model, "scene_key": sc.key(),
                "scene": sc.to_dict(), "start": self.start, "steps": steps, **extra}
        output.save_state(self.outdir, msh, functions, names, meta, comm=comm, state=named)
        self.last_good, self.steps = "last_good.xdmf", list(steps)


#: the solve in progress (set by :func:`recording`; the nested 2D solve of a lift2d start has no folder)
_ACTIVE: RunRecord | None = None


@contextmanager
def recording(run: RunRecord | None) -> Iterator[RunRecord | None]:
    """Make ``run`` the solve in progress for the block (nestable: the previous one comes back)."""
    global _ACTIVE
    previous, _ACTIVE = _ACTIVE, run
    try:
        yield run
    finally:
        _ACTIVE = previous


def active_run(outdir: Path | None) -> RunRecord | None:
    """The record of the solve in progress if it writes to ``outdir`` (None for a nested solve)."""
    run = _ACTIVE
    return run if (run is not None and outdir is not None and Path(outdir) == run.outdir) else None


def continuation_setup(sc: Scene, run: RunRecord | None, param, name: str, target: float, named: dict,
                        comm) -> tuple[list, dict]:
    """The steps done so far and the continuation's step options; on a resume, the saved state loaded.

    The options are the first run's (first step, min = first/64, max = the whole span) and, on a
    resume, the saved step size goes on: the resumed continuation tries the same parameter values.
    """
    from nemablend.solver import output

    step0 = sc.continuation.step
    kw = {"step": step0, "min_step": step0 / 64, "max_step": max(abs(target - float(param.value)), step0)}
    done: list = []
    if run is not None:
        run.parameter, run.param = name, param
    if run is not None and run.resume is not None:
        meta = output.read_state_npz(run.outdir / "last_good.npz", named, comm)
        from nemablend.solver.mpiutils import collective_check

        collective_check(meta.get("scene_key") == sc.key(), f"{run.outdir}/last_good.npz is of scene key "
                         f"{meta.get('scene_key')}, not {sc.key()} (last_good.json's): solve again", comm, user=True)
        if meta.get("step") != run.resume.get("step"):  # a run cut off between the two writes
            print0(f"[{sc.name}] last_good.npz is of step {meta.get('step')}, last_good.json of step "
                   f"{run.resume.get('step')}: resuming from the .npz (written first)", comm=comm)
        run.resume = meta
        param.value = float(meta["value"])
        kw["step"] = float(meta["next_step"])
        kw["first_index"] = int(meta["step"])
        done = list(meta["steps"])
        run.steps, run.last_good = list(done), "last_good.xdmf"
        print0(f"[{sc.name}] resuming from {run.outdir}/last_good.npz: step {meta['step']}, {name} = "
               f"{float(meta['value']):.6g}, next step {kw['step']:.6g}", comm=comm)
    return done, kw


def _scene_differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """The dotted keys where two scene dicts differ, as ``key: a vs b``."""
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _scene_differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: {va!r} vs {vb!r}")
    return out


def check_resume(sc: Scene, outdir: Path, comm) -> dict:
    """last_good.json of ``outdir`` if the resolved scene is the one it was saved from (collective)."""
    import json

    from nemablend.solver.errors import UserError
    from nemablend.solver.mpiutils import collective

    meta = None
    with collective(comm, where=f"resuming from {outdir}"):
        if comm.rank == 0:
            path = outdir / "last_good.json"
            if not path.is_file():
                raise UserError(f"--resume {outdir}: no last_good.json there (the run stopped before its first "
                                "converged continuation step, or started without a continuation): solve again")
            try:
                meta = json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                raise UserError(f"--resume {outdir}: cannot read last_good.json ({exc})") from exc
            if meta.get("scene_key") != sc.key():
                saved = meta.get("scene")
                diff = "; ".join(_scene_differences(
                    {k: v for k, v in saved.items() if k not in ("name", "description", "output")},
                    {k: v for k, v in sc.to_dict().items() if k not in ("name", "description", "output")}))[:400] \
                    if isinstance(saved, dict) else ""
                raise UserError(f"--resume {outdir}: the saved state is of scene key {meta.get('scene_key')}, this "
                                f"scene resolves to {sc.key()}" + (f" (saved vs given: {diff})" if diff else "")
                                + "; resume with the scene and --set options of that run")
            if "next_step" not in meta or not (outdir / "last_good.npz").is_file():
                raise UserError(f"--resume {outdir}: last_good.json has no raw state (last_good.npz, next_step): "
                                "written by an older nemablend; solve again")
    return comm.bcast(meta, root=0)


def interrupted(run: RunRecord, err: KeyboardInterrupt, comm) -> Interrupted:
    """Write the summary of an interrupted solve (rank 0, no communication) and return the exception to raise.

    No collective call here: the other ranks may be interrupted elsewhere, or not at all (then the
    CLI's exit path aborts the job after its timeout). The energy of the last good state is its
    step's ``solver_energy``; the physical energies are computed by the resumed run.
    """
    import json

    from nemablend.solver import output

    signum = getattr(err, "signum", 2)
    sig = Interrupted(signum).signal_name
    sc, steps, pname = run.sc, run.steps, run.parameter
    if comm.rank == 0:  # the signal may have come after last_good.json was written but before save() returned
        try:
            saved = json.loads((run.outdir / "last_good.json").read_text())
            if len(saved.get("steps", [])) > len(steps) and saved.get("scene_key") == sc.key():
                steps, run.last_good = list(saved["steps"]), "last_good.xdmf"
                pname = pname or saved.get("parameter")
        except (OSError, ValueError):
            pass
    trial = float(run.param.value) if run.param is not None else None
    pname = pname or "s"
    last = steps[-1].get(pname) if steps else None
    where = {"setup": "while building the mesh and the forms", "solve": "during the solve",
             "output": "after the solve, while writing the outputs"}[run.phase]
    failure = {"step": len(steps) + (1 if run.phase != "output" else 0), "parameter": pname,
               "value": last, "trial_value": trial if run.phase == "solve" else None,
               "reason": f"interrupted ({sig}) {where}", "signal": sig, "phase": run.phase,
               "last_good_state": run.last_good}
    summary = {
        "scene": {"name": sc.name, "key": sc.key(), "resolved": sc.to_dict()},
        "model": sc.model, "h": sc.h, "s0": sc.s0, "s": sc.s,
        "versions": output.versions(), "ranks": comm.size, "dofs": None,
        "wall_time_s": {"total": time.perf_counter() - run.t0},
        "start": run.start, "continuation_steps": len(steps),
        "newton_iterations": {"total": int(sum(x["newton_iterations"] for x in steps)), "per_step": steps},
        "converged": False, "failure": failure, "stable": None, "negative_eigenvalues": None, "flat": None,
        "energy": None, "constraint_residual": None, "midsurface": {}, "reference": None,
        "files": {k: k for k in ("last_good.xdmf", "last_good.h5", "last_good.npz", "last_good.json")}
        if run.last_good else {},
    }
    if run.resume is not None:
        summary["resumed_from"] = resumed_from(run.resume)
    if comm.rank == 0:
        output.atomic_write_json(run.outdir / "summary.json", summary)
    msg = f"interrupted ({sig}) {where}"
    if run.last_good:
        msg += (f"; last good state {run.outdir}/last_good.xdmf (step {len(steps)}, {pname} = {last:.6g}); "
                f"continue with --resume {run.outdir}")
    return Interrupted(signum, msg)


def resumed_from(meta: dict) -> dict:
    """The summary's ``resumed_from``: the saved step it went on from."""
    return {"step": meta.get("step"), "parameter": meta.get("parameter"), "value": meta.get("value")}
