"""What the two gesture trainers (train_gesture.py, train_motion.py) share: reading the CSV of
`deixis gesture data|motions`, the seeded 80/20 split, checking the exported model on ONNX
Runtime against training's own output, and writing the report beside the model."""

import json
import sys

import numpy as np


def load_csv(path, check_header=None):
    """Labels and the feature rows (float64) of a `label,f0,f1,...` CSV; `check_header(header)`
    returns an error text for a header the caller cannot use."""
    with open(path) as f:
        header = f.readline().strip().split(",")
        problem = "first column must be 'label'" if header[0] != "label" else None
        if problem is None and check_header is not None:
            problem = check_header(header)
        if problem:
            sys.exit(f"{path}: {problem}")
        labels, rows = [], []
        for n, line in enumerate(f, start=2):
            parts = line.strip().split(",")
            if len(parts) != len(header):
                sys.exit(f"{path}:{n}: {len(parts)} columns, expected {len(header)}")
            labels.append(parts[0])
            rows.append([float(x) for x in parts[1:]])
    return labels, np.array(rows, dtype=np.float64)


def split(names, n, seed):
    """Labels in first-seen order, their class indices, and the seeded 80/20 split."""
    labels = sorted(set(names), key=names.index)
    y = np.array([labels.index(name) for name in names])
    order = np.random.default_rng(seed).permutation(n)
    cut = int(n * 0.8)
    return labels, y, order[:cut], order[cut:]


def per_class_accuracy(labels, predicted, truth):
    return {labels[c]: float((predicted[truth == c] == c).mean()) for c in range(len(labels))}


def onnx_gap(path, input_name, x, expected):
    """The largest difference between ONNX Runtime's output on `x` and `expected`; exits when
    it is over 1e-3 (the graph does not compute what was evaluated)."""
    import onnxruntime as ort

    session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    got = session.run(None, {input_name: x.astype(np.float32)})[0]
    gap = float(np.abs(got - expected).max())
    if gap > 1e-3:
        sys.exit(f"{path}: ONNX Runtime's output differs from training's by {gap}")
    return gap


def write_report(model_path, report, report_path=None):
    """Writes the report as JSON (beside the model unless `report_path`)."""
    out = report_path or model_path.rsplit(".", 1)[0] + ".json"
    with open(out, "w") as f:
        json.dump(report, f, indent=2)
        f.write("\n")
