"""Mutation audit of psom.load: every damaged model file must fail or load identical.

Byte flips (1-4 bytes), truncations and insertions (1-16 random bytes) of a saved
model; each is written to disk and loaded. Counted: refused with ModelFileError, loaded
identical (the change hit bytes no reader uses), and anything else (a wrong model or
another exception), which must be zero.

    python benchmarks/fuzz_load.py [mutations] [seed]
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np


def main() -> None:
    import psom
    from psom import PSOM, ModelFileError

    count = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
    rng = np.random.default_rng(int(sys.argv[2]) if len(sys.argv) > 2 else 0)
    model = PSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) * q[:, 1], np.exp(q[:, 1])],
                               [(0.0, 1.0), (-0.5, 2.0)], (3, 4), spacing="chebyshev",
                               names=["a", "b", "y1", "y2"])

    def same(other) -> bool:
        return (type(other) is PSOM and other.weights.tobytes() == model.weights.tobytes()
                and other.domain.tobytes() == model.domain.tobytes()
                and other.names == model.names
                and all(x.tobytes() == y.tobytes() for x, y in zip(other.nodes, model.nodes)))

    outcome: Counter = Counter()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        blob = model.save(Path(tmp) / "m.npz").read_bytes()
        path = Path(tmp) / "x.npz"
        for i in range(count):
            kind = ("flip", "truncate", "insert")[i % 3]
            raw = bytearray(blob)
            if kind == "flip":
                for pos in rng.integers(0, len(raw), rng.integers(1, 5)):
                    raw[pos] ^= int(rng.integers(1, 256))
            elif kind == "truncate":
                raw = raw[:int(rng.integers(0, len(raw)))]
            else:
                pos = int(rng.integers(0, len(raw) + 1))
                raw[pos:pos] = rng.bytes(int(rng.integers(1, 17)))
            path.write_bytes(bytes(raw))
            try:
                back = psom.load(path)
            except ModelFileError:
                outcome[kind, "refused"] += 1
                continue
            except Exception as exc:  # noqa: BLE001 - counted, must not happen
                outcome[kind, f"other: {type(exc).__name__}"] += 1
                continue
            outcome[kind, "identical" if same(back) else "WRONG MODEL"] += 1
    seconds = time.perf_counter() - start
    print(f"{count} mutations of a {len(blob)}-byte model file in {seconds:.1f} s")
    for (kind, result), n in sorted(outcome.items()):
        print(f"  {kind:8} {result:20} {n}")
    bad = sum(n for (_, result), n in outcome.items() if result not in ("refused", "identical"))
    print(f"neither refused nor identical: {bad}")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
