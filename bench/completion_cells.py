#!/usr/bin/env python3
"""Tables of the depth-completion baselines beside the paper's methods from `superdense eval`
folders (summary.csv): per dataset, one row per guidance with each expansion's primary metric
and its interval (the 95 % bootstrap over frames where a dataset has several, else the range
over seeds), and under guidance none its coverage. Usage: completion_cells.py DIR [DIR ...]"""
import csv
import sys
from collections import defaultdict

ORDER = ["nearest", "adhoc", "slic", "s3", "ipbasic", "fbs"]
PRIMARY = {"avg": "Avg px", "mae": "MAE mm"}


def main():
    for d in sys.argv[1:]:
        rows = list(csv.DictReader(open(f"{d}/summary.csv")))
        by = defaultdict(dict)
        for r in rows:
            by[(r["dataset"], r["region"], r["guidance"])][(r["expansion"], r["metric"])] = r
        datasets = sorted({k[0] for k in by})
        for ds in datasets:
            keys = sorted({k for k in by if k[0] == ds}, key=lambda k: ["none", "output", "gsm", "gdc"].index(k[2]) if k[2] in ["none", "output", "gsm", "gdc"] else 9)
            metric = "avg" if any(m == "avg" for (_, m) in by[keys[0]]) else "mae"
            second = "bad3" if metric == "avg" else "rmse"
            print(f"\n**{ds}** ({d.split('/')[-1]}) — {PRIMARY[metric]} / {'bad-3 %' if metric == 'avg' else 'RMSE mm'}: mean [interval]\n")
            print("| guidance | region | " + " | ".join(ORDER) + " | lowest |")
            print("|---|---|" + "---|" * len(ORDER) + "---|")
            for k in keys:
                if k[2] == "base":
                    continue
                cells, vals = [], {}
                for e in ORDER:
                    a, b, c = by[k].get((e, metric)), by[k].get((e, second)), by[k].get((e, "coverage"))
                    if not a:
                        cells.append("–")
                        continue
                    lo, hi = (a["ci_lo"], a["ci_hi"]) if a["ci_lo"] else (a["seed_min"], a["seed_max"])
                    v = float(a["mean"])
                    vals[e] = v
                    cell = f"{v:.3f} [{float(lo):.3f}, {float(hi):.3f}] / {float(b['mean']):.2f}"
                    if k[2] == "none" and c:
                        cell += f" (cov. {float(c['mean']):.2f})"
                    cells.append(cell)
                best = min(vals, key=vals.get) if vals else "–"
                print(f"| {k[2]} | {k[1]} | " + " | ".join(cells) + f" | {best} |")


if __name__ == "__main__":
    main()
