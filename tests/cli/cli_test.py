#!/usr/bin/python3
"""CLI end-to-end checks: build/native/hexmesh on every public model at the default options,
each mesh judged by the independent judge (../shared/eval/judge.py: a valid all-hex mesh,
boundary a closed 2-manifold); and on every file of ../shared/corpus/bad, where the repaired
files must mesh like the public model they came from.

Each model is meshed at the defaults once. A repaired bad file whose core mesh is byte-identical
to its source model's (all five SAME_MODEL files today) reuses the source's final report and
judge verdict instead of meshing to the end and judging the same mesh again (the final stage
and the judge are most of this suite's time). Public models and bad files share one pool of
JOBS workers.

Prints 'N passed, M failed' and exits non-zero on any failure. HEXMESH_CLI_MODELS=a,b limits
the public models (for a quick run); the default is all of them."""
import concurrent.futures
import hashlib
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

# Every public model meshes at the default options and is judged (validity, without --stl);
# these few are also judged against their STL (geometry; the judge costs ~7 s per 64k hexes).
GEOMETRY_JUDGED = ["joint", "u_block", "fandisk"]
# Meshes of a repaired or re-encoded bad file and of the public model it came from must agree
# to these relative tolerances (the repair leaves the same solid; ASCII rounding is 1e-7).
SAME_MODEL = {
    "solid_header_binary_dragknob.stl": "dragknob",
    "ascii_crlf_u_block.stl": "u_block",
    "inverted_normals_spot.stl": "spot",
    "degenerate_triangles_joint.stl": "joint",
    "duplicate_facets_pinion.stl": "pinion",
}
HEX_COUNT_TOL = 0.005
VOLUME_TOL = 0.01
JOBS = 2

# bad/README.md: reject (exit 2, message naming the problem) or repair (exit 0 + warnings).
REJECT = {
    "empty.stl": "empty",
    "truncated_binary_anchor.stl": "1050",
    "nan_coords_cube.stl": "triangle",
    # Open, and the winding number cannot decide its inside: the core falls apart (issue 13).
    "open_holes_elephant.stl": "cannot be decided",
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
    # Open, but its holes are small: the winding number decides, and it meshes as one piece.
    "open_teapot.stl": "open_edges",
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


def judge(mesh_path, stl=None, samples=2000):
    """The judge's JSON for a mesh (with --strict; geometry too when `stl` is given)."""
    args = ["/usr/bin/python3", JUDGE, mesh_path, "--strict", "--samples", str(samples)]
    p = subprocess.run(args + (["--stl", stl] if stl else []), capture_output=True, text=True, timeout=900)
    try:
        j = json.loads(p.stdout)
    except ValueError:
        j = {"verdict": {"valid": False, "reasons": ["judge failed: " + p.stderr[-400:]]}}
    j["exit"] = p.returncode
    return j


def digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def mesh_and_judge(stl, tmp, with_geometry):
    """Meshes `stl` at the default options and judges the mesh; (process, report, judge,
    sha256 of the mesh file)."""
    p, out, rep = mesh(stl, tmp)
    if p.returncode != 0:
        return p, None, None, None
    r = json.load(open(rep))
    j = judge(out, stl if with_geometry else None, 4000 if with_geometry else 2000)
    h = digest(out)
    os.remove(out)
    return p, r, j, h


def check_judged(name, p, r, j):
    if p.returncode != 0:
        check("mesh " + name + " at the defaults", False, "exit %d: %s" % (p.returncode, p.stderr[-600:]))
        return False
    check("mesh " + name + " at the defaults", r["mesh"]["hexes"] > 0, "no hexes")
    check("judge valid (--strict) " + name, j["exit"] == 0 and j["verdict"]["valid"], str(j["verdict"]["reasons"]))
    if "conformity" not in j:
        return False
    check("closed manifold boundary " + name, j["conformity"]["boundary_closed_2manifold"]
          and j["conformity"]["boundary_nonmanifold_vertices"] == 0, str(j["conformity"]))
    check("no inverted " + name, j["scaled_jacobian"]["inverted"] == 0)
    check("hex count agrees " + name, j["hexes"] == r["mesh"]["hexes"], "%s vs %s" % (j["hexes"], r["mesh"]["hexes"]))
    check("min SJ agrees with judge " + name,
          abs(j["scaled_jacobian"]["min"] - r["quality"]["min_scaled_jacobian"]) < 1e-6,
          "%s vs %s" % (j["scaled_jacobian"]["min"], r["quality"]["min_scaled_jacobian"]))
    g = j.get("geometry", {})
    print("   %s: %d hexes, SJ min %.3f mean %.3f, volume %.6g%s" % (
        name, j["hexes"], j["scaled_jacobian"]["min"], j["scaled_jacobian"]["mean"], j["hex_volume"]["total"],
        ", hausdorff %.4f, volume err %.3f" % (g["hausdorff_rel"], g["volume_rel_error"])
        if "hausdorff_rel" in g else ""), flush=True)
    return True


def public_names():
    names = sorted(f[:-4] for f in os.listdir(PUBLIC) if f.endswith(".stl"))
    only = [n for n in os.environ.get("HEXMESH_CLI_MODELS", "").split(",") if n]
    return [n for n in names if n in only] if only else names


def public_models(futures):
    """Checks every public model (or HEXMESH_CLI_MODELS) meshed at the defaults and judged;
    returns {name: (report, judge, mesh sha256)} of those that meshed and were judged."""
    done = {}
    for name, f in futures.items():
        p, r, j, h = f.result()
        if check_judged(name, p, r, j):
            done[name] = (r, j, h)
    return done


def same_model(bad_name, r, j, source):
    """A repaired bad file's mesh against its source model's: hexes and volume agree."""
    name = "%s meshes like %s" % (bad_name, source[0])
    sr, sj = source[1][:2]
    hexes, shexes = r["mesh"]["hexes"], sr["mesh"]["hexes"]
    check(name + ": hex count within %.1f%%" % (100 * HEX_COUNT_TOL),
          abs(hexes - shexes) <= HEX_COUNT_TOL * shexes, "%d vs %d hexes" % (hexes, shexes))
    vol, svol = j["hex_volume"]["total"], sj["hex_volume"]["total"]
    check(name + ": volume within %.0f%%" % (100 * VOLUME_TOL), abs(vol - svol) <= VOLUME_TOL * abs(svol),
          "%.6g vs %.6g" % (vol, svol))


def bad_files(tmp, public, futures):
    for name, needle in REJECT.items():
        p, out, _ = mesh(os.path.join(BAD, name), tmp)
        ok = (p.returncode == 2 and p.stderr.startswith("hexmesh: error:") and needle in p.stderr
              and not os.path.exists(out))
        check("reject " + name, ok, "exit %d, stderr %r" % (p.returncode, p.stderr))
    for name, code in REPAIR.items():
        p, r, j, reused = futures[name].result()
        if p.returncode != 0:
            check("repair " + name, False, "exit %d: %s" % (p.returncode, p.stderr))
            continue
        codes = [w["code"] for w in r["warnings"]]
        check("repair " + name, code is None or code in codes, "warnings %s" % codes)
        if code == "open_edges":  # bad/README: never a mesh full of holes
            # The winding number decided the inside (the pipeline rejects the file when the
            # cells it calls inside fall apart); the core keeps over 90 % of the volume, and
            # where the margin for the buffer layer splits a thin part off (open_teapot: 5
            # pieces for its 4 shells), the run says so.
            check("open file meshes without holes " + name,
                  r["core"]["volume_fraction"] > 0.9 and (r["core"]["pieces"] <= r["core"]["bodies"]
                                                          or "core_fragmented" in codes), str(r["core"]))
        if reused:
            print("   %s: core byte-identical to %s's; its final report and judge verdict are reused" % (name, reused), flush=True)
        if j is None or not check_judged(name, p, r, j) or name not in SAME_MODEL:
            continue
        source = SAME_MODEL[name]
        if source not in public:  # limited by HEXMESH_CLI_MODELS, or failed above
            sp, sr, sj, sh = mesh_and_judge(os.path.join(PUBLIC, source + ".stl"), tmp, False)
            if sp.returncode == 0:
                public[source] = (sr, sj, sh)
        if source in public:
            same_model(name, r, j, (source, public[source]))
        else:
            check(name + " has its source model " + source, False, "%s does not mesh" % source)


def core_digest(stl, tmp):
    """sha256 of the core mesh of `stl` at the default options (--stage core), or None."""
    sub = os.path.join(tmp, "core_" + os.path.basename(stl))
    os.makedirs(sub, exist_ok=True)
    p, out, rep = mesh(stl, sub, ["--stage", "core"])
    if p.returncode != 0:
        return None
    h = digest(out)
    os.remove(out)
    return h


def repair_one(name, code, tmp, source):
    """Meshes a bad file that must be repaired or meshed with a warning and judges the mesh.
    A file with a source model (`source`, the future of that model's mesh_and_judge) is first
    run to the core only, and so is its source: where the two cores are byte-identical the
    repaired surface meshes exactly like the source (the later stages are deterministic), so
    the source's final report and verdict stand for it (with the file's own warnings) and
    the final stage does not run again (it is most of a run's time). Otherwise the file is
    meshed to the end and judged.
    Returns (process, report, judge, name of the source whose verdict was reused or None)."""
    stl = os.path.join(BAD, name)
    if source is not None:
        sub = os.path.join(tmp, "first_" + name)
        os.makedirs(sub, exist_ok=True)
        p, out, rep = mesh(stl, sub, ["--stage", "core"])
        if p.returncode != 0:
            return p, None, None, None
        mine = digest(out)
        os.remove(out)
        # The pool runs jobs in submission order and the public models were submitted
        # first, so this waits only for a job that is already running.
        sp, sr, sj, _ = source.result()
        if sp.returncode == 0 and sj is not None and mine == core_digest(os.path.join(PUBLIC, SAME_MODEL[name] + ".stl"), tmp):
            r = dict(sr)
            r["warnings"] = json.load(open(rep))["warnings"]
            return p, r, sj, SAME_MODEL[name]
    p, out, rep = mesh(stl, tmp)
    if p.returncode != 0:
        return p, None, None, None
    r = json.load(open(rep))
    j = judge(out)
    os.remove(out)
    return p, r, j, None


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


def hex_volumes(points, hexes):
    """Volumes of VTK-order hexes: 24 tets about the centroid (faces split at their mean)."""
    import numpy as np
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (3, 0, 4, 7)]
    p = points[hexes]
    c = p.mean(1)
    v = np.zeros(len(hexes))
    for f in faces:
        m = p[:, list(f)].mean(1)
        for k in range(4):
            a, b = p[:, f[k]] - c, p[:, f[(k + 1) % 4]] - c
            v += np.einsum("ij,ij->i", a, np.cross(b, m - c)) / 6
    return v


def adaptive_grid_dump(tmp):
    """--dump-grid: the conforming adaptive grid fills the level-0 box exactly, uses several
    levels and templates, passes the judge (no hanging node), and is far smaller than a
    uniform grid at the finest level."""
    import meshio
    import numpy as np
    stl = os.path.join(PUBLIC, "u_block.stl")
    out, rep, dump = (os.path.join(tmp, n) for n in ("ug.vtk", "ug.json", "ug_grid.vtk"))
    p = run([stl, "-o", out, "--stage", "grid", "--report", rep, "--max-level", "4",
             "--dump-grid", dump])
    ok = p.returncode == 0 and "conforming grid" in p.stderr
    check("--dump-grid runs and writes the conforming grid", ok, p.stderr)
    if not ok:
        return
    m = meshio.read(dump)
    hexes = m.cells_dict["hexahedron"]
    vols = hex_volumes(m.points, hexes)
    g = json.load(open(rep))["grid"]
    domain = np.prod(g["coarse_dims"]) * g["coarse_size"] ** 3
    check("conforming grid fills the level-0 box", abs(vols.sum() - domain) <= 1e-9 * domain and vols.min() > 0,
          "%r vs %r, min %r" % (vols.sum(), domain, vols.min()))
    levels = np.unique(m.cell_data["level"][0])
    templates = np.unique(m.cell_data["template"][0])
    uniform = np.prod(g["coarse_dims"]) * 27.0 ** levels.max()
    check("adaptive grid mixes levels and templates and is smaller than uniform",
          len(levels) >= 3 and len(templates) >= 3 and len(hexes) < 0.1 * uniform,
          "%s %s, %d vs %d" % (levels, templates, len(hexes), uniform))
    j = judge(dump, None)
    conf = j.get("conformity", {}) if j else {}
    check("the judge finds the grid conforming with no hanging node",
          bool(j) and conf.get("no_hanging_nodes") and conf.get("faces_at_most_2_hexes"), str(conf)[:300])
    p = run([stl, "-o", out, "--dump-grid", os.path.join(tmp, "g.txt")])
    check("--dump-grid with a bad extension exits 2", p.returncode == 2 and "dump-grid" in p.stderr,
          p.stderr)


def main():
    if not os.path.exists(CLI):
        print("FAIL: %s not built (run tools/build)" % CLI)
        return 1
    with tempfile.TemporaryDirectory() as tmp, concurrent.futures.ThreadPoolExecutor(JOBS) as pool:
        # The bad files with no source model first: they are among the longest runs (the
        # non-manifold example017 about 46 s, its margin search matching three times), so they
        # start at once instead of finishing last. The ones with a source model wait for its result, so
        # they come after the public models (the pool runs jobs in submission order).
        rep = {name: pool.submit(repair_one, name, code, tmp, None)
               for name, code in REPAIR.items() if name not in SAME_MODEL}
        pub = {n: pool.submit(mesh_and_judge, os.path.join(PUBLIC, n + ".stl"), tmp, n in GEOMETRY_JUDGED)
               for n in public_names()}
        rep.update({name: pool.submit(repair_one, name, code, tmp, pub.get(SAME_MODEL.get(name)))
                    for name, code in REPAIR.items() if name in SAME_MODEL})
        public = public_models(pub)
        bad_files(tmp, public, rep)
        options_and_usage(tmp)
        adaptive_grid_dump(tmp)
    passed = sum(results)
    failed = len(results) - passed
    print("%d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
