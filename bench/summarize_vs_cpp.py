"""Summarise bench/vs_cpp.sh runs (lines "NAME SAMPLES_PER_S"): medians and ratios."""
import os
import platform
import statistics
import sys

runs: dict[str, list[float]] = {}
for line in sys.stdin:
    key, value = line.split()
    runs.setdefault(key, []).append(float(value))
m = {k: statistics.median(v) for k, v in runs.items()}
print(f"machine: {platform.machine()}, {os.cpu_count()} cores; "
      f"median of {len(runs['py1'])} alternating runs")
print("| configuration | samples/s |")
print("|---|---|")
for key, name in (("cpp1", "C++ baseline, 1 thread"), ("py1", "paintfarm, 1 worker"),
                  ("cpp2", "C++ baseline, 2 threads"), ("py2", "paintfarm, 2 workers")):
    print(f"| {name} | {m[key]:,.0f} |")
print(f"paintfarm / C++ on one core: {m['py1'] / m['cpp1']:.2f}x")
print(f"paintfarm 2 workers / 1 worker: {m['py2'] / m['py1']:.2f}x")
print(f"paintfarm / C++ on two cores: {m['py2'] / m['cpp2']:.2f}x")
