#!/usr/bin/env python3
"""Check the converted MediaPipe models against the TFLite reference: the original .tflite
files run by LiteRT (ai-edge-litert) and the .onnx files run by ONNX Runtime, on the same
inputs; every output must agree within --tolerance (1e-3).

    python scripts/check_mediapipe.py --dir DIR [--json OUT]

With --json, writes the inputs and the reference outputs of one case per model, so the Rust
side can check ort against LiteRT on exactly these numbers.
"""

import argparse
import json
import os
import sys

import numpy as np


def cases(shape, seed):
    rng = np.random.default_rng(seed)
    h, w = shape[1], shape[2]
    yield "uniform noise", rng.uniform(0, 1, shape).astype(np.float32)
    # A smooth image: a bright disc on a gradient, closer to a photograph than noise.
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    img = np.stack([xx, yy, 0.5 * (xx + yy)], axis=-1)
    disc = ((xx - 0.5) ** 2 + (yy - 0.55) ** 2) < 0.06
    img[disc] = [0.87, 0.67, 0.55]
    yield "gradient and disc", img[None].astype(np.float32)
    yield "black", np.zeros(shape, np.float32)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", required=True)
    ap.add_argument("--tolerance", type=float, default=1e-3)
    ap.add_argument("--json", help="write one case's input and LiteRT outputs per model")
    args = ap.parse_args()
    from ai_edge_litert.interpreter import Interpreter, OpResolverType
    import onnxruntime as ort

    worst = 0.0
    dump = {}
    for base in ["palm_detection_full", "hand_landmark_full"]:
        # LiteRT's own kernels (no XNNPACK delegate), one thread: the plain reference.
        tfl = Interpreter(model_path=os.path.join(args.dir, base + ".tflite"), num_threads=1,
                          experimental_op_resolver_type=OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES)
        tfl.allocate_tensors()
        inp = tfl.get_input_details()[0]
        outs = sorted(tfl.get_output_details(), key=lambda d: d["name"])
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        session = ort.InferenceSession(os.path.join(args.dir, base + ".onnx"), options,
                                       providers=["CPUExecutionProvider"])
        onnx_in = session.get_inputs()[0]
        onnx_outs = {o.name: o for o in session.get_outputs()}
        for k, (what, x) in enumerate(cases(list(inp["shape"]), 7)):
            tfl.set_tensor(inp["index"], x)
            tfl.invoke()
            feed = x if list(onnx_in.shape)[-1] == x.shape[-1] else np.transpose(x, (0, 3, 1, 2))
            got = dict(zip(onnx_outs, session.run(None, {onnx_in.name: feed})))
            for d in outs:
                ref = tfl.get_tensor(d["index"])
                name = d["name"]
                if name not in got:
                    sys.exit(f"{base}.onnx: no output {name!r} (has {sorted(got)})")
                diff = float(np.abs(got[name].reshape(ref.shape) - ref).max())
                worst = max(worst, diff)
                status = "ok" if diff <= args.tolerance else "MISMATCH"
                print(f"{base} {what:18} {name:10} {str(ref.shape):14} max |onnx - tflite| = {diff:.2e} {status}")
                if diff > args.tolerance:
                    sys.exit(f"{base}.onnx: output {name} differs from TFLite by {diff} on {what}")
            if k == 1:
                dump[base] = {
                    "input_shape": list(x.shape),
                    "input": x.ravel().tolist(),
                    "outputs": {d["name"]: tfl.get_tensor(d["index"]).ravel().tolist() for d in outs},
                }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dump, f)
    print(f"all outputs within {args.tolerance} (worst {worst:.2e})")


if __name__ == "__main__":
    main()
