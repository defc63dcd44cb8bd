#!/usr/bin/env python3
"""Train the static-gesture classifier (the paper's MLP over landmark features) and export it
to ONNX for the hand agent (which runs it with ONNX Runtime through ort).

Data: `deixis gesture data` (the participant's hand model posed for every static gesture, with
the fused landmarks' noise and one camera's 2D detection): a CSV of a label and 140 features (world
and image keypoints and scores) per hand. 20% of the hands are
held out; the held-out accuracy is written beside the model.

    python scripts/train_gesture.py --data hands.csv --out models/gesture_static.onnx

Deterministic: numpy with a fixed seed, float64 training, one thread of BLAS is not needed
(the result depends only on the data and the seed).
"""

import argparse

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from gesture_training import load_csv, onnx_gap, per_class_accuracy, split, write_report


def load(path):
    return load_csv(path)


def forward(params, x):
    h = x
    acts = [h]
    for k, (w, b) in enumerate(params):
        h = h @ w + b
        if k < len(params) - 1:
            h = np.maximum(h, 0.0)
        acts.append(h)
    z = h - h.max(axis=1, keepdims=True)
    p = np.exp(z)
    p /= p.sum(axis=1, keepdims=True)
    return p, acts


def train(x, y, classes, hidden, epochs, seed, lr=2e-3, l2=1e-4, batch=256):
    rng = np.random.default_rng(seed)
    sizes = [x.shape[1], *hidden, classes]
    params = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        params.append([rng.normal(0, np.sqrt(2.0 / a), (a, b)), np.zeros(b)])
    m = [[np.zeros_like(w), np.zeros_like(b)] for w, b in params]
    v = [[np.zeros_like(w), np.zeros_like(b)] for w, b in params]
    onehot = np.eye(classes)[y]
    step = 0
    for epoch in range(epochs):
        order = rng.permutation(len(x))
        for start in range(0, len(x), batch):
            idx = order[start:start + batch]
            p, acts = forward(params, x[idx])
            grad = (p - onehot[idx]) / len(idx)
            step += 1
            for k in range(len(params) - 1, -1, -1):
                w, b = params[k]
                gw = acts[k].T @ grad + l2 * w
                gb = grad.sum(axis=0)
                if k > 0:
                    grad = (grad @ w.T) * (acts[k] > 0)
                for j, g in enumerate((gw, gb)):
                    m[k][j] = 0.9 * m[k][j] + 0.1 * g
                    v[k][j] = 0.999 * v[k][j] + 0.001 * g * g
                    mh = m[k][j] / (1 - 0.9 ** step)
                    vh = v[k][j] / (1 - 0.999 ** step)
                    params[k][j] = params[k][j] - lr * mh / (np.sqrt(vh) + 1e-8)
        if epoch == epochs * 2 // 3:
            lr *= 0.3
    return params


def export(params, mean, std, labels, path, metadata):
    # Fold the standardisation into the first layer: (x - mean) / std @ W + b.
    w0, b0 = params[0]
    w0f = w0 / std[:, None]
    b0f = b0 - (mean / std) @ w0
    layers = [(w0f, b0f)] + [(w, b) for w, b in params[1:]]
    nodes, inits = [], []
    prev = "features"
    for k, (w, b) in enumerate(layers):
        inits.append(numpy_helper.from_array(w.astype(np.float32), f"w{k}"))
        inits.append(numpy_helper.from_array(b.astype(np.float32), f"b{k}"))
        out = f"h{k}"
        nodes.append(helper.make_node("Gemm", [prev, f"w{k}", f"b{k}"], [out]))
        prev = out
        if k < len(layers) - 1:
            nodes.append(helper.make_node("Relu", [out], [f"r{k}"]))
            prev = f"r{k}"
    nodes.append(helper.make_node("Softmax", [prev], ["probabilities"], axis=1))
    graph = helper.make_graph(
        nodes,
        "gesture_static",
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, ["N", w0.shape[0]])],
        [helper.make_tensor_value_info("probabilities", TensorProto.FLOAT, ["N", len(labels)])],
        inits,
    )
    model = helper.make_model(
        graph, producer_name="deixis train_gesture.py", opset_imports=[helper.make_opsetid("", 17)]
    )
    model.ir_version = 9
    helper.set_model_props(model, {"labels": ",".join(labels), **metadata})
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return layers


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="CSV from `deixis gesture data`")
    ap.add_argument("--out", required=True, help="ONNX file to write")
    ap.add_argument("--report", help="JSON report (default: beside --out)")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--hidden", default="64,64")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    names, x = load(args.data)
    labels, y, train_idx, test_idx = split(names, len(x), args.seed)
    mean = x[train_idx].mean(axis=0)
    std = x[train_idx].std(axis=0) + 1e-6
    xs = (x - mean) / std
    hidden = [int(h) for h in args.hidden.split(",") if h]
    params = train(xs[train_idx], y[train_idx], len(labels), hidden, args.epochs, args.seed)
    p, _ = forward(params, xs[test_idx])
    predicted = p.argmax(axis=1)
    truth = y[test_idx]
    accuracy = float((predicted == truth).mean())
    per_class = per_class_accuracy(labels, predicted, truth)
    confusion = [[int(((truth == a) & (predicted == b)).sum()) for b in range(len(labels))]
                 for a in range(len(labels))]
    metadata = {"held_out_accuracy": f"{accuracy:.4f}", "features": str(x.shape[1])}
    layers = export(params, mean, std, labels, args.out, metadata)

    # The exported graph must compute what was evaluated (float32 vs float64 aside).
    gap = onnx_gap(args.out, "features", x[test_idx], p)
    report = {
        "model": args.out,
        "data": args.data,
        "hands": len(x),
        "held_out": len(test_idx),
        "held_out_accuracy": accuracy,
        "per_class": per_class,
        "labels": labels,
        "confusion": confusion,
        "hidden": hidden,
        "epochs": args.epochs,
        "seed": args.seed,
        "onnxruntime_max_gap": gap,
        "parameters": int(sum(w.size + b.size for w, b in layers)),
    }
    write_report(args.out, report, args.report)
    print(f"{args.out}: held-out accuracy {accuracy:.4f} over {len(test_idx)} hands "
          f"({', '.join(f'{k} {v:.3f}' for k, v in per_class.items())})")


if __name__ == "__main__":
    main()
