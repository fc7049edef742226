#!/usr/bin/env python3
"""Plots the inner-lip gap of one utterance in every style (docs/corpus.md).

Input: the CSV and phone file written by
    voca-corpus lipcurve --corpus DIR --utt ID --out CURVE.csv
(CURVE.phones.tsv sits next to the CSV). Output: a PNG with one panel per style, the phone
labels on the time axis and the /p b m/ intervals shaded.

    python3 tools/plot_lipcurve.py CURVE.csv OUT.png [--title TEXT]
"""
import argparse
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

OPEN = {"aa", "ae", "ah", "ao", "aw", "ay"}
BILABIAL = {"p", "b", "m"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csv")
    ap.add_argument("png")
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    with open(a.csv) as f:
        rows = list(csv.reader(f))
    styles = rows[0][1:]
    t = [float(r[0]) for r in rows[1:]]
    cols = [[float(r[i + 1]) for r in rows[1:]] for i in range(len(styles))]
    phones = []
    with open(a.csv[: -len(".csv")] + ".phones.tsv") as f:
        for line in f:
            p = line.split()
            if len(p) == 3 and p[0] != "start_s":
                phones.append((float(p[0]), float(p[1]), p[2]))
    top = max(max(c) for c in cols) * 1.08
    fig, axes = plt.subplots(len(styles), 1, figsize=(12, 1.55 * len(styles) + 0.9), sharex=True)
    for ax, name, g in zip(axes, styles, cols):
        for s, e, p in phones:
            if p in BILABIAL:
                ax.axvspan(s, e, color="tab:red", alpha=0.18, lw=0)
            elif p in OPEN:
                ax.axvspan(s, e, color="tab:green", alpha=0.08, lw=0)
            ax.axvline(s, color="0.85", lw=0.5, zorder=0)
        ax.plot(t, g, color="tab:blue", lw=1.4)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylim(-0.5, top)
        ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(axis="y", color="0.9", lw=0.5)
    ax = axes[-1]
    ax.set_xlim(0, t[-1])
    ax.set_xlabel("time (s); phone labels at the bottom, /p b m/ shaded red, open vowels green; lip gap in mm", fontsize=9)
    sec = ax.secondary_xaxis("bottom")
    sec.set_xticks([(s + e) / 2 for s, e, _ in phones])
    sec.set_xticklabels([p for _, _, p in phones], fontsize=8)
    sec.spines["bottom"].set_position(("outward", 28))
    for lab, (_, _, p) in zip(sec.get_xticklabels(), phones):
        if p in BILABIAL:
            lab.set_color("tab:red")
            lab.set_fontweight("bold")
    fig.suptitle(a.title or "inner-lip gap (mm) per style", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(a.png, dpi=110)


if __name__ == "__main__":
    main()
