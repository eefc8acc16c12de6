#!/usr/bin/python3
"""Benchmark: the native pipeline on every public model, one table row per model
(triangles, grid level, hexes, seconds per stage, total wall time)."""
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.environ.get("HEXMESH_SHARED_DIR", os.path.join(os.path.dirname(ROOT), "shared"))
CLI = os.path.join(ROOT, "build", "native", "hexmesh")
PUBLIC = os.path.join(SHARED, "corpus", "public")


def main():
    models = sorted(f for f in os.listdir(PUBLIC) if f.endswith(".stl"))
    stages = ["read", "features", "grid", "core"]
    print("| model | triangles | level | hexes | " + " | ".join(s + " s" for s in stages) + " | wall s |")
    print("|---" * (len(stages) + 5) + "|")
    with tempfile.TemporaryDirectory() as tmp:
        for m in models:
            rep = os.path.join(tmp, "r.json")
            t0 = time.time()
            p = subprocess.run([CLI, os.path.join(PUBLIC, m), "-o", os.path.join(tmp, "o.vtk"),
                                "--report", rep, "--quiet"] + sys.argv[1:], capture_output=True, text=True)
            wall = time.time() - t0
            if p.returncode != 0:
                print("| %s | error: %s |" % (m, p.stderr.strip()))
                continue
            r = json.load(open(rep))
            sec = {s["name"]: s["seconds"] for s in r["stages"]}
            print("| %s | %d | %d | %d | %s | %.2f |" % (
                m[:-4], r["input"]["triangles"], r["grid"]["level"], r["mesh"]["hexes"],
                " | ".join("%.3f" % sec.get(s, 0) for s in stages), wall))


if __name__ == "__main__":
    main()
