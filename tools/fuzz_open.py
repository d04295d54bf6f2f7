"""Fuzz the input opening path: mutated bytes of small valid videos → ``open_source``.

The only acceptable outcomes for any bytes are frames or ``rrmon.errors.RrmonError``
(which the command line turns into one line and exit code 3). Anything else — another
exception, a hang, a crash of the process — is a bug in how ``rrmon.sources.file`` guards
PyAV, and is written to ``--crashes`` for a regression test.

Two engines over the same target:

* ``atheris`` (default when installed): libFuzzer's mutator seeded with the corpus below,
  coverage-guided over rrmon's own Python code; stops at the first crash;
* ``random``: a self-contained mutator (bit flips, byte runs, cut, splice, insert,
  duplicate); keeps going after a crash and records each distinct one.

    python tools/fuzz_open.py --seconds 600                  # atheris if installed
    python tools/fuzz_open.py --engine random --seconds 600
    python tools/fuzz_open.py --replay crash-file            # one input, with traceback

Seeds are generated on the fly (no files shipped): a 64×48 H.264 MP4, an MPEG-4 Part 2
AVI and an MJPEG AVI of 12 frames each. A mutated input is written to a temporary file
whose suffix (``.mp4`` or ``.avi``) comes from the first seed byte kept, because format
probing looks at the name too.
"""

from __future__ import annotations

import argparse
import io
import os
import random
import sys
import tempfile
import time
import traceback
from pathlib import Path

import av
import numpy as np

FRAMES_TO_DECODE = 6
SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")
# sizes, counts and rates that parsers get wrong: zero, all ones, sign bits, one
INTERESTING = tuple(
    bytes.fromhex(h)
    for h in ("00", "ff", "7f", "80", "00000000", "ffffffff", "7fffffff", "00000001")
)


def _encode(codec: str, fmt: str, pix_fmt: str, n: int = 12, size=(64, 48)) -> bytes:
    buf = io.BytesIO()
    rng = np.random.default_rng(0)
    with av.open(buf, "w", format=fmt) as out:
        stream = out.add_stream(codec, rate=15)
        stream.width, stream.height = size
        stream.pix_fmt = pix_fmt
        if codec == "libx264":
            stream.options = {"preset": "ultrafast"}
        base = rng.integers(60, 200, (size[1], size[0], 3), dtype=np.uint8)
        for i in range(n):
            img = np.roll(base, i, axis=0)
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return buf.getvalue()


def seeds() -> list[tuple[str, bytes]]:
    """(suffix, bytes) of the valid seed videos."""
    return [
        (".mp4", _encode("libx264", "mp4", "yuv420p")),
        (".avi", _encode("mpeg4", "avi", "yuv420p")),
        (".avi", _encode("mjpeg", "avi", "yuvj420p")),
    ]


class Target:
    """Write bytes to a file, open it as a SOURCE and decode a few frames."""

    def __init__(self, workdir: Path) -> None:
        from rrmon.errors import RrmonError
        from rrmon.sources import open_source

        self.open_source = open_source
        self.expected = RrmonError
        self.workdir = workdir
        self.counts = {"ok": 0, "clean_error": 0}

    def __call__(self, data: bytes, suffix: str) -> None:
        path = self.workdir / f"input{suffix}"
        path.write_bytes(data)
        try:
            source = self.open_source(str(path))
            for i, frame in enumerate(source):
                frame.block_means("green", np.zeros((1, 2, 1), int), np.zeros((1, 1, 2), int))
                frame.brightness()
                if i + 1 >= FRAMES_TO_DECODE:
                    break
            # a fresh pass, as the engine's modality stage does
            source.first_frame(1).rgb()
        except self.expected:
            self.counts["clean_error"] += 1
            return
        self.counts["ok"] += 1


def _suffix_for(data: bytes) -> str:
    return SUFFIXES[data[0] % len(SUFFIXES)] if data else ".mp4"


def mutate(data: bytes, rng: random.Random, corpus: list[bytes]) -> bytes:
    """One to four random edits of ``data``."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not b:
            b = bytearray(rng.choice(corpus))
        op = rng.randrange(7)
        i = rng.randrange(len(b))
        if op == 0:  # bit flip
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:  # interesting bytes (sizes, counts, rates)
            val = rng.choice(INTERESTING)
            b[i : i + len(val)] = val
        elif op == 2:  # cut
            b = b[: rng.randrange(1, len(b) + 1)]
        elif op == 3:  # delete a run
            del b[i : i + rng.randint(1, 256)]
        elif op == 4:  # insert random bytes
            b[i:i] = rng.randbytes(rng.randint(1, 64))
        elif op == 5:  # splice with another seed
            other = rng.choice(corpus)
            j = rng.randrange(len(other))
            b[i:] = other[j : j + rng.randint(1, len(other))]
        else:  # random bytes over a run
            n = rng.randint(1, 32)
            b[i : i + n] = rng.randbytes(n)
    return bytes(b)


def run_random(target: Target, seconds: float, crashes: Path, seed: int) -> int:
    rng = random.Random(seed)
    corpus = [data for _, data in seeds()]
    suffix_of = {data: suffix for suffix, data in seeds()}
    found: dict[str, str] = {}
    execs, t_end = 0, time.monotonic() + seconds
    while time.monotonic() < t_end:
        base = rng.choice(corpus)
        data = mutate(base, rng, corpus)
        suffix = suffix_of.get(base, ".mp4") if rng.random() < 0.8 else rng.choice(SUFFIXES)
        try:
            target(data, suffix)
        except Exception as exc:  # anything but RrmonError is a finding
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            key = f"{type(exc).__name__} at {Path(tb.filename).name}:{tb.lineno}"
            if key not in found:
                crashes.mkdir(parents=True, exist_ok=True)
                name = crashes / f"crash-{len(found)}{suffix}"
                name.write_bytes(data)
                found[key] = str(name)
                print(f"CRASH {key}: {exc!r} → {name}", flush=True)
        execs += 1
        if execs % 500 == 0:
            print(f"#{execs} {target.counts} crashes={len(found)}", flush=True)
    print(f"DONE {execs} executions in {seconds:.0f} s; {target.counts}; crashes={len(found)}")
    for key, name in found.items():
        print(f"  {key}: {name}")
    return 1 if found else 0


def run_atheris(target: Target, seconds: float, crashes: Path, extra: list[str]) -> None:
    import atheris

    corpus_dir = Path(tempfile.mkdtemp(prefix="fuzz_open_corpus_"))
    for i, (suffix, data) in enumerate(seeds()):
        # the first byte picks the suffix; prefix one that maps to the seed's own
        (corpus_dir / f"seed{i}").write_bytes(bytes([SUFFIXES.index(suffix)]) + data)

    def one_input(data: bytes) -> None:
        target(data[1:], _suffix_for(data))

    crashes.mkdir(parents=True, exist_ok=True)
    argv = [
        sys.argv[0],
        str(corpus_dir),
        f"-max_total_time={int(seconds)}",
        "-timeout=20",
        "-rss_limit_mb=4096",
        "-print_final_stats=1",
        f"-artifact_prefix={crashes}/",
        *extra,
    ]
    atheris.Setup(argv, one_input)
    atheris.Fuzz()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--engine", choices=("atheris", "random"), default=None)
    ap.add_argument("--crashes", type=Path, default=Path("fuzz-crashes"))
    ap.add_argument("--seed", type=int, default=0, help="random engine only")
    ap.add_argument("--replay", type=Path, help="run one input file and show what it raises")
    args, extra = ap.parse_known_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import logging

    logging.disable(logging.WARNING)  # truncation warnings are expected by the thousand
    av.logging.set_level(None)
    workdir = Path(tempfile.mkdtemp(prefix="fuzz_open_"))
    if args.replay:
        data = args.replay.read_bytes()
        suffix = args.replay.suffix if args.replay.suffix in SUFFIXES else _suffix_for(data)
        if args.replay.suffix not in SUFFIXES:  # an atheris artifact: first byte = suffix
            data = data[1:]
        target = Target(workdir)
        target(data, suffix)
        print(target.counts)
        return 0
    engine = args.engine
    if engine is None:
        try:
            import atheris  # noqa: F401

            engine = "atheris"
        except ImportError:
            engine = "random"
    if engine == "atheris":
        import atheris

        with atheris.instrument_imports(include=["rrmon"]):
            import rrmon.sources  # noqa: F401
            import rrmon.sources.file  # noqa: F401
        run_atheris(Target(workdir), args.seconds, args.crashes, extra)
        return 0
    return run_random(Target(workdir), args.seconds, args.crashes, args.seed)


if __name__ == "__main__":
    sys.exit(main())
