"""The real firmware in simavr: find, build and start the harness (``firmware/sim/rovi-sim``).

The harness and the firmware ELF are built from the source tree (they are not package data):
``make -C firmware elf`` and ``make -C firmware/sim``, run when an output is missing or older
than its sources (``rebuild=True`` asks make every time; make itself skips what is current).
The tree is found from ``ROVI_SOURCE`` or, for a checkout, relative to this file.
A baud rate other than the protocol's 1 Mbaud uses the firmware built for it
(``make -C firmware elf BAUD=N`` -> ``build/rovi-N.elf``), so the MCU's UART and the
harness's throttled wire agree.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from rovi.errors import LinkError
from rovi.link import messages as m

# Headers and tools the harness build needs (tools/install-deps.sh installs their Debian packages).
HEADERS = (Path("/usr/include/simavr/sim_avr.h"), Path("/usr/include/simavr/parts/uart_pty.h"))
TOOLS = ("avr-gcc", "make", "cc")
# What a stock board has in its boot section (firmware/sim/mega.h names the same file).
BOOTLOADER_HEX = Path("/usr/share/arduino/hardware/arduino/avr/bootloaders/stk500v2/stk500boot_v2_mega2560.hex")


class SimUnavailable(LinkError):
    """The simavr backend cannot be built or run on this machine (missing tools or sources)."""


@dataclass(frozen=True)
class SimPaths:
    source: Path  # the repository checkout
    elf: Path  # firmware/build/rovi.elf unless --elf says otherwise
    harness: Path  # firmware/sim/rovi-sim

    @property
    def firmware_dir(self) -> Path:
        return self.source / "firmware"

    @property
    def sim_dir(self) -> Path:
        return self.source / "firmware" / "sim"


def find_source() -> Path:
    candidates = []
    if os.environ.get("ROVI_SOURCE"):
        candidates.append(Path(os.environ["ROVI_SOURCE"]))
    candidates.append(Path(__file__).resolve().parents[3])
    candidates.append(Path.cwd())
    for root in candidates:
        if (root / "firmware" / "sim" / "Makefile").is_file() and (root / "firmware" / "Makefile").is_file():
            return root
    raise SimUnavailable("rovi sim needs the rovi source tree (firmware/ and firmware/sim/); "
                         "run it from a checkout, or set ROVI_SOURCE=/path/to/a/rovi/checkout (docs/cli.md)")


def _variant(baud: int | None) -> str | None:
    return str(int(baud)) if baud and int(baud) != m.DEFAULT_BAUD else None


def paths(elf: str | os.PathLike | None = None, baud: int | None = None) -> SimPaths:
    source = find_source()
    variant = _variant(baud)
    default = source / "firmware" / "build" / (f"rovi-{variant}.elf" if variant else "rovi.elf")
    return SimPaths(source=source, elf=Path(elf).resolve() if elf else default,
                    harness=source / "firmware" / "sim" / "rovi-sim")


def missing_tools() -> list[str]:
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    missing += [str(h) for h in HEADERS if not h.is_file()]
    return missing


def unavailable_reason() -> str | None:
    """Why the simavr backend cannot run here, or None if it can (used to skip tests)."""
    try:
        p = paths()
    except SimUnavailable as exc:
        return str(exc)
    if p.elf.is_file() and p.harness.is_file() and os.access(p.harness, os.X_OK):
        return None
    missing = missing_tools()
    if missing:
        return "simavr backend not buildable, missing: " + ", ".join(missing)
    return None


def _make(directory: Path, *targets: str) -> None:
    proc = subprocess.run(["make", "-C", str(directory), *targets], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout)
        raise SimUnavailable(f"make -C {directory} {' '.join(targets)} failed (exit {proc.returncode})")


def _stale(output: Path, *sources: Path) -> bool:
    """Missing, or older than any of these files (or the files directly in these folders)."""
    if not output.is_file():
        return True
    files = [f for s in sources for f in ([s] if s.is_file() else s.iterdir() if s.is_dir() else []) if f.is_file()]
    return any(f.stat().st_mtime > output.stat().st_mtime for f in files)


def ensure_built(elf: str | os.PathLike | None = None, rebuild: bool = False, baud: int | None = None) -> SimPaths:
    """Build the ELF for this baud (unless one is given) and the harness when missing or stale."""
    p = paths(elf, baud)
    sketch = p.firmware_dir / "rovi"
    if elf is None and (rebuild or _stale(p.elf, sketch)):
        variant = _variant(baud)
        _make(p.firmware_dir, "elf", *([f"BAUD={variant}"] if variant else []))
    if rebuild or _stale(p.harness, p.sim_dir, sketch / "board.h"):
        _make(p.sim_dir)
    if not p.elf.is_file():
        raise SimUnavailable(f"firmware ELF not found: {p.elf}")
    return p


def bootloader_hex() -> Path:
    """Debian arduino-core-avr's stk500v2 bootloader for the Mega 2560 (SimUnavailable if absent)."""
    if not BOOTLOADER_HEX.is_file():
        raise SimUnavailable(f"the Mega's bootloader is not installed: {BOOTLOADER_HEX} "
                             "(apt-get install arduino-core-avr)")
    return BOOTLOADER_HEX


def harness_argv(p: SimPaths, baud: int | None = None, json_line: bool = True, link: str | None = None,
                 no_sonar: bool = False, quantum_us: int | None = None, no_pace: bool = False,
                 bootloader: bool = False) -> list[str]:
    argv = [str(p.harness)]
    if bootloader:
        argv.append(f"--bootloader={bootloader_hex()}")
    if baud:
        argv += ["--baud", str(int(baud))]
    if quantum_us:
        argv += ["--quantum-us", str(int(quantum_us))]
    if no_pace:
        argv.append("--no-pace")
    if link:
        argv += ["--link", link]
    if no_sonar:
        argv.append("--no-sonar")
    if not json_line:
        argv.append("--plain")
    argv.append(str(p.elf))
    return argv
