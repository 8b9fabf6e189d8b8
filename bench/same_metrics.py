"""Checks that two `superdense compare` outputs hold the same numbers: every run's metrics,
expanded-signal statistics, % improved, guidance statistics (times excluded) and the base's
metrics, matched by (expansion, guidance). Used to show that a refactor changed no result:

    superdense compare --out BEFORE ...   # old binary
    superdense compare --out AFTER ...    # new binary
    python3 bench/same_metrics.py BEFORE/metrics.json AFTER/metrics.json

Exit 0 when equal (floats within 1e-9 relative), 1 with the differences listed otherwise.
"""
import json
import math
import sys

# Wall-clock fields: they differ between any two runs.
TIMES = {"timings_ms", "time_ms", "graph_ms", "solve_ms"}
# What built the result (version, git commit, model hash): it differs between the two builds
# by construction.
BUILD = {"superdense"}


def numbers(v, path=""):
    """(path, value) of every number, string and null under v, timing fields skipped."""
    if isinstance(v, dict):
        for k in sorted(v):
            if k in TIMES or (path == "" and k in BUILD):
                continue
            yield from numbers(v[k], f"{path}.{k}")
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from numbers(x, f"{path}[{i}]")
    else:
        yield path, v


def runs(report):
    out = {}
    for r in report["runs"]:
        key = (r["expansion"], r["guidance"])
        rec = {k: r.get(k) for k in ("metrics", "expanded", "improved_vs_base")}
        # Guidance statistics (GSM's kept density, GDC's graph), wherever the version put them.
        rec["stereo_raw_density"] = r.get("stereo_raw_density")
        gdc = r.get("gdc")
        if gdc is not None:
            gdc = {k: v for k, v in gdc.items() if k != "k"}
        rec["gdc"] = gdc
        out[key] = rec
    return out


def same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is b
        if math.isnan(a) and math.isnan(b):
            return True
        return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))
    return a == b


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a, b = (json.load(open(p)) for p in sys.argv[1:])
    diffs = []
    ra, rb = runs(a), runs(b)
    if set(ra) != set(rb):
        diffs.append(f"runs differ: only before {sorted(set(ra) - set(rb))}, "
                     f"only after {sorted(set(rb) - set(ra))}")
    base_a = (a.get("base") or {}).get("metrics")
    base_b = (b.get("base") or {}).get("metrics")
    pairs = [("base", base_a, base_b)]
    pairs += [(f"{k[0]} × {k[1]}", ra[k], rb[k]) for k in sorted(set(ra) & set(rb))]
    checked = 0
    for name, x, y in pairs:
        nx, ny = dict(numbers(x)), dict(numbers(y))
        for p in sorted(set(nx) | set(ny)):
            checked += 1
            if not same(nx.get(p), ny.get(p)):
                diffs.append(f"{name}{p}: {nx.get(p)} → {ny.get(p)}")
    if diffs:
        print("\n".join(diffs))
        sys.exit(1)
    print(f"same: {len(ra)} runs, {checked} values")


if __name__ == "__main__":
    main()
