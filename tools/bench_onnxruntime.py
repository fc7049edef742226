#!/usr/bin/env python3
"""Times the shipped Whisper encoder (assets/encoders/whisper-tiny.en.onnx) in onnxruntime on one
thread, on log-mel inputs of the lengths the core's bench gives tract, so the two can be read
side by side (docs/benchmarks.md, "Whisper encoder: tract beside onnxruntime").

    python3 tools/bench_onnxruntime.py [ENCODER.onnx] [--seconds 1,5,30] [--budget 3]

Prints one line per length: `onnxruntime <seconds> s: <median ms> ms, <x> × real time`.
The input is the same deterministic log-mel-like array the bench feeds (values in Whisper's
range); the encoder's speed does not depend on the values. Needs `pip install onnxruntime numpy`.
"""
import argparse
import statistics
import time

import numpy as np
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("encoder", nargs="?", default="assets/encoders/whisper-tiny.en.onnx")
    ap.add_argument("--seconds", default="1,5,30")
    ap.add_argument("--budget", type=float, default=3.0, help="seconds of timed runs per length")
    a = ap.parse_args()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(a.encoder, opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    rng = np.random.default_rng(7)
    for secs in [float(s) for s in a.seconds.split(",")]:
        # Whisper's log-mel: 100 frames a second, at most 3000 (30 s) per run
        frames = min(int(round(secs * 100)), 2998)
        mel = (rng.standard_normal((1, 80, frames)) * 0.3 - 0.2).astype(np.float32)
        sess.run(None, {name: mel})  # warm-up
        times = []
        start = time.perf_counter()
        while len(times) < 5 or (time.perf_counter() - start < a.budget and len(times) < 200):
            t = time.perf_counter()
            sess.run(None, {name: mel})
            times.append(time.perf_counter() - t)
        ms = statistics.median(times) * 1e3
        print(f"onnxruntime {secs:g} s: {ms:.2f} ms, {secs / (ms / 1e3):.0f} × real time (encoder alone, [1, 80, {frames}], 1 thread)")


if __name__ == "__main__":
    main()
