#!/usr/bin/env python3
"""Check that two builds of kneerig record the same messages for the same
lockstep run: every message's topic, log time and payload, in order.

Runs `BIN run --config CONFIG --clock lockstep --data-dir DIR` once with
each binary (each in its own temporary folder), then reads both MCAP
recordings and compares them message by message. The file's metadata
records and attachments (git revision, start time, the config text) are
not messages and are not compared. Exit status 0 when every message
matches, 1 with the first differences listed otherwise.

    python3 deploy/compare_recordings.py \\
        --old /work/main/target/debug/kneerig --new target/debug/kneerig \\
        --config configs/sim-dkb.toml

Needs the `mcap` and `zstandard` Python packages (pip install mcap
zstandard). `--mask TOPIC:FIELD` (repeatable) leaves one JSON field out of
the payload comparison, for a field that differs between two runs of the
same binary; `--runs-of-old` checks that first (the old binary twice).
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile

try:
    from mcap.reader import make_reader
except ImportError:
    sys.exit("compare_recordings.py needs the mcap package: pip install mcap zstandard")


def record(binary, config, extra):
    """Run one lockstep run with `binary`; return the recording's path."""
    d = tempfile.mkdtemp(prefix="kneerig-cmp-")
    cmd = [binary, "run", "--config", config, "--clock", "lockstep", "--data-dir", d] + extra
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    files = sorted(glob.glob(os.path.join(d, "**", "*.mcap"), recursive=True))
    if len(files) != 1:
        sys.exit(f"{' '.join(cmd)}: expected one recording in {d}, found {files}")
    return files[0]


def messages(path, masks):
    """(topic, log_time, payload) of every message, in file order."""
    out = []
    with open(path, "rb") as f:
        for _schema, channel, msg in make_reader(f).iter_messages(log_time_order=False):
            data = msg.data
            fields = masks.get(channel.topic)
            if fields:
                obj = json.loads(data)
                for k in fields:
                    obj.pop(k, None)
                data = json.dumps(obj, sort_keys=True).encode()
            out.append((channel.topic, msg.log_time, data))
    return out


def compare(a_path, b_path, masks, label):
    a, b = messages(a_path, masks), messages(b_path, masks)
    diffs = []
    for k, (x, y) in enumerate(zip(a, b)):
        if x != y:
            diffs.append(f"  message {k}: {x[0]} t={x[1]} {x[2][:200]!r}\n"
                         f"           vs {y[0]} t={y[1]} {y[2][:200]!r}")
            if len(diffs) >= 10:
                break
    if len(a) != len(b):
        diffs.append(f"  message counts differ: {len(a)} vs {len(b)}")
    topics = {}
    for t, _, _ in a:
        topics[t] = topics.get(t, 0) + 1
    if diffs:
        print(f"{label}: DIFFERENT ({a_path} vs {b_path})")
        print("\n".join(diffs))
        return False
    print(f"{label}: same {len(a)} messages (topic, log time, payload) on {len(topics)} channels: "
          + ", ".join(f"{t} {n}" for t, n in sorted(topics.items())))
    return True


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old", required=True, help="the base build's kneerig binary")
    ap.add_argument("--new", required=True, help="this branch's kneerig binary")
    ap.add_argument("--config", default="configs/sim-dkb.toml")
    ap.add_argument("--mask", action="append", default=[], metavar="TOPIC:FIELD")
    ap.add_argument("--runs-of-old", action="store_true",
                    help="first compare two runs of the old binary (is the run deterministic?)")
    ap.add_argument("extra", nargs="*", help="more arguments for `kneerig run` (after --)")
    args = ap.parse_args()
    masks = {}
    for m in args.mask:
        topic, _, field = m.rpartition(":")
        masks.setdefault(topic, []).append(field)
    old = record(args.old, args.config, args.extra)
    ok = True
    if args.runs_of_old:
        ok &= compare(old, record(args.old, args.config, args.extra), masks, "old vs old")
    new = record(args.new, args.config, args.extra)
    ok &= compare(old, new, masks, "old vs new")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
