#!/bin/sh
# budget.sh ELF FLASH_MAX RAM_MAX: print flash and static RAM use of the firmware, fail when over.
# flash = .text + .data (initialised data is stored in flash too); RAM = .data + .bss + .noinit.
set -eu
elf=$1 flash_max=$2 ram_max=$3
avr-size -A "$elf" | awk -v fmax="$flash_max" -v rmax="$ram_max" '
  $1 == ".text" { text = $2 } $1 == ".data" { data = $2 } $1 == ".bss" { bss = $2 } $1 == ".noinit" { noinit = $2 }
  END {
    flash = text + data; ram = data + bss + noinit
    printf "firmware budget: flash %d / %d bytes (%.1f %%), static RAM %d / %d bytes (%.1f %%)\n", flash, fmax, 100 * flash / fmax, ram, rmax, 100 * ram / rmax
    if (flash > fmax || ram > rmax) { print "firmware budget: OVER BUDGET" > "/dev/stderr"; exit 1 }
  }'
