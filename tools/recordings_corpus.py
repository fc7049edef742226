"""A distillation corpus of real recordings outside the evaluation set (audio only, no phones or
teacher curves): what `voca-train distil` reads beside the synthetic corpora, the teacher giving
the codes (docs/model.md, *The live model*).

    python3 tools/recordings_corpus.py TEMPLATE_CORPUS OUT [COPIES]     # standard library only

TEMPLATE_CORPUS is a `voca-corpus generate` folder whose manifest lends its head, ARKit names
and styles. The recordings are the Debian packages' clips that `eval/real/clips.tsv` leaves out
(codec2-examples, LGPL-2.1: ve9qrp, vk2tpm_004, david4, vk5qi, hts2a; pocketsphinx-testdata,
BSD-2: numbers.raw, tidigits/dhd.2934z.raw), cut into pieces of at most 8 s; never a clip of the
evaluation set or a codec-processed copy of one (f2400, m2400, all). Each piece is written COPIES
times (default 6) under its own id, so that each copy gets its own augmentation in training.
"""
import json
import sys
import wave
from pathlib import Path

CODEC2 = "/usr/share/codec2/wav"
SPHINX = "/usr/share/pocketsphinx/test/data"
SOURCES = [
    ("ve9qrp", f"{CODEC2}/ve9qrp.wav"),
    ("vk2tpm", f"{CODEC2}/vk2tpm_004.wav"),
    ("david4", f"{CODEC2}/david4.wav"),
    ("vk5qi", f"{CODEC2}/vk5qi.wav"),
    ("hts2a", f"{CODEC2}/hts2a.wav"),
    ("numbers", f"{SPHINX}/numbers.raw"),  # 16 kHz 16-bit mono, headerless
    ("tidigits", f"{SPHINX}/tidigits/dhd.2934z.raw"),
]
PIECE_SECONDS = 8


def pcm16(path):
    """(rate, little-endian 16-bit mono bytes) of a WAV or of a headerless 16 kHz .raw file."""
    if path.endswith(".raw"):
        return 16_000, Path(path).read_bytes()
    with wave.open(path) as w:
        assert w.getsampwidth() == 2 and w.getnchannels() == 1, path
        return w.getframerate(), w.readframes(w.getnframes())


def main():
    template, out = Path(sys.argv[1]), Path(sys.argv[2])
    copies = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    manifest = json.loads((template / "manifest.json").read_text())
    (out / "audio").mkdir(parents=True, exist_ok=True)
    (out / "phones").mkdir(exist_ok=True)
    utterances, seconds = [], 0.0
    for name, path in SOURCES:
        rate, data = pcm16(path)
        n, piece = len(data) // 2, PIECE_SECONDS * rate
        for k, start in enumerate(range(0, n, piece)):
            seg = data[2 * start : 2 * min(n, start + piece)]
            if len(seg) // 2 < rate:  # a tail under 1 s is left out
                continue
            duration = len(seg) // 2 / rate
            seconds += duration
            for c in range(copies):
                uid = f"r-{name}-{k:02d}-{c}"
                with wave.open(str(out / "audio" / f"{uid}.wav"), "wb") as o:
                    o.setnchannels(1)
                    o.setsampwidth(2)
                    o.setframerate(rate)
                    o.writeframes(seg)
                (out / "phones" / f"{uid}.tsv").write_text("")
                utterances.append(
                    {
                        "id": uid,
                        "text": "",
                        "voice": f"recording-{name}",
                        "engine": "recording",
                        "engine_voice": "",
                        "language": "en",
                        "speaker": f"recording-{name}",
                        "rate": 1.0,
                        "pitch": 1.0,
                        "split": "train",
                        "duration_s": duration,
                        # 60 fps frames as the trainer counts them (round half away from zero)
                        "frames": max(1, int(60 * duration + 0.5)),
                        "audio": f"audio/{uid}.wav",
                        "phones": f"phones/{uid}.tsv",
                        "styles": [],
                    }
                )
    manifest.update(seed=0, utterances=utterances, failed=[], splits={k: [] for k in manifest["splits"]})
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    print(f"{out}: {len(utterances)} utterances, {seconds:.1f} s of recordings, {copies} copies each")


if __name__ == "__main__":
    main()
