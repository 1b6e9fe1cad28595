#!/usr/bin/env python3
"""Compare `kneerig bench loop` with cyclictest (Debian's rt-tests) on this PC.

Runs both alternately, same period, priority and CPU, for several rounds, and
prints each round's wake-up latency percentiles and the pooled ones (all
samples of all rounds together). Alternating rounds spread slow spells of the
machine (VM steal, SMIs, thermal) over both tools; the pooled p99 is the
figure to compare.

    python3 deploy/latency_compare.py --rounds 10 --seconds 10 --priority 80 --cpu 1

Needs `cyclictest` on PATH (apt-get install rt-tests) and the right to use
SCHED_FIFO (root, or LimitRTPRIO as in deploy/kneerig.service).
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile


def pct(sorted_us, q):
    if not sorted_us:
        return 0.0
    i = min(len(sorted_us), max(1, int(-(-q * len(sorted_us) // 1)))) - 1
    return sorted_us[i]


def summary(samples):
    s = sorted(samples)
    late = {f"over_{t}us": sum(1 for x in s if x > t) / len(s) if s else 0.0 for t in (100, 1000)}
    return {
        "n": len(s),
        **late,
        "p50_us": pct(s, 0.5),
        "p99_us": pct(s, 0.99),
        "p999_us": pct(s, 0.999),
        "max_us": s[-1] if s else 0.0,
    }


def run_cyclictest(args):
    loops = int(args.seconds * 1e6 / args.period_us)
    cmd = ["cyclictest", "-t1", "-p", str(args.priority), "-i", str(args.period_us),
           "-l", str(loops), "-m", "-q", "-h", str(args.hist_us)]
    if args.cpu is not None:
        cmd += ["-a", str(args.cpu)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    samples, overflow_max = [], None
    for line in out.splitlines():
        if line.startswith("# Max Latencies:"):
            overflow_max = float(line.split(":")[1].split()[0])
        if line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) >= 2 and parts[0].isdigit():
            samples += [float(parts[0])] * int(parts[1])
    # Samples past the histogram's end count at the run's maximum, so they
    # weigh in the percentiles instead of vanishing.
    missing = loops - len(samples)
    if missing > 0:
        samples += [overflow_max or float(args.hist_us)] * missing
    return samples


def run_kneerig(args, trace):
    cmd = [args.kneerig, "bench", "loop", "--seconds", str(args.seconds), "--period-us", str(args.period_us),
           "--priority", str(args.priority), "--skip-dkb", "--json", "--trace", trace]
    if args.cpu is not None:
        cmd += ["--cpu", str(args.cpu)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    overruns = json.loads(out)["overruns"]
    with open(trace) as f:
        samples = [int(r["latency_ns"]) / 1000.0 for r in csv.DictReader(f)]
    return samples, overruns


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--period-us", type=int, default=1000)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--cpu", type=int, default=None)
    ap.add_argument("--hist-us", type=int, default=20000)
    ap.add_argument("--kneerig", default="target/release/kneerig")
    args = ap.parse_args()
    pooled = {"cyclictest": [], "kneerig": []}
    overruns = 0
    with tempfile.TemporaryDirectory() as tmp:
        trace = os.path.join(tmp, "trace.csv")
        for r in range(args.rounds):
            c = run_cyclictest(args)
            k, o = run_kneerig(args, trace)
            overruns += o
            pooled["cyclictest"] += c
            pooled["kneerig"] += k
            print(f"round {r + 1}: cyclictest {summary(c)}  kneerig {summary(k)} overruns {o}", file=sys.stderr)
    result = {name: summary(s) for name, s in pooled.items()}
    result["kneerig"]["overruns"] = overruns
    c99, k99 = result["cyclictest"]["p99_us"], result["kneerig"]["p99_us"]
    result["p99_ratio"] = k99 / c99 if c99 else None
    print(json.dumps(result))


if __name__ == "__main__":
    main()
