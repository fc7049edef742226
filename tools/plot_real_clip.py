#!/usr/bin/env python3
"""Plots a bake of a real recording against its forced-aligned phones (docs/model.md).

    voca bake CLIP.wav -o CLIP.npy
    python3 tools/plot_real_clip.py CLIP.npy eval/real/NAME.phones.tsv OUT.png [--title T]

Panels: the inner-lip gap with the /p b m/ intervals shaded and the closure threshold (25 % of
the clip's 95th-percentile gap), and the mouth width, both in mm at 60 fps, with the phone
labels on the time axis. Landmarks are the default head's (`voca info assets/heads/default.vhead`).
"""
import argparse
import csv
import json
import subprocess

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("npy")
    ap.add_argument("phones")
    ap.add_argument("png")
    ap.add_argument("--title", default="")
    ap.add_argument("--head", default="assets/heads/default.vhead")
    ap.add_argument("--voca", default="voca")
    a = ap.parse_args()
    info = json.loads(subprocess.run([a.voca, "info", a.head, "--json"], capture_output=True, check=True, text=True).stdout)
    lm = info["landmarks"]
    v = np.load(a.npy)
    gap = 1e3 * np.linalg.norm(v[:, lm["lip_upper_inner"]] - v[:, lm["lip_lower_inner"]], axis=1)
    width = 1e3 * np.linalg.norm(v[:, lm["mouth_corner_left"]] - v[:, lm["mouth_corner_right"]], axis=1)
    t = np.arange(len(gap)) / 60.0
    with open(a.phones) as f:
        rows = [r for r in csv.reader(f, delimiter="\t")][1:]
    phones = [(float(s), float(e), p) for s, e, p in rows]
    fig, ax = plt.subplots(2, 1, figsize=(12, 5), sharex=True)
    for s, e, p in phones:
        if p in ("p", "b", "m"):
            for x in ax:
                x.axvspan(s, e, color="tab:red", alpha=0.15, lw=0)
        if p != "sil":
            ax[1].text(0.5 * (s + e), width.min() - 1.5, p, ha="center", va="top", fontsize=7)
    ax[0].plot(t, gap, color="k", lw=1.2)
    ax[0].axhline(0.25 * np.percentile(gap, 95), color="tab:red", ls="--", lw=0.8, label="closure threshold")
    ax[0].set_ylabel("lip gap (mm)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, width, color="tab:blue", lw=1.2)
    ax[1].set_ylabel("mouth width (mm)")
    ax[1].set_ylim(width.min() - 4, width.max() + 1)
    ax[1].set_xlabel("time (s); shaded: /p b m/")
    ax[0].set_title(a.title)
    fig.tight_layout()
    fig.savefig(a.png, dpi=110)


if __name__ == "__main__":
    main()
