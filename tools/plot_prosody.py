#!/usr/bin/env python3
"""Plots the prosody of a voice line: energy with the frames taken for speech, pitch, the nod
(with the turn and tilt) and the brow raise (docs/guide.md, "Life from the voice").

Input: the TSV written by
    cargo run --release -p voca-core --example prosody -- LINE.wav > LINE.prosody.tsv
(with the nod of the line streamed 0.3 s and 73 ms behind the sound, drawn dashed).
Output: a PNG with four panels on one time axis; with --phones, the phone labels of a
`start_s end_s phone` file (assets/voice/demo.phones.tsv) along the top.

    python3 tools/plot_prosody.py LINE.prosody.tsv OUT.png [--phones PHONES.tsv] [--title TEXT]
"""
import argparse
import csv
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def spans(t, flags):
    """(start, end) of each run of true flags."""
    out, start = [], None
    for x, f in zip(t, flags):
        if f and start is None:
            start = x
        if not f and start is not None:
            out.append((start, x))
            start = None
    if start is not None:
        out.append((start, t[-1]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tsv")
    ap.add_argument("png")
    ap.add_argument("--phones")
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    with open(a.tsv) as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    col = lambda k: [float(r[k]) for r in rows]  # noqa: E731
    t, energy, f0, speech = col("time_s"), col("energy_db"), col("f0_hz"), [r["speech"] == "1" for r in rows]
    deg = lambda k: [math.degrees(x) for x in col(k)]  # noqa: E731
    nod, yaw, roll, brow = deg("nod"), deg("yaw"), deg("roll"), col("brow")
    fig, ax = plt.subplots(4, 1, figsize=(11, 7.5), sharex=True, gridspec_kw={"height_ratios": [1.2, 1, 1.2, 1]})
    for x in ax:
        for s, e in spans(t, speech):
            x.axvspan(s, e, color="#dde8f5", lw=0)
    ax[0].plot(t, energy, color="#333")
    ax[0].set_ylabel("energy (dBFS)")
    ax[0].set_ylim(max(min(energy), -80) - 2, max(energy) + 4)
    if a.phones:
        with open(a.phones) as f:
            for line in f:
                p = line.split()
                if len(p) == 3 and p[0] != "start_s" and p[2] not in ("sil", "sp"):
                    ax[0].text((float(p[0]) + float(p[1])) / 2, max(energy) + 1, p[2], ha="center", fontsize=7, color="#555")
    voiced = [(x, y) for x, y in zip(t, f0) if y > 0]
    ax[1].plot([x for x, _ in voiced], [y for _, y in voiced], ".", ms=2.5, color="#b5562a")
    ax[1].set_ylabel("pitch (Hz)")
    ax[2].plot(t, nod, color="#1f5fa8", label="nod")
    ax[2].plot(t, yaw, color="#6aa84f", lw=1, label="turn")
    ax[2].plot(t, roll, color="#a64d79", lw=1, label="tilt")
    # the same line streamed (the example writes these columns too)
    for key, colour, label in (("nod_stream_300ms", "#1f5fa8", "nod, streamed 0.3 s behind"), ("nod_stream_89ms", "#e69138", "nod, streamed 89 ms behind")):
        if rows and key in rows[0]:
            ax[2].plot(t, deg(key), color=colour, lw=1.2, ls="--", label=label)
    ax[2].set_ylabel("head (°)")
    ax[2].legend(loc="upper right", fontsize=7, ncol=5)
    ax[3].plot(t, brow, color="#7f6000")
    ax[3].set_ylabel("brow raise")
    ax[3].set_ylim(-0.02, 1.0)
    ax[3].set_xlabel("time (s)")
    peaks = [x for i, x in enumerate(t) if 0 < i < len(t) - 1 and nod[i] > 0 and nod[i] >= nod[i - 1] and nod[i] > nod[i + 1]]
    for x in ax[2:]:
        for p in peaks:
            x.axvline(p, color="#999", lw=0.6, ls=":")
    ax[0].set_title(a.title or "prosody (shaded: frames taken for speech)")
    fig.tight_layout()
    fig.savefig(a.png, dpi=110)


if __name__ == "__main__":
    main()
