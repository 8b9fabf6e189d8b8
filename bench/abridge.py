"""Prints the README's abridged columns of a `superdense compare` table.md.
usage: python3 bench/abridge.py OUT/table.md [GUIDANCE ...]  (default: every guidance)"""
import sys

KEEP = ["Expansion", "Guidance", "Coverage (%)", "Avg (px)", "bad-3 (%)", "bad-5 (%)", "Avg edges",
        "bad-3 edges (%)", "ΔAvg vs nearest (px)", "Improved >1 px (%)"]
rows = [l.strip().strip("|").split("|") for l in open(sys.argv[1]) if l.startswith("|")]
head = [c.strip() for c in rows[0]]
idx = [head.index(k) for k in KEEP]
want = set(sys.argv[2:])
print("| " + " | ".join(KEEP) + " |")
print("|" + "---|" * len(KEEP))
for r in rows[2:]:
    cells = [c.strip() for c in r]
    if want and cells[1] not in want and not cells[0].startswith("base"):
        continue
    print("| " + " | ".join(cells[i] for i in idx) + " |")
