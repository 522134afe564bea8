"""``rovi sim``: the real firmware ELF on a simulated ATmega2560 (simavr), UART0 on a pty.

Builds the ELF and the harness when missing, then becomes the harness (exec), so the
process printing the pty is the one to signal. Control protocol on stdin/stdout as
``rovi emulate``: state, sonar, perturb, hang, reset, silent, quit (and replug).
"""

from __future__ import annotations

import argparse
import os


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run the firmware ELF in simavr on a pty",
                       description="Run the firmware ELF on a simulated ATmega2560 at 16 MHz with UART0 on a pty, "
                       "paced to the wall clock, with motors/encoders, sonar, servos, buzzer and RGB simulated "
                       "around it, until SIGTERM/SIGINT or a quit command. Prints the pty path (with --json: a "
                       "JSON line with pty, pid, backend, baud), then answers JSON-lines commands on stdin: "
                       "state, sonar, perturb, hang, reset, silent, faults, replug (with --bootloader), quit. "
                       "It builds the ELF and the harness from the repository's firmware/ (avr-gcc, the Arduino "
                       "core, simavr: tools/install-deps.sh): from a checkout it finds them; from a pip install "
                       "set ROVI_SOURCE to a checkout (docs/cli.md).")
    p.add_argument("--json", action="store_true", help="first stdout line is a JSON object with pty and pid")
    p.add_argument("--baud", type=int, default=None,
                   help="throttle the UART to this baud rate (wire-true timing) and run the firmware built "
                   "for it (build/rovi-N.elf unless N is the default 1000000); default: unthrottled")
    p.add_argument("--elf", default=None, help="firmware ELF (default firmware/build/rovi.elf or rovi-BAUD.elf, "
                   "built if missing)")
    p.add_argument("--link", metavar="PATH", help="also make PATH a symlink to the pty (a stable port name)")
    p.add_argument("--no-sonar", action="store_true", help="no sonar on the I2C bus")
    p.add_argument("--quantum-us", type=int, default=None, help="pacing and I/O period (default 250 us)")
    p.add_argument("--bootloader", action="store_true",
                   help="a whole Mega 2560: the stk500v2 bootloader (arduino-core-avr) in the boot section with "
                   "the board's fuses, so every reset runs it first, and the auto-reset circuit: opening the pty "
                   "resets the board (DTR), unless the last close left HUPCL cleared (replug works either way)")
    p.add_argument("--rebuild", action="store_true", help="run make for the ELF and harness even if they exist")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rovi.errors import ConfigError
    from rovi.link import simavr

    if args.baud is not None and not 300 <= args.baud <= 4_000_000:
        raise ConfigError(f"--baud: {args.baud} is outside 300..4000000")
    paths = simavr.ensure_built(elf=args.elf, rebuild=args.rebuild, baud=args.baud)
    argv = simavr.harness_argv(paths, baud=args.baud, json_line=args.json, link=args.link,
                               no_sonar=args.no_sonar, quantum_us=args.quantum_us,
                               bootloader=args.bootloader)
    os.execv(argv[0], argv)
    return 1  # not reached
