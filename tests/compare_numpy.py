#!/usr/bin/env python3
"""Independent check of `kneerig compare`'s tables from tidy CSV exports.

usage: compare_numpy.py TABLES.json e=EXP.csv... m=MODEL.csv...

Re-implements the alignment and metrics of docs/tidy-csv.md and
src/compare/align.rs with numpy, from the CSV alone, and compares every
numeric cell of the four tables with tables.json to 1e-9 relative.
"""
import csv
import json
import sys
from collections import defaultdict

import numpy as np

TF_KIN = ["tf_flexion_deg", "tf_varus_deg", "tf_internal_deg", "tf_ml_mm", "tf_ap_mm", "tf_si_mm"]
PF_KIN = ["pf_flexion_deg", "pf_varus_deg", "pf_internal_deg", "pf_ml_mm", "pf_ap_mm", "pf_si_mm"]
LOWEST = ["lowest_medial_ml_mm", "lowest_medial_ap_mm", "lowest_medial_si_mm",
          "lowest_lateral_ml_mm", "lowest_lateral_ap_mm", "lowest_lateral_si_mm"]
PF_FORCE = ["pf_force_ml_n", "pf_force_ap_n", "pf_force_si_n"]


def read(path):
    """(protocol, condition) -> list of samples (cycle, time, flexion, {channel: value})."""
    runs = defaultdict(dict)
    with open(path) as f:
        rows = csv.DictReader(line for line in f if not line.startswith("#"))
        for r in rows:
            key = (r["protocol"], r["condition"])
            sk = (int(r["cycle"]), float(r["time_s"]))
            s = runs[key].setdefault(sk, {"flex": float(r["flexion_deg"]), "v": {}})
            s["v"][r["channel"]] = float(r["value"])
    out = {}
    for key, samples in runs.items():
        order = sorted(samples)
        present = [c for c, v in samples[order[-1]]["v"].items() if np.isfinite(v)]
        keep = [(k, samples[k]) for k in order
                if np.isfinite(samples[k]["flex"]) and all(c in samples[k]["v"] and np.isfinite(samples[k]["v"][c]) for c in present)]
        out[key] = keep
    return out


def cycles(samples):
    by = defaultdict(list)
    for (cyc, t), s in samples:
        by[cyc].append((t, s))
    return [by[c] for c in sorted(by)]


def peaks(samples, channels):
    per_cycle = []
    for cyc in cycles(samples):
        t = np.array([x[0] for x in cyc])
        quad = np.array([x[1]["v"]["quad_force_n"] for x in cyc])
        k = int(np.argmax(quad))
        half = 0.01 * (t[-1] - t[0])
        w = np.abs(t - t[k]) <= half
        per_cycle.append([np.mean(np.array([x[1]["v"][c] for x in cyc])[w]) for c in channels])
    a = np.array(per_cycle)
    return a.mean(axis=0), a.std(axis=0, ddof=1), len(per_cycle)


def curves(samples, channels):
    """branch -> bin -> mean over cycles, for channels."""
    acc = [defaultdict(list), defaultdict(list)]
    cs = cycles(samples)
    for cyc in cs:
        flex = np.array([x[1]["flex"] for x in cyc])
        top = int(np.argmax(flex))
        bins = np.floor(flex + 0.5).astype(int)
        vals = np.array([[x[1]["v"][c] for c in channels] for x in cyc])
        for b in range(2):
            idx = np.arange(len(cyc))
            sel = idx <= top if b == 0 else idx > top
            for bin_ in sorted(set(bins[sel])):
                m = sel & (bins == bin_)
                acc[b][bin_].append(vals[m].mean(axis=0))
    out = [{}, {}]
    for b in range(2):
        for bin_, per in acc[b].items():
            if len(per) == len(cs):
                out[b][bin_] = np.array(per).mean(axis=0)
    return out


def metrics(e, m):
    e, m = np.asarray(e, float), np.asarray(m, float)
    d = m - e
    rmse = np.sqrt(np.mean(d * d))
    me = np.mean(d)
    std = np.std(d)  # population
    norm = e.max() - e.min()
    return rmse, 100 * rmse / norm, me, std, norm


def close(a, b):
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b)) + 1e-300


def main():
    tables = {t["id"]: t for t in json.load(open(sys.argv[1]))["tables"]}
    sides = {"e": {}, "m": {}}
    for a in sys.argv[2:]:
        side, path = a.split("=", 1)
        sides[side].update(read(path))
    checked = 0

    def check(row, name, value):
        nonlocal checked
        t_row = row
        if not close(t_row, value):
            raise SystemExit(f"{name}: kneerig {t_row!r} vs numpy {value!r}")
        checked += 1

    # Table 1.
    t1 = tables["table1"]
    cols = t1["columns"]
    iso = sorted([k for k in sides["e"] if k[0] == "isolated"], key=lambda k: float(k[1]))
    pe = {k: peaks(sides["e"][k], PF_FORCE) for k in iso}
    pm = {k: peaks(sides["m"][k], PF_FORCE) for k in iso}
    rows = iter(t1["rows"])
    for a, ch in enumerate(PF_FORCE):
        e_means = [pe[k][0][a] for k in iso]
        m_means = [pm[k][0][a] for k in iso]
        allm = metrics(e_means, m_means)
        for k in iso:
            r = next(rows)
            assert r[0] == k[1], (r, k)
            d = pm[k][0][a] - pe[k][0][a]
            want = {"experiment mean": pe[k][0][a], "experiment SD": pe[k][1][a],
                    "model mean": pm[k][0][a], "model SD": pm[k][1][a],
                    "RMSE": abs(d), "nRMSE (%)": 100 * abs(d) / allm[4], "ME": d, "STD": 0.0,
                    "normaliser": allm[4]}
            for c, v in want.items():
                check(r[cols.index(c)], f"table1 {k[1]} {ch} {c}", v)
        r = next(rows)
        assert r[0] == "all"
        for c, v in zip(["RMSE", "nRMSE (%)", "ME", "STD", "normaliser"], allm):
            check(r[cols.index(c)], f"table1 all {ch} {c}", v)

    # Tables 2-4.
    for tid, chans in [("table2", TF_KIN + PF_KIN), ("table3", LOWEST), ("table4", PF_FORCE)]:
        t = tables[tid]
        cols = t["columns"]
        rows = iter(t["rows"])
        for k in sorted([k for k in sides["e"] if k[0] == "dkb"], key=lambda k: ["baja", "neutral", "alta"].index(k[1])):
            ce, cm = curves(sides["e"][k], chans), curves(sides["m"][k], chans)
            for a, ch in enumerate(chans):
                e, m = [], []
                for b in range(2):
                    for bin_ in sorted(set(ce[b]) & set(cm[b])):
                        e.append(ce[b][bin_][a])
                        m.append(cm[b][bin_][a])
                r = next(rows)
                assert r[0] == k[1], (r, k)
                check(r[cols.index("bins")], f"{tid} {ch} bins", float(len(e)))
                for c, v in zip(["RMSE", "nRMSE (%)", "ME", "STD", "normaliser"], metrics(e, m)):
                    check(r[cols.index(c)], f"{tid} {k[1]} {ch} {c}", v)
    print(f"{checked} cells agree to 1e-9 relative")


main()
