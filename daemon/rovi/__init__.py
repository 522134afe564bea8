"""rovi: a single-process daemon for small camera robots (vision, motion, framed serial link)."""

__version__ = "0.1.0"
