"""Regenerates the README figures from the CLI's own outputs (needs bench/.venv for Pillow):

    bench/.venv/bin/python bench/figures.py [path/to/superdense]

screenshots/sample_expansions_2pct.png: nearest, ad-hoc and SLIC on a 2 % sample of the built-in
scene (sparse points, G_exp, confidence, error). screenshots/slice_row250.png: the x–d cost slices
of row 250, raw / GSM / S³ (ad-hoc), before and after aggregation."""
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image, ImageDraw

root = Path(__file__).resolve().parent.parent
exe = sys.argv[1] if len(sys.argv) > 1 else "superdense"
tmp = Path(tempfile.mkdtemp())


def cli(*args):
    subprocess.run([exe, *args], check=True, capture_output=True)


def grid(cells, cols, cell_w, cell_h, out):
    rows = (len(cells) + cols - 1) // cols
    canvas = Image.new("RGB", (cell_w * cols, (cell_h + 18) * rows), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    for i, (label, path) in enumerate(cells):
        r, c = divmod(i, cols)
        canvas.paste(Image.open(path).resize((cell_w, cell_h), Image.NEAREST), (c * cell_w, r * (cell_h + 18) + 18))
        draw.text((c * cell_w + 4, r * (cell_h + 18) + 3), label, fill=(0, 0, 0))
    canvas.save(out)


cells = []
for m in ["nearest", "adhoc", "slic"]:
    cli("run", "--sample", "uniform:0.02", "--expansion", m, "--out", str(tmp / m))
    for f in ["sparse_over_left", "expanded", "confidence", "error"]:
        cells.append((f"{m}: {f}", tmp / m / f"{f}.png"))
grid(cells, 4, 370, 250, root / "screenshots/sample_expansions_2pct.png")

cli("slice", "--row", "250", "--x", "400", "--expansion", "adhoc", "--out", str(tmp / "slice"))
cells = [(f"{v} {k} (row 250; red GT, green guidance)", tmp / "slice" / f"slice_{v}_{k}.png")
         for v in ["raw", "gsm", "s3"] for k in ["cost", "aggregated"]]
grid(cells, 2, 741, 128, root / "screenshots/slice_row250.png")
print("wrote screenshots/sample_expansions_2pct.png, screenshots/slice_row250.png")
