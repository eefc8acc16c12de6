#!/usr/bin/python3
"""A real finite-element solver accepts hexmesh's meshes: CalculiX (Debian calculix-ccx,
installed by tools/bootstrap) solves a linear-elastic static problem on the .inp export of a
public CAD model: steel, the nodes of one flat face fixed (the bounding-box plane holding
the most nodes), gravity along -z.

Checks: ccx exits 0, its output has no "nonpositive jacobian" (nor any *ERROR), and the
printed displacements are finite, not all zero, and below 1e-3 of the diagonal (a solid
held on a face; a mechanism or a floating piece moves by far more). A control run flips one element (mirrors
its node order, so its Jacobian is negative) and must be refused by ccx with that message,
so the check is known to catch a bad element.

usage: /usr/bin/python3 calculix_test.py [MODEL=fandisk] [--stage S] [hexmesh options...]
(default options: --max-level 2, which keeps the solve to seconds)
Exit status: 0 pass, 1 fail, 77 ccx is not installed (skip)."""
import math
import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHARED = os.environ.get("HEXMESH_SHARED_DIR", os.path.join(os.path.dirname(ROOT), "shared"))
CLI = os.path.join(ROOT, "build", "native", "hexmesh")
ANALYSIS = """*MATERIAL, NAME=STEEL
*ELASTIC
210000., 0.3
*DENSITY
7.85e-9
*SOLID SECTION, ELSET=ALL, MATERIAL=STEEL
*BOUNDARY
FIXED, 1, 3
*STEP
*STATIC
*DLOAD
ALL, GRAV, 9810., 0., 0., -1.
*NODE PRINT, NSET=NODES
U
*END STEP
"""


def read_inp(path):
    """(lines, {node: (x, y, z)}, index of the first element line, element count)."""
    lines = open(path).read().splitlines()
    nodes, first_elem, count, section = {}, None, 0, None
    for i, line in enumerate(lines):
        if line.startswith("*"):
            section = line.split(",")[0].strip().upper()
            continue
        if section == "*NODE":
            f = line.split(",")
            nodes[int(f[0])] = tuple(float(x) for x in f[1:4])
        elif section == "*ELEMENT":
            first_elem = i if first_elem is None else first_elem
            count += 1
    return lines, nodes, first_elem, count


def fixed_face(nodes):
    """The nodes of the flattest extreme face: of the six bounding-box planes, the one with
    the most nodes within 1e-6 of the diagonal of it (a fitted mesh has its nodes on the
    part's flat faces; the lowest z alone can be an edge or a point, and a solid held there
    turns about it). Returns (node ids, diagonal)."""
    lo = [min(p[k] for p in nodes.values()) for k in range(3)]
    hi = [max(p[k] for p in nodes.values()) for k in range(3)]
    diag = math.dist(lo, hi)
    tol = 1e-6 * diag
    best = []
    for k in range(3):
        for plane in (lo[k], hi[k]):
            on = [n for n, p in nodes.items() if abs(p[k] - plane) <= tol]
            if len(on) > len(best):
                best = on
    return sorted(best), diag


def deck(lines, nodes):
    """The mesh plus the analysis: the nodes of fixed_face held."""
    fixed, _ = fixed_face(nodes)
    out = list(lines) + ["*NSET, NSET=NODES, GENERATE", f"1, {max(nodes)}, 1", "*NSET, NSET=FIXED"]
    out += [", ".join(str(n) for n in fixed[i:i + 16]) for i in range(0, len(fixed), 16)]
    return "\n".join(out) + "\n" + ANALYSIS, len(fixed)


def run_ccx(workdir, text):
    """Runs ccx on text; (exit code, stdout+stderr, max |u| or None)."""
    with open(os.path.join(workdir, "job.inp"), "w") as f:
        f.write(text)
    r = subprocess.run(["ccx", "-i", "job"], cwd=workdir, capture_output=True, text=True,
                       timeout=900, env={**os.environ, "OMP_NUM_THREADS": "1"})
    log = r.stdout + r.stderr
    dat = os.path.join(workdir, "job.dat")
    umax = None
    if os.path.exists(dat):
        vals = []
        for line in open(dat):
            f = line.split()
            if len(f) == 4 and f[0].isdigit():
                vals.append(math.sqrt(sum(float(x) ** 2 for x in f[1:])))
        umax = max(vals) if vals else None
    return r.returncode, log, umax


def main():
    args = sys.argv[1:]
    stage = "final"
    if "--stage" in args:
        i = args.index("--stage")
        stage = args[i + 1]
        del args[i:i + 2]
    model = args[0] if args else "fandisk"
    options = args[1:] or ["--max-level", "2"]
    if not shutil.which("ccx"):
        print("SKIP: ccx (calculix-ccx) is not installed; run tools/bootstrap")
        return 77
    with tempfile.TemporaryDirectory() as tmp:
        inp = os.path.join(tmp, "mesh.inp")
        stl = os.path.join(SHARED, "corpus", "public", model + ".stl")
        subprocess.run([CLI, stl, "-o", inp, "--stage", stage, "--quiet", *options], check=True)
        lines, nodes, first_elem, count = read_inp(inp)
        text, nfixed = deck(lines, nodes)
        code, log, umax = run_ccx(tmp, text)
        bad = "nonpositive jacobian" in log.lower() or "*error" in log.lower()
        # A solid held on a face deflects under its own weight by far less than its size; a
        # mechanism (held on a line) or a piece held nowhere moves by far more, or not at all.
        diag = fixed_face(nodes)[1]
        ok = (code == 0 and not bad and umax is not None and math.isfinite(umax) and 0 < umax < 1e-3 * diag)
        print(f"{model} ({stage} stage as written by the CLI): {count} C3D8, {len(nodes)} nodes, "
              f"{nfixed} fixed; ccx exit {code}, max |u| = {umax}: {'ok' if ok else 'FAILED'}")
        if not ok:
            print(log[-2000:])
        # Control: mirror the first element (swap its bottom and top faces) -> inverted.
        f = lines[first_elem].split(",")
        lines[first_elem] = ",".join([f[0]] + f[5:9] + f[1:5])
        ctrl_code, ctrl_log, _ = run_ccx(tmp, deck(lines, nodes)[0])
        caught = "nonpositive jacobian" in ctrl_log.lower()
        print(f"control with one inverted element: {'refused as expected' if caught else 'NOT refused'}")
    return 0 if ok and caught else 1


if __name__ == "__main__":
    sys.exit(main())
