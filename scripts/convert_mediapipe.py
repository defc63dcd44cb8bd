#!/usr/bin/env python3
"""Convert MediaPipe's hand models (Apache-2.0) to ONNX for the hand agent's landmark detector.

The palm detection and hand landmark models ship as .tflite files inside the `mediapipe` wheel
0.10.21 (later versions no longer bundle them). Their weights are fp16 behind DEQUANTIZE ops,
which tflite2onnx cannot convert: this script folds every DEQUANTIZE into an fp32 constant using
the TFLite flatbuffer schema shipped in the same wheel
(mediapipe/tasks/metadata/schema_py_generated.py), then converts with tflite2onnx.

    python scripts/convert_mediapipe.py --wheel mediapipe-0.10.21-...whl --out DIR

DIR gets palm_detection_full.onnx, hand_landmark_full.onnx, the folded .tflite files (the
reference for scripts/check_mediapipe.py) and the originals.
"""

import argparse
import os
import sys
import zipfile

MODELS = [
    "mediapipe/modules/palm_detection/palm_detection_full.tflite",
    "mediapipe/modules/hand_landmark/hand_landmark_full.tflite",
    # The face detector (BlazeFace, short range) for `deixis export --blur-faces`.
    "mediapipe/modules/face_detection/face_detection_short_range.tflite",
]
SCHEMA = "mediapipe/tasks/metadata/schema_py_generated.py"


def fold_dequantize(schema, data):
    """Returns the model with every fp16 DEQUANTIZE replaced by an fp32 constant."""
    import flatbuffers
    import numpy as np

    model = schema.ModelT.InitFromPackedBuf(data, 0)
    folded = 0
    for graph in model.subgraphs:
        keep = []
        for op in graph.operators:
            code = model.operatorCodes[op.opcodeIndex]
            builtin = max(code.builtinCode, code.deprecatedBuiltinCode)
            if builtin != schema.BuiltinOperator.DEQUANTIZE:
                keep.append(op)
                continue
            src = graph.tensors[op.inputs[0]]
            dst = graph.tensors[op.outputs[0]]
            raw = model.buffers[src.buffer].data
            if src.type != schema.TensorType.FLOAT16 or raw is None:
                keep.append(op)  # a real runtime dequantisation; leave it
                continue
            values = np.frombuffer(bytes(bytearray(raw)), dtype=np.float16).astype(np.float32)
            buffer = schema.BufferT()
            buffer.data = np.frombuffer(values.tobytes(), dtype=np.uint8)
            model.buffers.append(buffer)
            dst.buffer = len(model.buffers) - 1
            dst.type = schema.TensorType.FLOAT32
            folded += 1
        graph.operators = keep
    builder = flatbuffers.Builder(len(data) * 3)
    builder.Finish(model.Pack(builder), file_identifier=b"TFL3")
    return bytes(builder.Output()), folded


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheel", required=True, help="mediapipe-0.10.21 wheel")
    ap.add_argument("--out", required=True, help="output folder")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    try:
        wheel = zipfile.ZipFile(args.wheel)
    except (OSError, zipfile.BadZipFile) as e:
        sys.exit(f"{args.wheel}: not a wheel: {e}")
    names = set(wheel.namelist())
    for needed in MODELS + [SCHEMA]:
        if needed not in names:
            sys.exit(f"{args.wheel}: has no {needed} (only mediapipe 0.10.21 bundles the models)")
    schema_dir = os.path.join(args.out, "schema")
    os.makedirs(schema_dir, exist_ok=True)
    with open(os.path.join(schema_dir, "tflite_schema.py"), "wb") as f:
        f.write(wheel.read(SCHEMA))
    sys.path.insert(0, schema_dir)
    import tflite_schema as schema
    import tflite2onnx

    for member in MODELS:
        base = os.path.basename(member)[: -len(".tflite")]
        data = wheel.read(member)
        original = os.path.join(args.out, base + ".tflite")
        with open(original, "wb") as f:
            f.write(data)
        fixed, folded = fold_dequantize(schema, data)
        fixed_path = os.path.join(args.out, base + ".fp32.tflite")
        with open(fixed_path, "wb") as f:
            f.write(fixed)
        onnx_path = os.path.join(args.out, base + ".onnx")
        tflite2onnx.convert(fixed_path, onnx_path)
        print(f"{onnx_path}: {folded} DEQUANTIZE ops folded, {os.path.getsize(onnx_path)} bytes")


if __name__ == "__main__":
    main()
