#!/usr/bin/env python3
"""Ten 51 s mono 16-bit WAV files at 22.05 kHz for the batch-bake benchmark (docs/benchmarks.md,
*Batch bakes*): the demo line repeated at seeded random gains with random pauses, resampled by FFT.

    python3 tools/make_batch_lines.py OUT_DIR        # numpy only
"""
import sys
import wave
from pathlib import Path

import numpy as np

RATE, SECONDS, FILES = 22_050, 51.0, 10


def main() -> None:
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    root = Path(__file__).resolve().parent.parent
    with wave.open(str(root / "assets/voice/demo.wav")) as w:
        assert w.getsampwidth() == 2 and w.getnchannels() == 1
        rate = w.getframerate()
        demo = np.frombuffer(w.readframes(w.getnframes()), dtype=np.int16).astype(np.float64) / 32768.0
    rng = np.random.default_rng(2026)
    for k in range(FILES):
        parts, n = [], 0
        while n < SECONDS * rate:
            pause = np.zeros(int(rng.uniform(0.2, 1.5) * rate))
            line = demo * rng.uniform(0.25, 1.0)
            parts += [pause, line]
            n += len(pause) + len(line)
        x = np.concatenate(parts)[: int(SECONDS * rate)]
        m = int(round(len(x) * RATE / rate))
        spectrum = np.fft.rfft(x)
        y = np.fft.irfft(spectrum, m) * m / len(x)
        pcm = np.clip(np.round(y * 32767.0), -32768, 32767).astype(np.int16)
        with wave.open(str(out / f"line{k:02d}.wav"), "wb") as o:
            o.setnchannels(1)
            o.setsampwidth(2)
            o.setframerate(RATE)
            o.writeframes(pcm.tobytes())
    print(f"{FILES} files of {SECONDS} s at {RATE} Hz in {out}")


if __name__ == "__main__":
    main()
