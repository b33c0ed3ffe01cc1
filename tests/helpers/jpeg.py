"""Reading a JPEG's quantisation tables, to tell the quality it was encoded at (tests of the camera JPEG)."""
from __future__ import annotations


def jpeg_quant_tables(data: bytes) -> list[bytes]:
    """The quantisation tables of a baseline JPEG (the 64 bytes of each 8-bit DQT table, in file
    order): two JPEGs from the same encoder have the same tables exactly when their quality is."""
    tables: list[bytes] = []
    pos = 2  # after SOI
    while pos + 4 <= len(data) and data[pos] == 0xFF:
        marker, length = data[pos + 1], int.from_bytes(data[pos + 2:pos + 4], "big")
        if marker == 0xDA:  # start of scan: no tables after it
            break
        if marker == 0xDB:
            body = data[pos + 4:pos + 2 + length]
            while len(body) >= 65:
                precision = body[0] >> 4
                size = 64 * (2 if precision else 1)
                tables.append(bytes(body[1:1 + size]))
                body = body[1 + size:]
        pos += 2 + length
    return tables
