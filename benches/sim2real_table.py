"""MSF table of the sim-to-real runs: mean, standard error over the 40 starts, and the paired
difference against the same policy's clean condition (same starts)."""
import math, sys
DIR = sys.argv[1] if len(sys.argv) > 1 else "runs/s2r"
runs = ["meta-clean", "meta-dr", "meta-dr-tex"]
conds = ["clean", "h264", "unseen"]
def starts(run, cond):
    for line in open(f"{DIR}/msf-{run}-{cond}.txt"):
        if line.startswith(f"| {DIR}/{run} "):
            return [float(x) for x in line.split("|")[5].split()]
def se(v):
    m = sum(v) / len(v)
    return math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1) / len(v))
print("| meta policy (6,000 steps) | " + " | ".join(conds) + " |")
print("|---|" + "---:|" * len(conds))
for r in runs:
    base = starts(r, "clean")
    cells = []
    for c in conds:
        v = starts(r, c)
        m = sum(v) / len(v)
        cell = f"{m:.1f} (SE {se(v):.1f})"
        if c != "clean":
            d = [a - b for a, b in zip(v, base)]
            cell += f", {sum(d)/len(d):+.1f} (SE {se(d):.1f})"
        cells.append(cell)
    print(f"| {r} | " + " | ".join(cells) + " |")
