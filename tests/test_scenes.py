"""Scenes: validation before any mesh (every message names the key, the value and what is allowed),
TOML and ``--set``, the resolved echo, and every built-in scene solved at a small size through the CLI,
serially and under ``mpirun -n 2``, with the outputs of docs/outputs.md checked.

References: the validation rules are the documented ones (docs/scenes.md); the small solves check the
output contract and the computed status fields (converged, stable, flat come from the results), and
the parallel run must give the serial energy to solver tolerance (the same discrete problem).
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import ROOT, clean_env, mpirun_prefix
from nemablend.solver import scene as scn

NEMABLEND = [sys.executable, "-m", "nemablend.solver.cli"]


# ------------------------------------------------------------------ validation (no dolfinx needed)
@pytest.mark.parametrize("sets, fragment", [
    (["h=0"], "scene key 'h' = 0.0: must be positive"),
    (["h=-0.01"], "scene key 'h' = -0.01: must be positive"),
    (["h=nan"], "scene key 'h' = nan: must be a finite number"),
    (["h=inf"], "'h' = inf: must be a finite number"),
    (["h=abc"], "scene key 'h' = 'abc': must be a number"),
    (["s=-1"], "scene key 's' = -1.0: must be > -1"),
    (["s0=inf"], "scene key 's0' = inf: must be a finite number"),
    (["model=4d"], "scene key 'model' = '4d': must be one of 3d, 2d-blended"),
    (["domain.cells=[41, 4]"], "nx must be even"),
    (["domain.cells=[0, 4]"], "two whole numbers from 1 to 5000"),
    (["domain.cells=[10, -3]"], "two whole numbers from 1 to 5000"),
    (["domain.length=abc"], "must be a positive number or \"full\""),
    (["domain.size=0"], "scene key 'domain.size' = 0.0: must be positive"),
    (["domain.kind=torus"], "scene key 'domain.kind' = 'torus': must be one of ribbon, rectangle, disk"),
    (["director.foo=1"], "scene key 'director.foo' is unknown; 'director' allows: kind"),
    (["colour=1"], "scene key 'colour' is unknown; allowed at the top level"),
    (["s=0.2"], "the closing length exists for the sphere ribbon"),
    (["discretisation.degree=7"], "scene key 'discretisation.degree' = 7: must be one of"),
    (["start.kind=lift2d"], "lift2d (a 2D solve lifted into the slab) is a start of model 3d"),
    (["s=x +"], "scene key 's' = 'x +'"),
    (["s=__import__('os')"], "scene key 's' = \"__import__('os')\""),
    (["output.fields=1"], "scene key 'output.fields' = 1: must be true or false"),
    (["director.kind=defect"], "a hole core needs a disk or annulus domain"),
    (["domain.path=nan"], "scene key 'domain.path' = nan: must be a string"),  # the fuzz found it: a NaN
    (["director.expression=1"], "scene key 'director.expression' = 1: must be a string"),  # broke the echo
])
def test_bad_keys_are_refused_with_one_line_naming_key_and_value(sets, fragment):
    with pytest.raises(scn.SceneError) as info:
        scn.load("ribbon", sets)
    msg = str(info.value)
    assert fragment in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("name, sets, fragment", [
    ("cone", ["start.kind=econe"], "needs an excess angle (the circles' length ratio c_tt = 0.816497 must exceed 1"),
    ("anticone", ["start.kind=econe", "model=3d"], "the e-cone start is a start of the 2D models"),
    ("anticone", ["start.kind=econe", "s=x"], "needs a disk or annulus with a +1 defect"),
    ("anticone", ["start.folds=3"], "'start.folds' = 3: is the number of folds of the econe start"),
    ("anticone", ["start.kind=econe", "start.folds=1"], "'start.folds' = 1: must be >= 2"),
    ("anticone", ["domain.symmetry=13"], "'domain.symmetry' = 13: a D_n-invariant mesh"),
    ("ribbon", ["domain.symmetry=2"], "'domain.symmetry' = 2: a D_n-invariant mesh is made for disk and annulus"),
])
def test_econe_start_and_symmetric_mesh_keys(name, sets, fragment):
    """The e-cone start needs an excess-angle +1 defect (the cone's c_tt = λ1² = 0.816497 at s0 = ½,
    s = 0, the gallery's sin β, is refused by its value); folds and symmetry are checked before
    anything is built."""
    with pytest.raises(scn.SceneError) as info:
        scn.load(name, sets)
    msg = str(info.value)
    assert fragment in msg, msg
    assert "\n" not in msg
    ok = scn.load("anticone", ["start.kind=econe", "start.folds=3", "domain.symmetry=3"])
    assert (ok.start.folds, ok.domain.symmetry) == (3, 3)


def test_disk_scenes_check_their_geometry():
    with pytest.raises(scn.SceneError, match="'director.core_radius' = 2.0: must be smaller than domain.radius"):
        scn.load("cone", ["director.core_radius=2.0"])
    with pytest.raises(scn.SceneError, match="a defect with a hole must sit at the disk's centre"):
        scn.load("cone", ["director.center=[0.2, 0.0]"])
    with pytest.raises(scn.SceneError, match="'director.kind' = 'ribbon': the ribbon director lives on the ribbon"):
        scn.load("cone", ["director.kind=ribbon"])
    with pytest.raises(scn.SceneError, match="an annulus needs 0 < inner_radius < radius"):
        scn.load("cone", ["domain.kind=annulus", "domain.inner_radius=1.5"])


def test_files_names_and_overrides(tmp_path):
    assert set(scn.builtin_names()) >= {"ribbon", "ribbon-segment", "cone", "spiral", "anticone", "ribbon-heated"}
    for name in scn.builtin_names():
        sc = scn.load(name)
        assert sc.name == name and sc.description
        for key in ("h", "s0", "s", "model"):
            assert key in (scn.SCENE_DIR / f"{name}.toml").read_text(), (name, key)
    f = tmp_path / "mine.toml"
    f.write_text('model = "2d-blended-free"\nh = 0.02\ns = "0.5 + 0.5*smoothstep(0.2, 0.8, x/3)"\n'
                 '[domain]\nkind = "rectangle"\nlength = 3.0\n[director]\nkind = "angle"\nexpression = "0.3*y"\n')
    sc = scn.load(str(f), ["director.expression=0.1*x", "domain.size=0.25"])
    assert sc.name == "mine" and sc.h == 0.02 and sc.director.expression == "0.1*x" and not sc.uniform_activation
    assert sc.domain.size == 0.25
    # the echo reads back to the same scene, and the key ignores names and outputs but not physics
    again = scn.from_dict(sc.to_dict())
    assert again == sc and again.key() == sc.key()
    assert scn.load(str(f), ["output.png=false"]).key() == scn.load(str(f)).key()
    assert scn.load(str(f), ["h=0.03"]).key() != scn.load(str(f)).key()
    with pytest.raises(scn.SceneError, match="not valid TOML"):
        bad = tmp_path / "bad.toml"
        bad.write_text("h = = 1\n")
        scn.load(str(bad))
    with pytest.raises(scn.SceneError, match="no such file"):
        scn.load(str(tmp_path / "missing.toml"))
    with pytest.raises(scn.SceneError, match="expected key=value"):
        scn.load("ribbon", ["h"])


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    for args in (["solve", "ribbon", "--set", "h=0"], ["solve", "nosuch"], ["solve", "ribbon", "--set", "domain.cells=[1,2,3]"]):
        p = subprocess.run(NEMABLEND + args + ["--out", str(tmp_path / "o")], capture_output=True, text=True,
                           cwd=ROOT, env=clean_env(), timeout=120)
        assert p.returncode == 2, (args, p.returncode, p.stderr)
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("nemablend: error: "), p.stderr
        assert "Traceback" not in p.stdout + p.stderr
        assert not (tmp_path / "o").exists()  # nothing was built or written


# ------------------------------------------------------------------ every built-in scene, small
#: small settings of every built-in scene (seconds each); the physics is the gallery's, here the path
SMALL = {
    "ribbon": ["domain.cells=[24, 4]"],
    "ribbon-segment": ["domain.cells=[12, 4]"],
    "ribbon-heated": ["domain.cells=[12, 4]", "continuation.step=0.5"],
    "cone": ["domain.size=0.3", "director.core_radius=0.15", "h=0.02", "continuation.step=1.0"],
    "spiral": ["domain.size=0.3", "director.core_radius=0.15", "h=0.02", "continuation.step=1.0"],
    "anticone": ["domain.size=0.3", "director.core_radius=0.15", "h=0.02", "continuation.step=1.0"],
    # a 3D slab on a rectangle with a uniform director and a field s(x); the 2D model on the other strip
    "graded-strip": ["h=0.1", "domain.size=0.34", "continuation.step=1.0"],
    "graded-strip-along": ["model=2d-blended-free", "h=0.1", "domain.size=0.2", "continuation.step=0.5"],
    "graded-strip-held": ["model=2d-blended-free", "h=0.1", "domain.size=0.25", "continuation.step=0.5"],
}
SPEC_KEYS = ("scene", "model", "h", "s0", "s", "versions", "ranks", "dofs", "wall_time_s", "continuation_steps",
             "newton_iterations", "converged", "failure", "stable", "negative_eigenvalues", "flat", "energy",
             "constraint_residual", "midsurface", "reference", "files")


def _solve(name: str, out: Path, nprocs: int) -> dict:
    cmd = NEMABLEND + ["solve", name, "--quiet", "--out", str(out)] + [x for s in SMALL[name] for x in ("--set", s)]
    if nprocs > 1:
        cmd = mpirun_prefix(nprocs) + cmd
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=clean_env(), timeout=900)
    assert p.returncode in (0, 3), f"{' '.join(cmd)}: exit {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    s = json.loads((out / "summary.json").read_text())
    for k in SPEC_KEYS:
        assert k in s, (name, k)
    assert s["ranks"] == nprocs and s["scene"]["name"] == name
    assert s["converged"] is True and s["failure"] is None
    assert isinstance(s["stable"], bool) and (p.returncode == 0) == s["stable"]
    assert s["newton_iterations"]["total"] == sum(x["newton_iterations"] for x in s["newton_iterations"]["per_step"])
    for f in s["files"].values():
        assert (out / f).is_file(), (name, f)
    with open(out / "midsurface.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["x", "y", "X", "Y", "Z"] and len(rows) > 10
    pts = {(r[0], r[1]) for r in rows[1:]}
    assert len(pts) == len(rows) - 1  # each vertex once
    assert s["flat"] == s["midsurface"]["flat"]
    if not s["flat"]:
        assert s["midsurface"]["sphere_radius"] > 0
    # the echo is a scene: it reads back
    assert scn.from_dict(s["scene"]["resolved"]).key() == s["scene"]["key"]
    return s


@pytest.mark.parametrize("name", sorted(SMALL))
def test_every_builtin_scene_solves_serially_and_on_two_ranks(name, tmp_path):
    s1 = _solve(name, tmp_path / "np1", 1)
    s2 = _solve(name, tmp_path / "np2", 2)
    e1, e2 = s1["energy"]["total"], s2["energy"]["total"]
    assert abs(e1 - e2) <= 1e-8 * abs(e1), (name, e1, e2)
    assert s1["stable"] == s2["stable"] and s1["flat"] == s2["flat"]
    if name in ("ribbon", "ribbon-segment"):  # the closed-form reference: the sphere ribbon (s > s0) only
        ref = s1["reference"]
        L = s1["scene"]["resolved"]["domain"]["length"]
        area = ref["ribbon"]["ell"] if L == "full" else L
        assert abs(ref["energy"]["area"] - area) < 1e-12 and ref["ribbon"]["R"] > 0
        # the finite-h energy lies above the zone's stretching minimum (h f1 |S|, exact on the zone)
        assert s1["energy"]["stretching"] > ref["energy"]["stretching"] * (1 - 1e-3)
    elif name in ("cone", "spiral", "anticone"):  # the closed-form cone (forms.defects), computed only for them
        assert s1["reference"]["prediction"]["kind"] == ("excess cone" if name == "anticone" else "cone")
    else:  # the heated ribbon and the graded strips have no closed-form reference in the summary
        if name == "graded-strip-held":  # the rollers: the ends keep their x
            with open(tmp_path / "np1" / "midsurface.csv") as fh:
                rows = [list(map(float, r)) for r in list(csv.reader(fh))[1:]]
            assert max(abs(r[2] - r[0]) for r in rows if r[0] in (0.0, 1.0)) < 1e-10
        assert s1["reference"] is None


# ------------------------------------------------------------------ the field paths against the uniform ones
def _energy(sc) -> dict:
    from nemablend.solver.run import solve

    s = solve(sc).summary
    assert s["converged"], s["failure"]
    return s


def test_vertex_director_and_activation_field_reproduce_the_uniform_scene(tmp_path):
    """A mesh file with a per-vertex director angle (all equal to θ₀) and the activation given as an
    expression of x that is identically s: the same discrete problem as the uniform director θ₀ and the
    uniform s, so the same energy to solver tolerance (1e-10 relative) — the field paths (vertex data
    read, renumbered and interpolated after distribution; s₀ + t(s(x) − s₀) ramped in t) are checked
    against the plain Constants. A patterned s(x) that is not uniform changes the energy."""
    import meshio
    import numpy as np

    from nemablend import meshes

    tri = meshes.rectangle_triangulation(2.0, 1.0, 0.25, "structured")
    theta0 = 0.3
    meshio.write(tmp_path / "sheet.vtu", meshio.Mesh(np.column_stack([tri.points, np.zeros(len(tri.points))]),
                                                     [("triangle", tri.triangles)],
                                                     point_data={"theta": np.full(len(tri.points), theta0)}))
    common = ["h=0.05", "s0=0.5", "model=2d-blended-free", "continuation.step=1.0", "solver.verbose=false",
              "domain.kind=file", f"domain.path={str(tmp_path / 'sheet.vtu')!r}"]
    data = scn.load("ribbon-segment", common + ["s=0.8", "director.kind=data", "director.data=theta"])
    uni = scn.load("ribbon-segment", common + ["s=0.8", "director.kind=uniform", f"director.angle_deg={np.degrees(theta0)}"])
    field = scn.load("ribbon-segment", common + ["s='0.8 + 0*x'", "director.kind=uniform",
                                                 f"director.angle_deg={np.degrees(theta0)}"])
    e_data, e_uni, e_field = (_energy(x)["energy"]["total"] for x in (data, uni, field))
    assert abs(e_data / e_uni - 1) < 1e-10, (e_data, e_uni)
    assert abs(e_field / e_uni - 1) < 1e-10, (e_field, e_uni)
    patterned = scn.load("ribbon-segment", common + ["s='0.5 + 0.3*smoothstep(0.5, 1.5, x)'", "director.kind=uniform",
                                                     f"director.angle_deg={np.degrees(theta0)}"])
    assert abs(_energy(patterned)["energy"]["total"] / e_uni - 1) > 1e-3
    with pytest.raises(scn.SceneError, match="the mesh file has no such vertex data"):
        _energy(scn.load("ribbon-segment", common + ["director.kind=data", "director.data=phi"]))


def test_scene_key_separates_the_penalties_of_the_paper_model_only():
    """The AL penalty defines the paper's constrained model alone: its keys change the hash there
    (a pointwise-penalty state is never reused as a cell-mean one) and nowhere else."""
    a = scn.load("ribbon-segment")
    assert a.model == "2d-blended"
    assert scn.load("ribbon-segment", ["solver.al_penalty=pointwise"]).key() != a.key()
    assert scn.load("ribbon-segment", ["solver.al_intra_kappa=5"]).key() != a.key()
    free = scn.load("ribbon-segment", ["model=2d-blended-free"])
    assert scn.load("ribbon-segment", ["model=2d-blended-free", "solver.al_penalty=pointwise"]).key() == free.key()


def test_committed_study_points_keep_their_scene_keys():
    """Every scene study point committed under benchmarks/results (graded strips, heated ribbon) reproduces
    its stored scene key from its resolved scene: keys added since (`LATER_KEYS`, the AL penalty's) do
    not enter the hash at the defaults that reproduce the earlier behaviour, so those points stay
    reusable and a study run on them recomputes nothing (a regression lock on the hash itself)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
    # the scene-path studies' points (the ribbon study's own point solvers record no resolved scene)
    points = [(f, s) for f in sorted(root.glob("*/**/points/*/summary.json"))
              if "resolved" in (s := json.loads(f.read_text()))["scene"]]
    assert len(points) >= 70
    for f, s in points:
        assert scn.from_dict(s["scene"]["resolved"]).key() == s["scene"]["key"], f
