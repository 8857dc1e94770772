#!/usr/bin/env bash
# Builds the glove's firmware (firmware/stm32f410) in release and prints its flash and RAM use, from the ELF's
# section headers: flash = every allocated section with contents (vector table, code, read-only data, and the
# initial values of .data), RAM = every allocated section in SRAM (.data, .bss, .uninit). The rest of the 32 KB is
# the stack. Fails if flash reaches 48 KB (of 64) or RAM 16 KB (of 32), the budgets of issue 6.
#
# Needs the target: rustup target add thumbv7em-none-eabihf. Extra arguments go to `cargo build` (e.g. --features
# defmt, to see what logging costs).
set -euo pipefail
cd "$(dirname "$0")/../firmware/stm32f410"   # its .cargo/config.toml sets the target

FLASH_BUDGET=$((48 * 1024))
RAM_BUDGET=$((16 * 1024))

elf=$(cargo build --release --message-format=json-render-diagnostics "$@" |
    python3 -c '
import json, sys
for line in sys.stdin:
    msg = json.loads(line)
    if msg.get("reason") == "compiler-artifact" and msg.get("executable"):
        print(msg["executable"])
')
[ -n "$elf" ] || { echo "firmware-size: the build produced no executable" >&2; exit 1; }

python3 - "$elf" "$FLASH_BUDGET" "$RAM_BUDGET" <<'EOF'
import struct, sys

path, flash_budget, ram_budget = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
RAM = (0x2000_0000, 0x2000_0000 + 32 * 1024)
SHF_ALLOC, SHT_NOBITS = 0x2, 8

with open(path, "rb") as f:
    elf = f.read()
if elf[:4] != b"\x7fELF" or elf[4] != 1 or elf[5] != 1:
    sys.exit(f"firmware-size: {path} is not a 32-bit little-endian ELF")
shoff, = struct.unpack_from("<I", elf, 0x20)
shentsize, shnum, shstrndx = struct.unpack_from("<HHH", elf, 0x2E)
headers = [struct.unpack_from("<IIIIIIIIII", elf, shoff + i * shentsize) for i in range(shnum)]
strtab = headers[shstrndx]
def name(offset):
    start = strtab[4] + offset
    return elf[start:elf.index(b"\0", start)].decode()

flash = ram = 0
rows = []
for h in headers:
    sh_name, sh_type, sh_flags, sh_addr, _, sh_size = h[:6]
    if not sh_flags & SHF_ALLOC or sh_size == 0:
        continue
    in_flash = sh_type != SHT_NOBITS
    in_ram = RAM[0] <= sh_addr < RAM[1]
    flash += sh_size if in_flash else 0
    ram += sh_size if in_ram else 0
    rows.append((name(sh_name), sh_size, ("flash " if in_flash else "") + ("RAM" if in_ram else "")))

print(f"firmware: {path}")
for n, size, where in rows:
    print(f"  {n:<16} {size:>7} B  {where}")
kb = lambda b: b / 1024
print(f"flash: {flash} B = {kb(flash):.1f} KB of 64 KB (budget {kb(flash_budget):.0f} KB)")
print(f"RAM:   {ram} B = {kb(ram):.1f} KB of 32 KB (budget {kb(ram_budget):.0f} KB; the rest is the stack)")
over = [f"flash {flash} B >= {flash_budget} B"] * (flash >= flash_budget) + [f"RAM {ram} B >= {ram_budget} B"] * (ram >= ram_budget)
if over:
    sys.exit("firmware-size: over budget: " + ", ".join(over))
EOF
