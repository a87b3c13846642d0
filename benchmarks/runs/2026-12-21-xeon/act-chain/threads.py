import subprocess, sys, statistics, re, collections
# alternated per-layer medians of one binary at thread counts
preset, rounds, b = sys.argv[1], int(sys.argv[2]), sys.argv[3]
res = {t: collections.defaultdict(list) for t in ("1","2")}
for r in range(rounds):
    for t in res:
        out = subprocess.run(["taskset","-c","0" if t=="1" else "0,1",b,preset,"10","--threads",t],capture_output=True,text=True).stdout
        for line in out.splitlines():
            m = re.match(r"\| ([^|]+?) \| ([0-9.]+) \|", line)
            if m: res[t][m.group(1)].append(float(m.group(2)))
print("| layer | 1 thread | 2 threads | speed-up |")
for k in res["1"]:
    a, c = statistics.median(res["1"][k]), statistics.median(res["2"][k])
    print(f"| {k} | {a:.3f} | {c:.3f} | {a/max(c,1e-9):.2f} |")
