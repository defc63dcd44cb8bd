#!/usr/bin/env python3
"""Train the dynamic-gesture classifier (a recurrent network over a window of landmark
features, as in the paper) and export it to ONNX for the hand agent.

Data: `deixis gesture motions` (the participant's hand model moving through GestureInstruct's
dynamic gestures, and held still): a CSV of a label and 16 frames x 80 features per window.
20% of the windows are held out; the held-out accuracy is written beside the model.

    python scripts/train_motion.py --data motions.csv --out models/gesture_dynamic.onnx

The network is an Elman RNN (tanh, 64 units) whose last state feeds a softmax layer, trained
with backpropagation through time in numpy (seeded: the same data gives the same model), and
exported with ONNX's RNN operator.
"""

import argparse

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from gesture_training import load_csv, onnx_gap, per_class_accuracy, split, write_report

WINDOW = 16


def load(path):
    def windows(header):
        if (len(header) - 1) % WINDOW:
            return f"expected 'label' and {WINDOW} frames of features"
        return None

    labels, rows = load_csv(path, windows)
    return labels, rows.reshape(len(rows), WINDOW, rows.shape[1] // WINDOW)


def forward(p, x):
    wx, wh, b, wo, bo = p
    h = np.zeros((x.shape[0], wh.shape[0]))
    hs = [h]
    for t in range(x.shape[1]):
        h = np.tanh(x[:, t] @ wx + h @ wh + b)
        hs.append(h)
    z = h @ wo + bo
    z -= z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True), hs


def train(x, y, classes, hidden, epochs, seed, lr=3e-3, batch=128, clip=5.0):
    rng = np.random.default_rng(seed)
    d = x.shape[2]
    p = [rng.normal(0, 1 / np.sqrt(d), (d, hidden)), np.eye(hidden) * 0.5 +
         rng.normal(0, 0.05, (hidden, hidden)), np.zeros(hidden),
         rng.normal(0, 1 / np.sqrt(hidden), (hidden, classes)), np.zeros(classes)]
    m = [np.zeros_like(a) for a in p]
    v = [np.zeros_like(a) for a in p]
    onehot = np.eye(classes)[y]
    step = 0
    for epoch in range(epochs):
        order = rng.permutation(len(x))
        for start in range(0, len(x), batch):
            idx = order[start:start + batch]
            xb = x[idx]
            probs, hs = forward(p, xb)
            g = (probs - onehot[idx]) / len(idx)
            wx, wh, b, wo, bo = p
            grads = [np.zeros_like(wx), np.zeros_like(wh), np.zeros_like(b), hs[-1].T @ g, g.sum(0)]
            dh = g @ wo.T
            for t in range(WINDOW, 0, -1):
                da = dh * (1 - hs[t] ** 2)
                grads[0] += xb[:, t - 1].T @ da
                grads[1] += hs[t - 1].T @ da
                grads[2] += da.sum(0)
                dh = da @ wh.T
            norm = np.sqrt(sum(float((gr ** 2).sum()) for gr in grads))
            if norm > clip:
                grads = [gr * clip / norm for gr in grads]
            step += 1
            for k, gr in enumerate(grads):
                m[k] = 0.9 * m[k] + 0.1 * gr
                v[k] = 0.999 * v[k] + 0.001 * gr * gr
                p[k] = p[k] - lr * (m[k] / (1 - 0.9 ** step)) / (np.sqrt(v[k] / (1 - 0.999 ** step)) + 1e-8)
        if epoch == epochs * 2 // 3:
            lr *= 0.3
    return p


def export(p, mean, std, labels, path, metadata):
    wx, wh, b, wo, bo = p
    wxf = wx / std[:, None]
    bf = b - (mean / std) @ wx
    hidden = wh.shape[0]
    f32 = lambda a, n: numpy_helper.from_array(np.asarray(a, np.float32), n)
    inits = [
        f32(wxf.T[None], "W"), f32(wh.T[None], "R"),
        f32(np.concatenate([bf, np.zeros(hidden)])[None], "B"),
        f32(wo, "Wo"), f32(bo, "bo"),
        numpy_helper.from_array(np.array([0], np.int64), "axis0"),
    ]
    nodes = [
        helper.make_node("Transpose", ["frames"], ["time_major"], perm=[1, 0, 2]),
        helper.make_node("RNN", ["time_major", "W", "R", "B"], ["", "last"], hidden_size=hidden),
        helper.make_node("Squeeze", ["last", "axis0"], ["state"]),
        helper.make_node("Gemm", ["state", "Wo", "bo"], ["logits"]),
        helper.make_node("Softmax", ["logits"], ["probabilities"], axis=1),
    ]
    graph = helper.make_graph(
        nodes, "gesture_dynamic",
        [helper.make_tensor_value_info("frames", TensorProto.FLOAT, ["N", WINDOW, wx.shape[0]])],
        [helper.make_tensor_value_info("probabilities", TensorProto.FLOAT, ["N", len(labels)])],
        inits,
    )
    model = helper.make_model(graph, producer_name="deixis train_motion.py",
                              opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 9
    helper.set_model_props(model, {"labels": ",".join(labels), **metadata})
    onnx.checker.check_model(model)
    onnx.save(model, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="CSV from `deixis gesture motions`")
    ap.add_argument("--out", required=True, help="ONNX file to write")
    ap.add_argument("--epochs", type=int, default=25)
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    names, x = load(args.data)
    labels, y, tr, te = split(names, len(x), args.seed)
    flat = x[tr].reshape(-1, x.shape[2])
    mean, std = flat.mean(0), flat.std(0) + 1e-6
    xs = (x - mean) / std
    p = train(xs[tr], y[tr], len(labels), args.hidden, args.epochs, args.seed)
    probs, _ = forward(p, xs[te])
    pred = probs.argmax(1)
    accuracy = float((pred == y[te]).mean())
    per_class = per_class_accuracy(labels, pred, y[te])
    export(p, mean, std, labels, args.out, {"held_out_accuracy": f"{accuracy:.4f}",
                                            "window": str(WINDOW), "features": str(x.shape[2])})
    gap = onnx_gap(args.out, "frames", x[te], probs)
    report = {"model": args.out, "data": args.data, "windows": len(x), "held_out": len(te),
              "held_out_accuracy": accuracy, "per_class": per_class, "labels": labels,
              "hidden": args.hidden, "epochs": args.epochs, "seed": args.seed,
              "onnxruntime_max_gap": gap}
    write_report(args.out, report)
    print(f"{args.out}: held-out accuracy {accuracy:.4f} over {len(te)} windows "
          f"({', '.join(f'{k} {v:.2f}' for k, v in per_class.items())})")


if __name__ == "__main__":
    main()
