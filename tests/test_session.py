"""A session solves one scene at several half-thicknesses with the kernels built once.

The reference of each warm solve (from the state at the previous h, by continuation in h) is an
independent cold solve of the scene at that h from its own default start: both are certified minima
of the same discrete energy, so they must agree to the Newton's tolerance (energies to 1e-10
relative; measured 5e-14 on the 2D segments and 1e-15 on the 3D one). A session compiles and loads no
kernel after its first solve (h is a Constant of every form).
"""
from __future__ import annotations

import pytest

QUIET = ["solver.verbose=false", "output.fields=false", "output.png=false"]


def _close(a: float, b: float, rtol: float = 1e-10) -> bool:
    return abs(a - b) <= rtol * max(abs(a), abs(b))


@pytest.mark.parametrize("model", ["2d-blended", "2d-blended-free"])
def test_sweep_in_h_reaches_the_cold_solve_2d(model, tmp_path):
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sets = QUIET + ["domain.cells=[12, 6]", f"model={model}"]
    with run.Session(scn.load("ribbon-segment", sets + ["h=0.01"])) as S:
        first = S.solve().summary
        warm = S.solve(tmp_path / "warm", h=0.007).summary
        again = S.solve(h=0.007).summary
        assert S.problem.opts.model == run.SHEET_MODELS[model]
    cold = run.solve(scn.load("ribbon-segment", sets + ["h=0.007"])).summary
    for s in (first, warm, again, cold):
        assert s["converged"] and s["stable"], s["failure"]
    assert warm["start"] == "previous" and warm["h"] == 0.007 and cold["start"] == "sphere"
    assert _close(warm["energy"]["total"], cold["energy"]["total"])
    assert abs(warm["midsurface"]["sphere_radius"] / cold["midsurface"]["sphere_radius"] - 1) < 1e-8
    # the same h again: the state held is converged already (0 Newton iterations), certified again
    assert again["newton_iterations"]["total"] == 0 and _close(again["energy"]["total"], warm["energy"]["total"])
    assert warm["kernels"]["kernels_compiled"] + warm["kernels"]["kernels_loaded"] == 0
    assert first["kernels"]["kernels_loaded"] + first["kernels"]["kernels_compiled"] > 0
    assert (tmp_path / "warm" / "summary.json").exists() and (tmp_path / "warm" / "midsurface.csv").exists()


def test_sweep_in_h_reaches_the_cold_solve_3d():
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sets = QUIET + ["model=3d", "domain.length=1.0", "domain.size=0.25", "discretisation.degree=2"]
    with run.Session(scn.load("ribbon-segment", sets + ["h=0.02"])) as S:
        S.solve()
        warm = S.solve(h=0.015).summary
    cold = run.solve(scn.load("ribbon-segment", sets + ["h=0.015"])).summary
    assert warm["converged"] and cold["converged"] and warm["stable"] == cold["stable"]
    assert warm["newton_iterations"]["per_step"][-1]["h"] == 0.015
    assert _close(warm["energy"]["total"], cold["energy"]["total"])
    assert warm["kernels"]["kernels_compiled"] + warm["kernels"]["kernels_loaded"] == 0


def test_a_session_whose_first_solve_failed_refuses_to_go_on():
    """A first solve that stops short of the target (here: one Newton iteration allowed) holds a state
    at another activation; a later solve from it would be labelled with the scene's s, so it is refused."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sets = QUIET + ["domain.cells=[4, 2]", "model=2d-blended-free", "start.kind=flat", "solver.max_it=1"]
    with run.Session(scn.load("ribbon-segment", sets)) as S:
        first = S.solve().summary
        assert not first["converged"] and first["failure"] is not None
        with pytest.raises(RuntimeError, match="first solve failed"):
            S.solve(h=0.007)


def test_session_refuses_a_bad_h_and_a_closed_session():
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    S = run.Session(scn.load("ribbon-segment", QUIET + ["domain.cells=[4, 2]", "model=2d-stretch"]))
    for bad in (0.0, -0.01, 2.0, float("nan"), "0.01"):
        with pytest.raises(scn.SceneError, match="scene key 'h'"):
            S.solve(h=bad)
    S.close()
    with pytest.raises(RuntimeError, match="closed"):
        S.solve()


@pytest.mark.parametrize("model", ["2d-blended-free", "3d"])
def test_solver_newton_options_reach_the_newton_and_keep_the_minimiser(model):
    """``solver.newton`` sets the Newton's options (here the line search's backtracking factor and, in
    3D, the saddle escape that is off by default); a different path to the same certified minimum."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sets = QUIET + [f"model={model}"] + (["domain.cells=[8, 4]"] if model != "3d" else
                                         ["domain.length=1.0", "domain.size=0.25", "discretisation.degree=2", "h=0.02"])
    with run.Session(scn.load("ribbon-segment", sets + ["solver.newton.backtrack=0.3",
                                                         "solver.newton.escape_saddles=true"])) as S:
        varied = S.solve().summary
        assert S.problem.newton.opts.backtrack == 0.3 and S.problem.newton.opts.escape_saddles
    base = run.solve(scn.load("ribbon-segment", sets)).summary
    assert varied["converged"] and base["converged"] and varied["stable"] and base["stable"]
    assert _close(varied["energy"]["total"], base["energy"]["total"], 1e-9)
    assert varied["scene"]["key"] != base["scene"]["key"]
    with pytest.raises(scn.SceneError, match="solver.newton.backtrack"):
        scn.load("ribbon-segment", ["solver.newton.backtrack=1.5"])
    with pytest.raises(scn.SceneError, match="solver.newton.nope' is unknown"):
        scn.load("ribbon-segment", ["solver.newton.nope=1"])


def test_structured_cells_of_a_3d_slab_are_the_grid_of_the_same_size():
    """``domain.cells`` on a 3D ribbon: the grid of nx × ny cells is the structured mesh that
    ``domain.size`` = L/nx = 1/ny gives (same unknowns, same energy to round-off); a gmsh mesh with
    cells is refused before anything is built."""
    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sets = QUIET + ["model=3d", "domain.length=1.0", "discretisation.degree=2", "h=0.03", "start.kind=flat",
                    "start.perturbation=0"]
    a = run.solve(scn.load("ribbon-segment", sets + ["domain.cells=[4, 4]"])).summary
    b = run.solve(scn.load("ribbon-segment", sets + ["domain.size=0.25"])).summary
    assert a["dofs"] == b["dofs"] and _close(a["energy"]["total"], b["energy"]["total"], 1e-12)
    with pytest.raises(scn.SceneError, match="domain.cells"):
        scn.load("ribbon-segment", ["model=3d", "domain.cells=[4, 4]", "domain.mesh=gmsh"])


def test_flat_branch_of_a_scene_and_the_study_bisection_agree_with_the_flat_subspace_path(tmp_path):
    """The critical thickness's flat states built from scenes. ``run.flat_branch_2d`` (flat subspace,
    certified on the full space) of the 1 × 1 segment on 16 × 15 cells reproduces the energies of the
    same branch built by hand (``tests/test_sheet2d.py``'s FLAT2D_SERIAL, serial dolfinx 0.5.2) to
    1e-9, stable at h = 0.0175 and not at 0.0145 (h_c ∈ [0.01625, 0.01651]); the study's bisection
    (``thickness.critical_2d``: a session of the flat scene, the full-space Newton) finds the same
    states there — an independent path to the same numbers."""
    from mpi4py import MPI

    from nemablend.solver import run
    from nemablend.solver import scene as scn
    from nemablend.solver import thickness as T
    from tests.test_sheet2d import FLAT2D_SERIAL

    sc = scn.load("ribbon-segment", QUIET + ["model=2d-blended-free", "h=0.0175", "domain.length=1.0",
                                             "domain.cells=[16, 15]", "solver.max_it=400"])
    fb = run.flat_branch_2d(sc, MPI.COMM_WORLD, prefix="fbscene_")
    fb.continuation_s(1.0, step=0.5)
    states = [fb.state(h) for h in (0.0175, 0.0145)]
    fb.destroy()
    assert [st["stable"] for st in states] == [True, False]
    for st, E in zip(states, FLAT2D_SERIAL["blended-free"]):
        assert _close(st["energy"], E, 1e-9), (st, E)
    cfg = T.StudyConfig(length=1.0, crit_bracket=(0.0145, 0.0175), crit_rtol=0.5)
    out = T.critical_2d(tmp_path, "2d-blended-free", 16, 15, cfg)
    assert out["converged"] and out["critical"]["bracket"] == [0.0145, 0.0175]
    by_h = {st["h"]: st for st in out["states"]}
    for st in states:
        assert by_h[st["h"]]["stable"] is st["stable"] and by_h[st["h"]]["z_max"] < 1e-10
        assert _close(by_h[st["h"]]["energy"], st["energy"], 1e-9)


@pytest.mark.mpi
def test_two_live_sessions_of_one_kind_have_their_own_petsc_options():
    """Each session draws its own PETSc options prefix (``run.session_prefix``; the same on every rank):
    an option set under one session's prefix (MUMPS's ordering ICNTL(7) = 2, AMF) reaches that session's
    factorisation only; the other keeps MUMPS's default (7, automatic). Solved interleaved, at h = 0.01
    and then 0.007, both reach the same energies (the ordering changes round-off only: 1e-10, as above)."""
    from mpi4py import MPI
    from petsc4py import PETSc

    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sc = scn.load("ribbon-segment", QUIET + ["domain.cells=[8, 4]", "model=2d-blended", "h=0.01"])
    with run.Session(sc) as A, run.Session(sc) as B:
        assert A.prefix != B.prefix and A.prefix.startswith("sheet2d") and B.prefix.startswith("sheet2d")
        assert len(set(MPI.COMM_WORLD.allgather(A.prefix))) == 1
        assert A.problem.opts.prefix == A.prefix and run.session_prefix("sheet2d") not in (A.prefix, B.prefix)
        key = f"{A.prefix}mat_mumps_icntl_7"
        PETSc.Options()[key] = 2
        try:
            out = [A.solve().summary, B.solve().summary, A.solve(h=0.007).summary, B.solve(h=0.007).summary]
            icntl7 = [S.problem.newton.ksp.getPC().getFactorMatrix().getMumpsIcntl(7) for S in (A, B)]
        finally:
            PETSc.Options().delValue(key)
        assert A.problem.newton.ksp.getOptionsPrefix() == A.prefix
    assert icntl7 == [2, 7]
    assert all(s["converged"] and s["stable"] for s in out), [s["failure"] for s in out]
    assert _close(out[0]["energy"]["total"], out[1]["energy"]["total"])
    assert _close(out[2]["energy"]["total"], out[3]["energy"]["total"])
    assert out[2]["h"] == out[3]["h"] == 0.007


def test_closed_sessions_leave_no_petsc_options():
    """Each session draws an options prefix of its own; its solver's entries leave PETSc's options
    database when the session is closed. PETSc 3.18 (Debian 12) holds at most 512 entries: before,
    a test run filled it after ~80 sessions and every later solver failed (error 55)."""
    from petsc4py import PETSc

    from nemablend.solver import run
    from nemablend.solver import scene as scn

    sc = scn.load("ribbon-segment", ["domain.cells=[4,2]", "h=0.1", "solver.verbose=false", "output.fields=false",
                                     "output.png=false"])
    before = set(PETSc.Options().getAll())
    for _ in range(3):
        run.solve(sc)
    assert set(PETSc.Options().getAll()) == before
