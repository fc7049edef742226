#!/usr/bin/env python3
"""Forced alignment of the real-speech evaluation clips with pocketsphinx (BSD-2).

Reads `eval/real/clips.tsv` (name, audio path, transcript; tab-separated) and writes, for each
clip, `eval/real/<name>.phones.tsv` in the corpus's phone format (a `start_s end_s phone` header, then
one tab-separated line per phone: the 39 ARPAbet phones in lower case, `sil` for silence and
noise), which the evaluation reads like the corpus's own phone files.

Needs `pip install pocketsphinx==5.1.1` (it bundles the en-us acoustic model and dictionary), and
`sox` for clips that are not 16 kHz mono WAV (pocketsphinx's raw 16 kHz files, 8 kHz codec2
examples, 48 kHz ALSA samples): those are converted to 16 kHz for the aligner only; the
evaluation reads the original file.
Usage: python3 tools/align/align.py [eval/real]
"""
import os
import subprocess
import sys
import wave

from pocketsphinx import Decoder


def read_pcm16(path):
    """16 kHz mono 16-bit PCM of a clip: `.raw` files are pocketsphinx's headerless 16 kHz
    little-endian 16-bit mono; other rates and formats go through sox."""
    if path.endswith(".raw"):
        with open(path, "rb") as f:
            return f.read()
    try:
        with wave.open(path, "rb") as w:
            if w.getnchannels() == 1 and w.getsampwidth() == 2 and w.getframerate() == 16000:
                return w.readframes(w.getnframes())
    except wave.Error:
        pass  # e.g. an A-law WAV: sox reads it
    return subprocess.run(
        ["sox", "-D", path, "-t", "raw", "-r", "16000", "-e", "signed", "-b", "16", "-c", "1", "-"],
        capture_output=True, check=True).stdout


def align(pcm, text):
    d = Decoder(samprate=16000, bestpath=False)
    d.set_align_text(text)
    d.start_utt()
    d.process_raw(pcm, full_utt=True)
    d.end_utt()
    d.set_alignment()
    d.start_utt()
    d.process_raw(pcm, full_utt=True)
    d.end_utt()
    out = []
    for word in d.get_alignment():
        for ph in word:
            name = ph.name.upper()
            if name.startswith("+") or name in ("SIL", "<SIL>"):
                name = "SIL"
            name = name.lower()
            start = ph.start / 100.0
            end = (ph.start + ph.duration) / 100.0
            out.append((start, end, name))
    return out


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else "eval/real"
    with open(os.path.join(root, "clips.tsv")) as f:
        rows = [l.rstrip("\n").split("\t") for l in f if l.strip() and not l.startswith("#")]
    for name, path, text in rows:
        if not os.path.exists(path):
            print(f"skip {name}: {path} is not installed", file=sys.stderr)
            continue
        phones = align(read_pcm16(path), text)
        with open(os.path.join(root, f"{name}.phones.tsv"), "w") as f:
            f.write("start_s\tend_s\tphone\n")
            for s, e, p in phones:
                f.write(f"{s:.2f}\t{e:.2f}\t{p}\n")
        print(f"{name}: {len(phones)} phones, {phones[-1][1]:.2f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
