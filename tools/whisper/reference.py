"""Reference Whisper encoder features for the conversion check.

For every `chunk_*.audio.npy` (float32 16 kHz samples, cut by the project's chunk policy) in
DIR, writes `chunk_*.ref_mel.npy` (faster-whisper's log-mel front end, [80, M]) and
`chunk_*.ref_features.npy` (CTranslate2's Whisper encoder, [T, 384]) computed from the
CTranslate2 model in MODEL_DIR. Independent of the project's code: numpy and ctranslate2 only.

usage: python reference.py DIR MODEL_DIR FASTER_WHISPER_DIR
"""
import glob
import importlib.util
import os
import sys

import ctranslate2
import numpy as np


def main():
    work, model_dir, fw_dir = sys.argv[1:4]
    spec = importlib.util.spec_from_file_location("feature_extractor", os.path.join(fw_dir, "faster_whisper", "feature_extractor.py"))
    fe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fe)
    extractor = fe.FeatureExtractor()
    model = ctranslate2.models.Whisper(model_dir, device="cpu", compute_type="float32")
    paths = sorted(glob.glob(os.path.join(work, "chunk_*.audio.npy")))
    if not paths:
        sys.exit(f"no chunk_*.audio.npy in {work}")
    for p in paths:
        audio = np.load(p).astype(np.float32)
        mel = extractor(audio, padding=160).astype(np.float32)  # faster-whisper's default padding
        out = model.encode(ctranslate2.StorageView.from_array(mel[None]), to_cpu=True)
        feats = np.array(out)[0].astype(np.float32)
        base = p[: -len(".audio.npy")]
        np.save(base + ".ref_mel.npy", mel)
        np.save(base + ".ref_features.npy", feats)
        print(f"{os.path.basename(base)}: {len(audio)} samples, mel {mel.shape}, features {feats.shape}")


if __name__ == "__main__":
    main()
