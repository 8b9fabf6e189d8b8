#!/usr/bin/env python3
"""Tables of issue 20's cells from the eval folders bench/s3_cells.sh writes.

usage: python3 bench/s3_cells.py OUT SET [--compact]

For every dataset of SET, signal and guidance: each expansion's two metrics (Avg px and bad-3 %
for disparity, MAE and RMSE m for depth) as mean [interval], and whether S³ is below every
baseline in each. The interval is the eval's 95 % bootstrap interval over frames where a set has
several frames, and the range of the mean over the seeds 0-2 where it has one (marked "seeds").
Guidance `none` is read at matched coverage (`eval --region matched`: every expansion at the
coverage of the one covering least), with each expansion's own coverage beside it.
`--compact`: one row per cell with the best baseline of each metric beside S³ instead.
"""
import csv
import os
import sys

SIGNALS = [("uniform0.15", "15 %"), ("uniform0.02", "2 %"), ("lines32", "`lines:32`")]
EXPANSIONS = ["nearest", "adhoc", "slic", "s3"]
METRICS = {"disparity": ("avg", "bad3", "Avg px", "bad-3 %"), "depth": ("mae", "rmse", "MAE m", "RMSE m")}


def load(path):
    rows = {}
    if not os.path.exists(path):
        return rows
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows[(r["dataset"], r["guidance"], r["expansion"], r["metric"])] = r
    return rows


def cell(r, digits):
    if r is None:
        return None, "–"
    mean = float(r["mean"])
    if int(r["frames"]) > 1 and r["ci_lo"]:
        lo, hi, tag = float(r["ci_lo"]), float(r["ci_hi"]), ""
    else:
        lo, hi, tag = float(r["seed_min"]), float(r["seed_max"]), " seeds"
    return mean, f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}{tag}]"


def main():
    out, set_name = sys.argv[1], sys.argv[2]
    compact = "--compact" in sys.argv[3:]
    tables = {}
    for sig, label in SIGNALS:
        plain = load(os.path.join(out, f"{set_name}-{sig}-all", "summary.csv"))
        matched = load(os.path.join(out, f"{set_name}-{sig}-matched", "summary.csv"))
        datasets = sorted({k[0] for k in plain})
        for ds in datasets:
            kind = "depth" if any(k[0] == ds and k[3] == "mae" for k in plain) else "disparity"
            m1, m2, n1, n2 = METRICS[kind]
            digits = 4 if kind == "depth" else 3
            for guidance in ["none", "output", "gsm"]:
                src = matched if guidance == "none" else plain
                vals, texts = {}, {}
                for e in EXPANSIONS:
                    a, ta = cell(src.get((ds, guidance, e, m1)), digits)
                    b, tb = cell(src.get((ds, guidance, e, m2)), digits if kind == "depth" else 2)
                    if a is None:
                        continue
                    cov = plain.get((ds, guidance, e, "coverage"))
                    extra = f", cov. {float(cov['mean']):.2f}" if guidance == "none" and cov else ""
                    vals[e] = (a, b)
                    texts[e] = f"{ta} / {tb}{extra}"
                if "s3" not in vals or len(vals) < 2:
                    continue
                base = [v for e, v in vals.items() if e != "s3"]
                s = vals["s3"]
                win1 = all(s[0] < b[0] for b in base)
                win2 = all(s[1] < b[1] for b in base)
                verdict = f"{'yes' if win1 else 'no'} / {'yes' if win2 else 'no'}"
                g = "none (matched)" if guidance == "none" else guidance
                if compact:
                    best = []
                    for i in (0, 1):
                        e = min((e for e in vals if e != "s3"), key=lambda e: vals[e][i])
                        best.append(f"{texts[e].split(' / ')[i].split(', cov')[0]} ({e})")
                    mine = texts["s3"].split(", cov")[0].split(" / ")
                    row = [label, g, best[0], mine[0], best[1], mine[1], verdict]
                else:
                    row = [label, g] + [texts.get(e, "–") for e in EXPANSIONS] + [verdict]
                tables.setdefault((ds, n1, n2), []).append(row)
    wins = total = 0
    for (ds, n1, n2), rows in tables.items():
        print(f"\n**{ds}** — {n1} / {n2}: mean [interval]\n")
        if compact:
            print(f"| signal | guidance | best baseline {n1} | s3 {n1} | best baseline {n2} | s3 {n2} | s3 lowest |")
        else:
            print(f"| signal | guidance | nearest | adhoc | slic | s3 | s3 lowest ({n1} / {n2}) |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print("| " + " | ".join(r) + " |")
            total += 2
            wins += r[-1].count("yes")
    print(f"\nS³ lowest in {wins} of {total} metric cells.")


if __name__ == "__main__":
    main()
