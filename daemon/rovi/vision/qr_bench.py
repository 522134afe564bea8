"""``rovi bench qr``: the QR chain's score and time on the real photos, before and after the rescue pass.

Figures, not a test: one thread, the decode only (each image is read and degraded before timing).
The photos are split: ``set1`` is where the rescue's variants were chosen (development), ``set2``
was held out and only measured. Besides the photos as they are, each is also degraded
(smaller, blurred, JPEG q15, motion-blurred, rotated, dimmed) to see what the passes recover
beyond the 55 easy cases; the photos decode almost all as they are.

``union`` is the photos either engine alone (zxing-cpp, pyzbar) decodes; ``union_not_pipeline``
lists those the default chain misses (the chain should miss none of them).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from rovi.errors import VisionError
from rovi.vision.qr import DEFAULT_PASSES, QRDetector, default_photo_dir, load_photos

DEV_SETS = ("set1",)  # the rescue's variants were chosen on degraded copies of these only
SUMMARY = ("score", "dev", "held_out", "median_ms", "p99_ms", "cpu_median_ms", "cpu_p99_ms")  # per chain, for the degraded copies


def _rotate(gray: np.ndarray, degrees: float = 8.0) -> np.ndarray:
    h, w = gray.shape
    m = cv2.getRotationMatrix2D((w / 2, h / 2), degrees, 1.0)
    return cv2.warpAffine(gray, m, (w, h), borderValue=200)


DEGRADE: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "plain": lambda g: g,
    "small": lambda g: cv2.resize(g, None, fx=0.35, fy=0.35, interpolation=cv2.INTER_AREA),
    "blur": lambda g: cv2.GaussianBlur(g, (0, 0), 2.0),
    "jpeg": lambda g: cv2.imdecode(cv2.imencode(".jpg", g, [cv2.IMWRITE_JPEG_QUALITY, 15])[1], cv2.IMREAD_GRAYSCALE),
    "motion": lambda g: cv2.filter2D(g, -1, np.full((1, 9), 1 / 9)),
    "rotate": _rotate,
    "dim": lambda g: (g * 0.25 + 90).astype(np.uint8),
}


def _split(name: str) -> str:
    return "dev" if name.split("/")[0] in DEV_SETS else "held_out"


ENGINES = {"zxing-cpp": ["zxing"], "pyzbar": ["pyzbar"], "opencv": ["opencv"]}


def benchmark_photos(path: Path | str | None = None, engines: tuple[str, ...] = tuple(ENGINES),
                     degraded: bool = False) -> dict[str, Any]:
    """Score, split and time per photo of each chain; with ``degraded`` also on the degraded copies.

    ``engines``: which engines alone to measure too (the union needs zxing-cpp and pyzbar).
    """
    path = Path(path) if path is not None else default_photo_dir()
    photos = []
    for p, want in load_photos(path):
        image = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise VisionError(f"{p}: cannot read the image")
        photos.append((f"{p.parent.name}/{p.name}", image, want))
    chains: dict[str, QRDetector] = {
        "before": QRDetector(QRDetector.Params(passes=list(DEFAULT_PASSES), rescue=False)),
        "pipeline": QRDetector(),
    }
    for label in engines:
        chains[label] = QRDetector(QRDetector.Params(passes=ENGINES[label], rescue=False))
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        figures: dict[str, Any] = {"photos": len(photos), "path": str(path),
                                   "dev_sets": list(DEV_SETS), **_compare(chains, photos, engines)}
        if degraded:
            figures["degraded"] = {}
            wanted = ("before", "pipeline", *(e for e in engines if e != "opencv"))  # opencv: slow, rarely reads
            for kind, change in DEGRADE.items():
                if kind == "plain":
                    continue
                copies = [(name, change(_grey(image)), want) for name, image, want in photos]
                result = _compare({k: chains[k] for k in wanted}, copies, engines)
                figures["degraded"][kind] = {k: ({f: v[f] for f in SUMMARY} if isinstance(v, dict) else v)
                                             for k, v in result.items()}
    finally:
        cv2.setNumThreads(threads)
    return figures


def _grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY)


def _compare(chains: dict[str, QRDetector], photos: list, engines: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {label: _score(detector, photos) for label, detector in chains.items()}
    if "zxing-cpp" in engines and "pyzbar" in engines:
        hits = {label: set(n for n, _, _ in photos) - set(out[label]["missed"]) for label in ("zxing-cpp", "pyzbar")}
        union = hits["zxing-cpp"] | hits["pyzbar"]
        pipeline = set(n for n, _, _ in photos) - set(out["pipeline"]["missed"])
        out["union"] = len(union)
        out["union_not_pipeline"] = sorted(union - pipeline)
    return out


def _score(detector: QRDetector, photos: list) -> dict[str, Any]:
    times, cpu, missed, wrong, stages = [], [], [], [], {}
    totals = {"dev": 0, "held_out": 0}
    scores = {"dev": 0, "held_out": 0}
    for name, image, want in photos:
        start, start_cpu = time.perf_counter(), time.thread_time()
        found = detector.detect(image)
        times.append((time.perf_counter() - start) * 1000)
        cpu.append((time.thread_time() - start_cpu) * 1000)
        totals[_split(name)] += 1
        hit = next((d for d in found if d.label == want), None)
        if hit is None:
            missed.append(name)
        else:
            scores[_split(name)] += 1
            stages[hit.stage] = stages.get(hit.stage, 0) + 1
        # Another text where only one code was decoded: a wrong read (photos with two codes
        # decode both, one of them the expected text).
        if hit is None and found:
            wrong.append(name)
    def pct(values: list[float], q: float) -> float:
        ordered = sorted(values)
        return round(ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))], 3)

    return {
        "score": len(photos) - len(missed), "dev": f"{scores['dev']}/{totals['dev']}",
        "held_out": f"{scores['held_out']}/{totals['held_out']}",
        "median_ms": round(statistics.median(times), 3), "p90_ms": pct(times, 0.9), "p99_ms": pct(times, 0.99),
        "max_ms": round(max(times), 3),
        # CPU time of the decoding thread: what a busy machine's wall clock inflates, it does not.
        "cpu_median_ms": round(statistics.median(cpu), 3), "cpu_p99_ms": pct(cpu, 0.99),
        "missed": missed, "other_text": wrong, "stages": stages,
    }


def run(args: Any) -> dict[str, Any]:
    """``rovi bench qr``: the shared photos, as they are and degraded, before and after the rescue."""
    path = default_photo_dir()
    if not path.is_dir():
        raise VisionError(f"{path}: the shared QR photos are not there (shared/testdata beside the clone)")
    return benchmark_photos(path, degraded=True)


if __name__ == "__main__":  # python -m rovi.vision.qr_bench [PHOTO_DIR]: the figures as JSON
    import json
    import sys

    print(json.dumps(benchmark_photos(sys.argv[1] if len(sys.argv) > 1 else None, degraded=True), indent=1))
