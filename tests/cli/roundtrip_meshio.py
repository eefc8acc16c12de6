#!/usr/bin/python3
"""Read hexmesh output files back with meshio and compare them with an expected summary.

usage: /usr/bin/python3 roundtrip_meshio.py PATH [PATH ...]

Each PATH is a mesh file (.vtk .vtu .mesh .msh .inp) or a directory, whose mesh files are
all checked. The expected summary of FILE is FILE.json if present, else expected.json in
FILE's directory: {"nodes", "hexes", "coord_sum", "coord_abs_sum", "conn_checksum",
"level_sum"} and optionally "origin_sum", "sj_sum".

conn_checksum = sum over hexes of sum_{i<8} (i+1) * node_i (0-based nodes; order-sensitive).
Per-cell fields are compared where the format carries them: level/origin/scaled_jacobian
(vtk, vtu, gmsh), level as the Medit hex reference, level as the Abaqus LEVEL<n> element sets.
A field whose sum the summary gives and the format carries must come back: a file without it
is a mismatch (exit 1), not a skip.

Exit status: 0 all files match, 1 a mismatch, 2 unreadable input or bad usage,
77 meshio is not importable (the C++ test skips on it, or fails when CI is set).
"""
import json
import math
import os
import sys

EXTENSIONS = (".vtk", ".vtu", ".mesh", ".msh", ".inp")
# The per-cell fields (as summary keys) each format has room for.
CARRIED = {".vtk": ("level_sum", "origin_sum", "sj_sum"), ".vtu": ("level_sum", "origin_sum", "sj_sum"),
           ".msh": ("level_sum", "origin_sum", "sj_sum"), ".mesh": ("level_sum",), ".inp": ("level_sum",)}


def collect(paths):
    files = []
    for p in paths:
        if os.path.isdir(p):
            files += sorted(os.path.join(p, f) for f in os.listdir(p) if f.lower().endswith(EXTENSIONS))
        else:
            files.append(p)
    return files


def expected_for(path):
    for cand in (path + ".json", os.path.join(os.path.dirname(path) or ".", "expected.json")):
        if os.path.exists(cand):
            with open(cand) as f:
                return json.load(f)
    raise FileNotFoundError("no expected summary (%s.json or expected.json) for %s" % (path, path))


def cell_field(mesh, name, hex_blocks):
    """Concatenated per-hex values of cell field `name`, or None if the file lacks it."""
    if name not in mesh.cell_data:
        return None
    import numpy as np
    return np.concatenate([np.asarray(mesh.cell_data[name][b]).ravel() for b in hex_blocks])


def abaqus_level_sum(mesh, nhex):
    total, seen = 0, 0
    for key, blocks in mesh.cell_sets.items():
        if not key.upper().startswith("LEVEL"):
            continue
        n = sum(len(b) for b in blocks if b is not None)
        total += int(key[5:]) * n
        seen += n
    return total if seen == nhex else None


def summarize(path):
    import meshio
    import numpy as np
    mesh = meshio.read(path)
    hex_blocks = [i for i, c in enumerate(mesh.cells) if c.type == "hexahedron"]
    hexes = (np.concatenate([mesh.cells[i].data for i in hex_blocks]).astype(np.int64)
             if hex_blocks else np.zeros((0, 8), np.int64))
    pts = np.asarray(mesh.points, dtype=np.float64)
    got = {"nodes": len(pts), "hexes": len(hexes), "coord_sum": float(pts.sum()),
           "coord_abs_sum": float(np.abs(pts).sum()),
           "conn_checksum": int((hexes * np.arange(1, 9, dtype=np.int64)).sum())}
    low = path.lower()
    if low.endswith(".mesh"):
        ref = cell_field(mesh, "medit:ref", hex_blocks)
        got["level_sum"] = None if ref is None else int(ref.sum())
    elif low.endswith(".inp"):
        got["level_sum"] = abaqus_level_sum(mesh, len(hexes))
    else:
        for key, name in (("level_sum", "level"), ("origin_sum", "origin"), ("sj_sum", "scaled_jacobian")):
            v = cell_field(mesh, name, hex_blocks)
            if v is not None:
                got[key] = float(v.astype(np.float64).sum()) if key == "sj_sum" else int(round(v.sum()))
    return got


def compare(got, exp, path):
    errors = []
    for key in CARRIED.get(os.path.splitext(path.lower())[1], ()):
        if key in exp and got.get(key) is None:
            errors.append("%s: the per-cell field did not come back (missing from the file)" % key)
    for key in ("nodes", "hexes", "conn_checksum"):
        if got[key] != exp[key]:
            errors.append("%s: got %r, expected %r" % (key, got[key], exp[key]))
    for key in ("coord_sum", "coord_abs_sum"):
        if not math.isclose(got[key], exp[key], rel_tol=1e-12, abs_tol=1e-12 * exp["coord_abs_sum"]):
            errors.append("%s: got %.17g, expected %.17g" % (key, got[key], exp[key]))
    for key in ("level_sum", "origin_sum"):
        if got.get(key) is not None and key in exp and got[key] != exp[key]:
            errors.append("%s: got %r, expected %r" % (key, got[key], exp[key]))
    if got.get("sj_sum") is not None and "sj_sum" in exp and not math.isclose(got["sj_sum"], exp["sj_sum"],
                                                                 rel_tol=1e-6, abs_tol=1e-6):
        errors.append("sj_sum: got %r, expected %r" % (got["sj_sum"], exp["sj_sum"]))
    return errors


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import meshio  # noqa: F401
    except ImportError as e:
        print("SKIP: meshio is not importable (%s)" % e)
        return 77
    files = collect(argv[1:])
    if not files:
        print("no mesh files in %s" % " ".join(argv[1:]), file=sys.stderr)
        return 2
    status = 0
    for path in files:
        try:
            got, exp = summarize(path), expected_for(path)
        except Exception as e:  # report which file and why, keep going
            print("FAIL %s: cannot read: %s: %s" % (path, type(e).__name__, e))
            status = max(status, 2)
            continue
        errors = compare(got, exp, path)
        fields = [k for k in ("level_sum", "origin_sum", "sj_sum") if got.get(k) is not None]
        if errors:
            print("FAIL %s: %s" % (path, "; ".join(errors)))
            status = max(status, 1)
        else:
            print("OK   %s: %d nodes, %d hexes, fields checked: %s"
                  % (path, got["nodes"], got["hexes"], ", ".join(fields) or "none"))
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv))
