"""``rovi qr make TEXT -o FILE`` writes a QR code; ``rovi qr read IMAGE...`` decodes codes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rovi.errors import ConfigError

ERROR_LEVELS = ("L", "M", "Q", "H")
MAX_BYTES = {"L": 2953, "M": 2331, "Q": 1663, "H": 1273}  # byte-mode capacity of version 40 (ISO/IEC 18004)
OUTPUT_FORMATS = ("png", "svg", "pdf", "eps", "txt", "xbm", "xpm", "pam", "pbm", "ppm", "tex", "ans")


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("qr", help="make or read QR codes")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    make = actions.add_parser("make", help="write TEXT as a QR code image (PNG, SVG, PDF... by extension)")
    make.add_argument("text", metavar="TEXT", help="the payload")
    make.add_argument("-o", "--output", required=True, metavar="FILE",
                      help="file to write; its extension picks the format")
    make.add_argument("--scale", type=int, default=10, help="pixels per module (default 10)")
    make.add_argument("--border", type=int, default=4, help="quiet zone in modules (default 4, the standard's minimum)")
    make.add_argument("--error", type=str.upper, choices=ERROR_LEVELS, default="M",
                      help="error correction level: L 7%%, M 15%%, Q 25%%, H 30%% (default M)")
    make.set_defaults(func=run_make)

    read = actions.add_parser("read", help="decode QR codes in images, one JSON line per image")
    read.add_argument("images", nargs="+", metavar="IMAGE")
    read.set_defaults(func=run_read)


def run_make(args: argparse.Namespace) -> int:
    import segno

    if args.scale < 1:
        raise ConfigError("--scale: must be at least 1 pixel per module")
    if args.border < 0:
        raise ConfigError("--border: must not be negative")
    if not args.text:
        raise ConfigError("TEXT: empty (a QR code needs a payload)")
    try:
        size = len(args.text.encode("utf-8"))
    except UnicodeEncodeError as exc:  # argv bytes the locale could not decode
        raise ConfigError("TEXT: not valid UTF-8") from exc
    suffix = Path(args.output).suffix.lower().lstrip(".")
    if suffix not in OUTPUT_FORMATS:
        raise ConfigError(f"--output {args.output}: give a file name ending in one of "
                          f"{', '.join('.' + f for f in OUTPUT_FORMATS)}")
    try:
        code = segno.make_qr(args.text, error=args.error.lower(), boost_error=False)
    except segno.DataOverflowError as exc:
        hint = "" if args.error == "L" else "; --error L holds the most"
        raise ConfigError(f"TEXT: {size} bytes is too long for a QR code at error level {args.error} (at most "
                          f"{MAX_BYTES[args.error]} bytes, version 40){hint}") from exc
    try:
        code.save(args.output, scale=args.scale, border=args.border)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--output {args.output}: {exc}") from exc
    # "error" in rovi's JSON means a failure (docs/cli.md): the level is "error_correction".
    print(json.dumps({"file": args.output, "version": code.version, "error_correction": code.error,
                      "modules": code.symbol_size(scale=1, border=0)[0]}))
    return 0


def run_read(args: argparse.Namespace) -> int:
    from rovi.cli.detect import detect_file
    from rovi.vision.qr import QRDetector

    detector, failed = QRDetector(), False
    for name in args.images:
        record = detect_file(name, [detector], None, set())
        if "error" in record:
            failed = True
        else:
            record = {"file": name, "codes": [
                {"text": d["label"], "corners": d["corners"], "engine": d["engine"]} for d in record["detections"]
            ]}
        print(json.dumps(record, ensure_ascii=True), flush=True)
    return 1 if failed else 0
