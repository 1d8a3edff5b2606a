"""Real pictures through the command line, with no option: ``abff-vtk fit IMAGE --all-contours``.

Every picture scikit-image ships (those that load without a download) plus a few
generated ones is written to a PNG and fitted as a user would, each in its own
process with a timeout::

    python benchmarks/real_images.py docs/benchmarks            # writes real_images.md
    python benchmarks/real_images.py /tmp/out --images horse coins

Per picture: the exit status, the number of curves, their additional branches
(a curve is counted when its zero set has more components than its contour
expects), uncertified curves, the worst and the median of the curves' maximum
deviation from their extracted outline (``max`` of the fit summary, pixels),
how many curves were simplified further than the tolerance (their notes say
so) and how many lie within the default fidelity tolerance of the outline
they fitted, the notes, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

#: scikit-image's bundled pictures (no download needed), by their function name.
SKIMAGE_IMAGES = (
    "horse", "coins", "camera", "text", "moon", "page", "clock", "coffee", "chelsea",
    "astronaut", "hubble_deep_field", "microaneurysms", "cell", "logo", "rocket",
    "checkerboard", "immunohistochemistry", "colorwheel",
)  # fmt: skip

TIMEOUT = 600.0

#: The fidelity tolerance the command line uses by default (``--tolerance-px``), pixels.
TOLERANCE_PX = 0.5


def _generated() -> dict[str, np.ndarray]:
    """Pictures made here: binary blobs, an anti-aliased ring and a label image."""
    from skimage.data import binary_blobs

    out = {"binary_blobs": (binary_blobs(256, rng=1) * 255).astype(np.uint8)}
    ss = 8
    y, x = (np.mgrid[0 : 160 * ss, 0 : 200 * ss] + 0.5) / ss - 0.5
    r = np.hypot(x - 97.3, y - 81.6)
    ring = ((r < 60) & (r > 28)).reshape(160, ss, 200, ss).mean(axis=(1, 3))
    out["aa_ring"] = np.round(ring * 255).astype(np.uint8)
    labels = np.zeros((160, 200), np.uint8)
    labels[np.hypot(*(np.mgrid[0:160, 0:200] - np.array([[[60]], [[55]]]))) < 40] = 1
    labels[30:130, 120:185] = 2
    out["labels"] = labels * 120
    return out


def _pictures(names) -> dict[str, np.ndarray]:
    import skimage.data as data

    pictures = {}
    for name in names:
        generated = _generated() if name in ("binary_blobs", "aa_ring", "labels") else {}
        if name in generated:
            pictures[name] = generated[name]
            continue
        image = getattr(data, name)()
        if image.dtype == bool:
            image = image.astype(np.uint8) * 255
        if image.ndim == 3 and image.shape[2] in (3, 4):  # RGB(A) -> OpenCV's BGR(A)
            image = image[..., [2, 1, 0, 3][: image.shape[2]]]
        pictures[name] = np.ascontiguousarray(image)
    return pictures


def run_one(name: str, image: np.ndarray, work: Path) -> dict:
    png = work / f"{name}.png"
    cv2.imwrite(str(png), image)
    out = work / name
    out.mkdir()
    cmd = [sys.executable, "-m", "abff_vtk", "fit", str(png), "-o", str(out / "x.json"),
           "--all-contours", "--json"]  # fmt: skip
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        return {"image": name, "exit": "timeout", "seconds": TIMEOUT}
    seconds = time.perf_counter() - t0
    row = {"image": name, "shape": "x".join(map(str, image.shape)), "exit": done.returncode,
           "seconds": seconds}  # fmt: skip
    if done.returncode != 0:
        row["error"] = (done.stderr.strip().splitlines() or ["?"])[-1][:200]
        return row
    summaries = json.loads(done.stdout)
    summaries = summaries if isinstance(summaries, list) else [summaries]
    maxes = [s["max"] for s in summaries if s["max"] is not None]
    row.update(
        curves=len(summaries),
        with_additional=sum(bool(s["additional"]) for s in summaries),
        additional=sum(s["additional"] or 0 for s in summaries),
        uncertified=sum(not s["certified"] for s in summaries),
        within=sum(m <= TOLERANCE_PX for m in maxes),
        simplified=sum(any("px wide were" in n for n in s["notes"]) for s in summaries),
        worst_max=max(maxes) if maxes else None,
        median_max=float(np.median(maxes)) if maxes else None,
        sizes=sorted({f"{s['size'][0]}x{s['size'][1]}" for s in summaries}),
        notes=sorted({n for s in summaries for n in s["notes"]}),
    )
    return row


def _fmt(value, digits=3) -> str:
    if value is None:
        return "n/a"
    return f"{value:.{digits}g}" if isinstance(value, float) else str(value)


def report(rows: list[dict], seconds: float) -> str:
    lines = [
        "# Real pictures, no option",
        "",
        "`abff-vtk fit IMAGE -o DIR/x.json --all-contours --json`, one process per picture.",
        f"Generated by `python benchmarks/real_images.py DIR` on {time.strftime('%Y-%m-%d')} "
        f"({platform.processor() or platform.machine()}, Python {platform.python_version()}), "
        f"{seconds:.0f} s in all.",
        "",
        "| picture | shape | exit | curves | with additional branches | additional | "
        f"uncertified | simplified further | max dev <= {TOLERANCE_PX:g} px | "
        "worst max dev (px) | median max dev (px) | grids | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['image']} | {r.get('shape', '')} | {r['exit']} | {_fmt(r.get('curves'))} | "
            f"{_fmt(r.get('with_additional'))} | {_fmt(r.get('additional'))} | "
            f"{_fmt(r.get('uncertified'))} | {_fmt(r.get('simplified'))} | "
            f"{_fmt(r.get('within'))} | {_fmt(r.get('worst_max'))} | "
            f"{_fmt(r.get('median_max'))} | {', '.join(r.get('sizes', []))} | "
            f"{r['seconds']:.1f} |"
        )
    ok = [r for r in rows if r["exit"] == 0]
    lines += [
        "",
        "## Findings",
        "",
        f"- {len(ok)} of {len(rows)} pictures exit 0.",
        f"- {sum(r['with_additional'] == 0 for r in ok)} of {len(ok)} have no curve with an "
        "additional branch.",
        f"- Curves in all: {sum(r['curves'] for r in ok)}; with additional branches: "
        f"{sum(r['with_additional'] for r in ok)}; uncertified: "
        f"{sum(r['uncertified'] for r in ok)}; simplified further than the tolerance (see "
        f"their notes): {sum(r['simplified'] for r in ok)}; with a max deviation within "
        f"{TOLERANCE_PX:g} px of the outline they fitted: {sum(r['within'] for r in ok)}.",
    ]
    failed = [r for r in rows if r["exit"] != 0]
    for r in failed:
        lines.append(f"- {r['image']}: exit {r['exit']}: {r.get('error', '')}")
    notes = sorted({n for r in ok for n in r["notes"]})
    if notes:
        lines += ["", "## Notes the fits gave", ""] + [f"- {n}" for n in notes[:40]]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=Path, help="folder for real_images.md and .json")
    parser.add_argument("--images", nargs="+", default=None, help="a subset, by name")
    args = parser.parse_args(argv)
    names = args.images or [*SKIMAGE_IMAGES, "binary_blobs", "aa_ring", "labels"]
    args.output.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, image in _pictures(names).items():
            row = run_one(name, image, Path(tmp))
            print(f"[real_images] {name}: {row}", file=sys.stderr, flush=True)
            rows.append(row)
    total = time.perf_counter() - t0
    (args.output / "real_images.md").write_text(report(rows, total))
    (args.output / "real_images.json").write_text(json.dumps(rows, indent=1, default=str))
    print(args.output / "real_images.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
