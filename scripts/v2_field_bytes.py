#!/usr/bin/env python3
"""What each of `/slave/tick`'s fields costs in a v2 recording's bytes: the
recording's tick messages, as recorded and rewritten in other forms, put in
chunks of CHUNK messages (the recorder's 100 ms: 200 at 1 kHz, 2000 at
10 kHz) with their real MCAP message headers, compressed by zstd at levels
1 and 3, plus the 16 bytes of message index each message has. Bytes a
tick of each form, side by side (docs/performance.md, issue 49):

- as recorded;
- latencies as µs doubles (v2 as first written);
- the error and its norm as f32;
- without the error and its norm.

    python3 -m venv /tmp/v2b && /tmp/v2b/bin/pip install mcap zstandard
    /tmp/v2b/bin/python scripts/v2_field_bytes.py FILE.mcap [CHUNK]

Not part of CI (it needs PyPI)."""
import struct
import sys

import zstandard
from mcap.reader import make_reader

LATENCY_US, LATENCY_NS, ERROR = (9, 10), (15, 16), 8
FIXED64, LENGTH, FIXED32 = 1, 2, 5


def varint(data, i):
    value, shift = 0, 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, i


def fields(data):
    """A message's top-level fields as (tag, wire, value); nested ones parsed."""
    i, out = 0, []
    while i < len(data):
        key, i = varint(data, i)
        tag, wire = key >> 3, key & 7
        if wire == 0:
            value, i = varint(data, i)
        elif wire == FIXED64:
            value = struct.unpack_from("<d", data, i)[0]
            i += 8
        elif wire == LENGTH:
            n, i = varint(data, i)
            value = fields(data[i : i + n])
            i += n
        else:
            raise ValueError(f"wire type {wire} of field {tag}")
        out.append((tag, wire, value))
    return out


def put_varint(value):
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        if value:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def encode(message):
    out = bytearray()
    for tag, wire, value in message:
        out += put_varint(tag << 3 | wire)
        if wire == 0:
            out += put_varint(value)
        elif wire == FIXED64:
            out += struct.pack("<d", value)
        elif wire == FIXED32:
            out += struct.pack("<f", value)
        else:
            inner = encode(value)
            out += put_varint(len(inner)) + inner
    return bytes(out)


def latencies_in_us(message):
    out = []
    for tag, wire, value in message:
        if tag in LATENCY_NS:
            tag, value = LATENCY_US[LATENCY_NS.index(tag)], value / 1e3
        out.append((tag, wire, value))
    return out


def error_as_f32(message):
    return [
        (t, w, [(n, FIXED32, x) for n, _, x in v] if t == ERROR else v)
        for t, w, v in message
    ]


def without_error(message):
    return [f for f in message if f[0] != ERROR]


FORMS = [
    ("as recorded", lambda m: m),
    ("latencies as µs doubles", latencies_in_us),
    ("error and norm as f32", error_as_f32),
    ("without error and norm", without_error),
]


def bytes_a_tick(messages, form, chunk, level):
    compressor = zstandard.ZstdCompressor(level=level)
    total = 0
    for start in range(0, len(messages), chunk):
        records = b""
        for topic, channel, header, message in messages[start : start + chunk]:
            data = encode(form(message) if topic == "/slave/tick" else message)
            records += b"\x05" + struct.pack("<QHIQQ", len(data) + 22, channel, *header)
            records += data
        total += len(compressor.compress(records))
    ticks = len(messages) / 2
    return total / ticks + 32


def main():
    path = sys.argv[1]
    chunk = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    with open(path, "rb") as f:
        messages = [
            (c.topic, c.id, (m.sequence, m.log_time, m.publish_time), fields(m.data))
            for _, c, m in make_reader(f).iter_messages(topics=["/master/tick", "/slave/tick"])
        ]
    print(f"{path}: {len(messages) // 2} ticks, chunks of {chunk} messages, bytes a tick")
    print(f"  {'form':<26} {'zstd 1':>8} {'zstd 3':>8}")
    for name, form in FORMS:
        one, three = (bytes_a_tick(messages, form, chunk, level) for level in (1, 3))
        print(f"  {name:<26} {one:>8.1f} {three:>8.1f}")


if __name__ == "__main__":
    main()
