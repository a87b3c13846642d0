import subprocess, sys, statistics, re, collections
preset, threads, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3]); bins = sys.argv[4:]
cpus = "0" if threads == "1" else "0,1"
res = {b: collections.defaultdict(list) for b in bins}
for r in range(rounds):
    for b in bins:
        out = subprocess.run(["taskset","-c",cpus,b,preset,"10","--threads",threads],capture_output=True,text=True).stdout
        for line in out.splitlines():
            m = re.match(r"\| ([^|]+?) \| ([0-9.]+) \|", line)
            if m: res[b][m.group(1)].append(float(m.group(2)))
keys = [k for k in res[bins[0]] if k.startswith(("conv","maxpool","fc6","sum"))]
print("| layer | " + " | ".join(bins) + " |")
for k in keys:
    print(f"| {k} | " + " | ".join(f"{statistics.median(res[b][k]):.2f}" for b in bins) + " |")
