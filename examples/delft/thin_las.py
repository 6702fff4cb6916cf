#!/usr/bin/env python3
"""Keeps every Nth point record of an uncompressed LAS 1.2-1.4 file (standard library only).

Used to make examples/delft/ahn3_thinned_*.las from the AHN3 crops in ../shared/data/delft/ahn3_las:
    python3 examples/delft/thin_las.py IN.las OUT.las 8
The header's point counts (legacy, per return, and 1.4's 64-bit ones) are updated; bounds are kept.
"""
import struct
import sys


def main(src, dst, step):
    data = open(src, "rb").read()
    if data[:4] != b"LASF":
        sys.exit(f"{src}: not a LAS file")
    minor = data[25]
    offset = struct.unpack_from("<I", data, 96)[0]
    fmt = data[104] & 0x3F
    length = struct.unpack_from("<H", data, 105)[0]
    count = struct.unpack_from("<I", data, 107)[0]
    if minor >= 4 and count == 0:
        count = struct.unpack_from("<Q", data, 247)[0]
    records = [data[offset + i * length: offset + (i + 1) * length] for i in range(0, count, step)]
    header = bytearray(data[:offset])
    kept = len(records)
    struct.pack_into("<I", header, 107, kept if kept < 2**32 else 0)
    returns = [0] * 5
    for r in records:
        n = (r[14] & 0x07) if fmt < 6 else (r[14] & 0x0F)
        if 1 <= n <= 5:
            returns[n - 1] += 1
    struct.pack_into("<5I", header, 111, *returns)
    if minor >= 4:
        struct.pack_into("<Q", header, 247, kept)
    with open(dst, "wb") as out:
        out.write(header)
        out.write(b"".join(records))
    print(f"{dst}: {kept} of {count} points (every {step}th, format {fmt})")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]))
