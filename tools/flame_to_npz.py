#!/usr/bin/env python3
"""Convert a FLAME model pickle into the .npz that `voca` loads (`HeadModel::load`).

FLAME (https://flame.is.tue.mpg.de) cannot be shipped with this project; register there,
download `generic_model.pkl` (FLAME 2020) or `flame2023_Open.pkl`, and run

    pip install numpy scipy chumpy      # chumpy only for the 2020 pickles
    python3 tools/flame_to_npz.py generic_model.pkl flame.npz [--landmarks lm.json]
    cargo run -p voca-cli -- info flame.npz

The pickle is unpickled here, on your machine, from the file you downloaded. The output
holds plain arrays named as in FLAME:
  v_template [5023,3]  f [9976,3]  shapedirs [5023,3,300]  exprdirs [5023,3,100]
  posedirs [5023,3,36]  J_regressor [5,5023]  weights [5023,5]  kintree_table [2,5]
and, with --landmarks, `landmarks.json` ({"lip_upper_inner": 3547, ...}: vertex indices for
the names in voca::head::REQUIRED_LANDMARKS, picked on your copy of the mesh).
"""
import argparse
import io
import json
import pickle
import zipfile

import numpy as np


def dense(a):
    """chumpy arrays and scipy sparse matrices to plain float64 arrays."""
    if hasattr(a, "toarray"):
        a = a.toarray()
    if hasattr(a, "r"):
        a = a.r
    return np.asarray(a)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pickle")
    ap.add_argument("out")
    ap.add_argument("--num-shape", type=int, default=300, help="shape components (FLAME: 300)")
    ap.add_argument("--landmarks", help="JSON map of landmark name to vertex index")
    args = ap.parse_args()
    with open(args.pickle, "rb") as f:
        flame = pickle.load(f, encoding="latin1")
    dirs = dense(flame["shapedirs"])
    arrays = {
        "v_template": dense(flame["v_template"]).astype(np.float32),
        "f": dense(flame["f"]).astype(np.int64),
        "shapedirs": dirs[:, :, : args.num_shape].astype(np.float32),
        "exprdirs": dirs[:, :, args.num_shape :].astype(np.float32),
        "posedirs": dense(flame["posedirs"]).astype(np.float32),
        "J_regressor": dense(flame["J_regressor"]).astype(np.float32),
        "weights": dense(flame["weights"]).astype(np.float32),
        "kintree_table": dense(flame["kintree_table"]).astype(np.int64),
    }
    with zipfile.ZipFile(args.out, "w", zipfile.ZIP_DEFLATED) as z:
        for name, a in arrays.items():
            buf = io.BytesIO()
            np.save(buf, np.ascontiguousarray(a))
            z.writestr(name + ".npy", buf.getvalue())
        if args.landmarks:
            with open(args.landmarks) as f:
                z.writestr("landmarks.json", json.dumps(json.load(f), sort_keys=True))
    print(f"wrote {args.out}: {arrays['v_template'].shape[0]} vertices, "
          f"{arrays['shapedirs'].shape[2]} shape and {arrays['exprdirs'].shape[2]} expression components")


if __name__ == "__main__":
    main()
