"""Where an MCAP file's bytes go, and what other zstd levels would make of its chunks.

Usage: .deps/venv/bin/python tools/dev/mcap_size.py FILE.mcap [--chunks N]

Prints the bytes of each record kind (chunks, message indexes, attachments, …) with their
share of the file, the chunks' size before compression, then recompresses the first N chunks
(default 40) at zstd levels 1..19 with the official `zstandard` and prints the share of the
records each level leaves and its speed (one core). Read with the official `mcap` reader.
"""
import collections
import os
import sys
import time

import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader


def main():
    path = sys.argv[1]
    limit = int(sys.argv[sys.argv.index("--chunks") + 1]) if "--chunks" in sys.argv else 40
    sizes, raw, sample = collections.Counter(), 0, []
    with open(path, "rb") as f:
        last = f.tell()
        for record in StreamReader(f, skip_magic=False, emit_chunks=True).records:
            sizes[type(record).__name__] += f.tell() - last
            last = f.tell()
            if isinstance(record, Chunk):
                raw += record.uncompressed_size
                if len(sample) < limit and record.compression == "zstd":
                    sample.append(zstandard.ZstdDecompressor().decompress(
                        record.data, max_output_size=record.uncompressed_size))
    total = os.path.getsize(path)
    for kind, n in sizes.most_common():
        print(f"{kind:16s} {n / 1e6:9.2f} MB {100 * n / total:5.1f}%")
    print(f"chunks before compression {raw / 1e6:.2f} MB; file {total / 1e6:.2f} MB")
    if not sample:
        return
    records = sum(map(len, sample))
    print(f"recompressing {len(sample)} chunks ({records / 1e6:.1f} MB of records):")
    for level in [1, 3, 5, 7, 9, 12, 15, 19]:
        compressor = zstandard.ZstdCompressor(level=level)
        t = time.process_time()
        out = sum(len(compressor.compress(c)) for c in sample)
        cpu = time.process_time() - t
        print(f"  level {level:2d}: {100 * out / records:5.1f}% of the records, {records / 1e6 / cpu:6.1f} MB/s")


if __name__ == "__main__":
    main()
