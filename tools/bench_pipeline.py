#!/usr/bin/python3
"""Benchmark: the native pipeline on every public model, one table row per model
(triangles, grid level, final hexes, seconds per stage, total wall time and hexes per
second end to end; for the matched stage also the core's boundary nodes, its microseconds
per boundary node and its share of the stages' total). Extra arguments go to the CLI."""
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
    stages = ["read", "features", "grid", "core", "matched", "final"]
    print("| model | triangles | level | hexes | " + " | ".join(s + " s" for s in stages) +
          " | boundary nodes | matched us/node | matched share | wall s | hexes/s |")
    print("|---" * (len(stages) + 9) + "|")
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
            nodes = r.get("matching", {}).get("boundary_nodes", 0)
            per_node = 1e6 * sec.get("matched", 0) / nodes if nodes else 0
            share = sec.get("matched", 0) / max(sum(sec.values()), 1e-12)
            print("| %s | %d | %d | %d | %s | %d | %.1f | %.0f%% | %.2f | %.0f |" % (
                m[:-4], r["input"]["triangles"], r["grid"]["level"], r["mesh"]["hexes"],
                " | ".join("%.3f" % sec.get(s, 0) for s in stages), nodes, per_node, 100 * share, wall,
                r["mesh"]["hexes"] / wall))


if __name__ == "__main__":
    main()
