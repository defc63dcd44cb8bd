"""Replay from pixels and sound, timed (`just bench-sensors` -> bench/results/sensors.json).

Generates a small study with sound (espeak-ng's voices over room noise) at 640 x 480, then
re-runs it four ways with the release binary, one session at a time: the recorded sensors'
outputs kept (`planner=rules`), `landmarks=mediapipe`, `speech=whisper`, and both. For each:
the wall time per session against the session's own length, and the paper's measures from
`deixis eval --json` on the re-run (planning and execution success per condition), beside the
recording's. The difference is what a lab sees when the simulated detector and recogniser
give way to MediaPipe and Whisper on the same frames and sound.

Usage: bench_sensors.py DEIXIS_BINARY OUT.json [--participants N]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

STUDY = """name = "sensors"
seed = 19
participants = {participants}
native_speakers = {native}
tasks = ["fetch_tools", "open_drawers"]
conditions = ["N"]
targets_per_task = 2
max_trials_per_target = 1
response_timeout_s = 2.0

[cameras]
width = 640
height = 480
rate_hz = 5.0

[speech]
audio = true
"""

RUNS = [
    ("recorded sensors", ["planner=rules"]),
    ("landmarks=mediapipe", ["landmarks=mediapipe"]),
    ("speech=whisper", ["speech=whisper"]),
    ("both", ["landmarks=mediapipe", "speech=whisper"]),
]


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr.strip()}")
    return p.stdout


def measures(binary, folder):
    """The paper's measures per task and condition (`deixis eval --json`'s cells)."""
    return json.loads(run([binary, "eval", folder, "--json"]))["cells"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("out")
    ap.add_argument("--participants", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        config = os.path.join(tmp, "study.toml")
        with open(config, "w") as f:
            f.write(STUDY.format(participants=args.participants, native=(args.participants + 1) // 2))
        study = os.path.join(tmp, "study")
        t = time.perf_counter()
        run([args.binary, "study", "generate", "--config", config, "--out", study])
        generate_s = time.perf_counter() - t
        sessions = sorted(n for n in os.listdir(study) if n.endswith(".mcap"))
        result = {
            "command": "just bench-sensors",
            "study": {
                "sessions": len(sessions),
                "participants": args.participants,
                "cameras": "3 x 640 x 480 RGB-D at 5 Hz",
                "generate_s": round(generate_s, 2),
            },
            "recorded": measures(args.binary, study),
            "runs": {},
        }
        total_recorded_s = 0.0
        for name in sessions:
            i = json.loads(run([args.binary, "info", os.path.join(study, name), "--json"]))
            total_recorded_s += ((i.get("end_ns") or 0) - (i.get("start_ns") or 0)) / 1e9
        result["study"]["recorded_s"] = round(total_recorded_s, 1)
        for label, swaps in RUNS:
            out = os.path.join(tmp, label.replace(" ", "_").replace("=", "_"))
            cmd = [args.binary, "replay", study, "--out", out, "--threads", "1"]
            for s in swaps:
                cmd += ["--swap", s]
            t = time.perf_counter()
            run(cmd)
            wall = time.perf_counter() - t
            result["runs"][label] = {
                "swaps": swaps,
                "wall_s": round(wall, 2),
                "s_per_session": round(wall / len(sessions), 2),
                "x_real_time": round(total_recorded_s / wall, 2) if wall > 0 else None,
                "eval": measures(args.binary, out),
            }
            print(f"{label}: {wall:.1f} s for {len(sessions)} sessions", file=sys.stderr)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=2, sort_keys=True)
        f.write("\n")
    print(json.dumps({k: v for k, v in result.items() if k != "recorded"}, indent=2)[:4000])


if __name__ == "__main__":
    main()
