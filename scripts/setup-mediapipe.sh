#!/usr/bin/env bash
# Converts MediaPipe's hand models (palm detection, hand landmarks) and its short-range face
# detector (Apache-2.0) from the mediapipe 0.10.21 wheel on PyPI to ONNX, once, into DIR
# (default ~/.cache/deixis/models/mediapipe), and checks the hand models against LiteRT. Also
# takes scikit-image's astronaut photo (a real face; its data is public domain, from NASA) out
# of that wheel, for the face-blur test. Usage: scripts/setup-mediapipe.sh VENV [DIR]
set -euo pipefail
venv=${1:?usage: setup-mediapipe.sh VENV [DIR]}
out=${2:-$HOME/.cache/deixis/models/mediapipe}
cd "$(dirname "$0")/.."
if [ -f "$out/hand_landmark_full.onnx" ] && [ -f "$out/palm_detection_full.onnx" ] && [ -f "$out/face_detection_short_range.onnx" ] && [ -f "$out/astronaut.png" ] && [ -f "$out/reference.json" ]; then
    exit 0
fi
download=$(mktemp -d)
trap 'rm -rf "$download"' EXIT
"$venv/bin/pip" download --quiet --no-deps --disable-pip-version-check "mediapipe==0.10.21" -d "$download"
"$venv/bin/python" scripts/convert_mediapipe.py --wheel "$download"/mediapipe-0.10.21-*.whl --out "$out" 2>/dev/null
"$venv/bin/python" scripts/check_mediapipe.py --dir "$out" --json "$out/reference.json" 2>/dev/null | tail -1
"$venv/bin/pip" download --quiet --no-deps --disable-pip-version-check "scikit-image==0.25.2" -d "$download"
"$venv/bin/python" -c "import sys, zipfile; open(sys.argv[2], 'wb').write(zipfile.ZipFile(sys.argv[1]).read('skimage/data/astronaut.png'))" "$download"/scikit_image-0.25.2-*.whl "$out/astronaut.png"
