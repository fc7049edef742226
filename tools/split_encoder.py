#!/usr/bin/env python3
"""Splits the shipped Whisper encoder into the two halves its asset crates carry.

The encoder (assets/encoders/whisper-tiny.en.onnx, f16, 16.4 MB) is larger than one crate may be
in the public registry (10 MB), so crates/voca-whisper-tiny-en-part{1,2} each carry half of its
bytes and `voca_assets::whisper_tiny_en()` joins them. Run this after `voca whisper-convert`
writes a new encoder; a voca-assets test checks that the halves join to the file.
"""
import pathlib

root = pathlib.Path(__file__).resolve().parent.parent
data = (root / "assets/encoders/whisper-tiny.en.onnx").read_bytes()
half = len(data) // 2
for i, part in enumerate((data[:half], data[half:]), start=1):
    out = root / f"crates/voca-whisper-tiny-en-part{i}/whisper-tiny.en.onnx.part{i}"
    out.write_bytes(part)
    print(f"{out.relative_to(root)}: {len(part)} bytes")
