#!/usr/bin/python3
"""CLI end-to-end checks: build/native/hexmesh on public models, judged by the independent
judge (../shared/eval/judge.py), and on every file of ../shared/corpus/bad.

Prints 'N passed, M failed' and exits non-zero on any failure."""
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHARED = os.environ.get("HEXMESH_SHARED_DIR", os.path.join(os.path.dirname(ROOT), "shared"))
CLI = os.path.join(ROOT, "build", "native", "hexmesh")
JUDGE = os.path.join(SHARED, "eval", "judge.py")
PUBLIC = os.path.join(SHARED, "corpus", "public")
BAD = os.path.join(SHARED, "corpus", "bad")

# Judged models (small CAD parts; the judge costs ~7 s per 64k hexes).
JUDGED = ["joint", "u_block", "fandisk"]

# bad/README.md: reject (exit 2, message naming the problem) or repair (exit 0 + warnings).
REJECT = {
    "empty.stl": "empty",
    "truncated_binary_anchor.stl": "1050",
    "nan_coords_cube.stl": "triangle",
    # Open, and the winding number cannot decide its inside: the core falls apart (issue 13).
    "open_holes_elephant.stl": "cannot be decided",
    "open_teapot.stl": "cannot be decided",
}
REPAIR = {
    "solid_header_binary_dragknob.stl": None,
    "ascii_crlf_u_block.stl": None,
    "inverted_normals_spot.stl": "reoriented",
    "mixed_orientation_rotor.stl": "reoriented",
    "degenerate_triangles_joint.stl": "degenerate_removed",
    "duplicate_facets_pinion.stl": "duplicates_removed",
    "nonmanifold_scad_example017.stl": "nonmanifold_edges",
    "self_intersecting_two_spheres.stl": "shells",
}

results = []


def check(name, ok, detail=""):
    results.append(ok)
    print(("PASS " if ok else "FAIL ") + name + ("" if ok else ": " + detail), flush=True)


def run(args):
    return subprocess.run([CLI] + args, capture_output=True, text=True, timeout=600)


def mesh(model, tmp, extra=()):
    out = os.path.join(tmp, os.path.basename(model) + ".vtk")
    rep = os.path.join(tmp, os.path.basename(model) + ".json")
    p = run([model, "-o", out, "--report", rep, "--quiet"] + list(extra))
    return p, out, rep


def judged_models(tmp):
    for name in JUDGED:
        stl = os.path.join(PUBLIC, name + ".stl")
        p, out, rep = mesh(stl, tmp)
        if p.returncode != 0:
            check("mesh " + name, False, p.stderr)
            continue
        j = json.loads(subprocess.run(["/usr/bin/python3", JUDGE, out, "--stl", stl, "--samples", "4000"],
                                      capture_output=True, text=True, timeout=600).stdout)
        r = json.load(open(rep))
        check("judge valid " + name, j["verdict"]["valid"], str(j["verdict"]["reasons"]))
        check("no inverted " + name, j["scaled_jacobian"]["inverted"] == 0)
        check("hex count agrees " + name, j["hexes"] == r["mesh"]["hexes"], "%s vs %s" % (j["hexes"], r["mesh"]["hexes"]))
        check("min SJ agrees with judge " + name,
              abs(j["scaled_jacobian"]["min"] - r["quality"]["min_scaled_jacobian"]) < 1e-6,
              "%s vs %s" % (j["scaled_jacobian"]["min"], r["quality"]["min_scaled_jacobian"]))
        print("   %s: %d hexes, SJ min %.3f mean %.3f, cond in [1,2] %.3f, hausdorff %.4f, volume err %.3f"
              % (name, j["hexes"], j["scaled_jacobian"]["min"], j["scaled_jacobian"]["mean"],
                 j["condition"]["frac_in_1_2"], j["geometry"]["hausdorff_rel"],
                 j["geometry"]["volume_rel_error"]))


def bad_files(tmp):
    for name, needle in REJECT.items():
        p, out, _ = mesh(os.path.join(BAD, name), tmp)
        ok = (p.returncode == 2 and p.stderr.startswith("hexmesh: error:") and needle in p.stderr
              and not os.path.exists(out))
        check("reject " + name, ok, "exit %d, stderr %r" % (p.returncode, p.stderr))
    for name, code in REPAIR.items():
        p, out, rep = mesh(os.path.join(BAD, name), tmp)
        if p.returncode != 0:
            check("repair " + name, False, "exit %d: %s" % (p.returncode, p.stderr))
            continue
        codes = [w["code"] for w in json.load(open(rep))["warnings"]]
        check("repair " + name, code is None or code in codes, "warnings %s" % codes)


def options_and_usage(tmp):
    stl = os.path.join(PUBLIC, "joint.stl")
    p = run([stl, "-o", os.path.join(tmp, "x.vtk"), "--feature-angle", "abc"])
    check("bad option value exits 2", p.returncode == 2 and "feature-angle" in p.stderr, p.stderr)
    p = run([stl, "-o", os.path.join(tmp, "x.txt")])
    check("bad output extension exits 2", p.returncode == 2, p.stderr)
    p = run([os.path.join(tmp, "missing.stl"), "-o", os.path.join(tmp, "x.vtk")])
    check("missing input exits 2", p.returncode == 2 and "missing.stl" in p.stderr, p.stderr)
    p = run(["--help"])
    check("--help", p.returncode == 0 and "--curvature-angle" in p.stdout)
    for fmt in ["vtu", "mesh", "msh", "inp"]:
        out = os.path.join(tmp, "joint." + fmt)
        p = run([stl, "-o", out, "--quiet", "--max-level", "1"])
        check("writes ." + fmt, p.returncode == 0 and os.path.getsize(out) > 0, p.stderr)
    p = run([stl, "-o", os.path.join(tmp, "g.vtk"), "--stage", "grid", "--report", os.path.join(tmp, "g.json")])
    r = json.load(open(os.path.join(tmp, "g.json")))
    check("--stage grid writes the grid", p.returncode == 0 and r["output_stage"] == "grid"
          and r["mesh"]["hexes"] == r["grid"]["cells"], p.stderr)


def adaptive_grid_preview(tmp):
    """--dump-grid: the adaptive grid's leaves tile the level-0 box exactly, use several
    levels, and are far fewer than a uniform grid at the finest level."""
    import meshio
    import numpy as np
    stl = os.path.join(PUBLIC, "u_block.stl")
    out, rep, dump = (os.path.join(tmp, n) for n in ("ug.vtk", "ug.json", "ug_grid.vtk"))
    p = run([stl, "-o", out, "--stage", "grid", "--report", rep, "--max-level", "4",
             "--dump-grid", dump])
    ok = p.returncode == 0 and "adaptive grid preview, not conforming" in p.stderr
    check("--dump-grid runs and says it is a preview", ok, p.stderr)
    if not ok:
        return
    m = meshio.read(dump)
    hexes = m.cells_dict["hexahedron"]
    corners = m.points[hexes]
    volume = np.prod(corners.max(1) - corners.min(1), axis=1).sum()
    g = json.load(open(rep))["grid"]
    domain = np.prod(g["coarse_dims"]) * g["coarse_size"] ** 3
    check("adaptive leaves tile the level-0 box", abs(volume - domain) <= 1e-9 * domain,
          "%r vs %r" % (volume, domain))
    levels = np.unique(m.cell_data["level"][0])
    uniform = np.prod(g["coarse_dims"]) * 27.0 ** levels.max()
    check("adaptive grid mixes levels and is smaller than uniform",
          len(levels) >= 3 and len(hexes) < 0.1 * uniform, "%s, %d vs %d" % (levels, len(hexes), uniform))
    p = run([stl, "-o", out, "--dump-grid", os.path.join(tmp, "g.txt")])
    check("--dump-grid with a bad extension exits 2", p.returncode == 2 and "dump-grid" in p.stderr,
          p.stderr)


def main():
    if not os.path.exists(CLI):
        print("FAIL: %s not built (run tools/build)" % CLI)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        judged_models(tmp)
        bad_files(tmp)
        options_and_usage(tmp)
        adaptive_grid_preview(tmp)
    passed = sum(results)
    failed = len(results) - passed
    print("%d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
