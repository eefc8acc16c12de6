#!/usr/bin/python3
"""Benchmark: the native pipeline on every public model, one table row per model
(triangles, grid level, final hexes, seconds per stage, total wall time and hexes per
second end to end; for the matching also its seconds (report matching.seconds: the one
that made the matched mesh, inside the core stage's margin search by default) and those of
every margin tried, the core's boundary nodes, microseconds per boundary node and the share
of the stages' total that all the matchings took). Extra arguments go to the CLI."""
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
          " | matching s | all margins' matching s | boundary nodes | matching us/node |"
          " matching share | wall s | hexes/s |")
    print("|---" * (len(stages) + 11) + "|")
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
            # The matching that made the matched mesh: with the margin search it ran inside
            # the core stage (whose seconds include every margin's matching) and the matched
            # stage only takes its result, so its own seconds are about 0; the report's
            # matching.seconds is that one matching's time wherever it ran.
            match = r.get("matching", {})
            nodes = match.get("boundary_nodes", 0)
            msec = match.get("seconds", sec.get("matched", 0))
            tries = sum(t.get("match_seconds", 0) for t in r.get("core", {}).get("margins_tried", []))
            per_node = 1e6 * msec / nodes if nodes else 0
            share = max(msec, tries) / max(sum(sec.values()), 1e-12)
            print("| %s | %d | %d | %d | %s | %.3f | %.3f | %d | %.1f | %.0f%% | %.2f | %.0f |" % (
                m[:-4], r["input"]["triangles"], r["grid"]["level"], r["mesh"]["hexes"],
                " | ".join("%.3f" % sec.get(s, 0) for s in stages), msec, tries, nodes, per_node,
                100 * share, wall, r["mesh"]["hexes"] / wall))


if __name__ == "__main__":
    main()
