"""A picture of a session re-run from pixels and sound (`deixis replay --swap
landmarks=mediapipe --swap speech=whisper`): one camera frame with the recorded hand landmarks
(the simulated detector, blue) and MediaPipe's (red), and a timeline of the trial: the
microphone's waveform, the words of the simulated recogniser (blue) and of Whisper (red) where
they were spoken, every frame in which each detector found a hand, and what the robot said in
each run. Pillow only.

Usage: sensor_rerun_picture.py RECORDED.mcap RERUN.mcap OUT.png

docs/sensor_rerun.png came from this study config (deixis study generate --config ...):

    name = "sound"
    seed = 5
    participants = 1
    native_speakers = 1
    tasks = ["fetch_tools"]
    conditions = ["N"]
    targets_per_task = 1
    max_trials_per_target = 1
    response_timeout_s = 2.0
    [cameras]
    width = 640
    height = 480
    rate_hz = 3.0
    [speech]
    asr_error_native = 0.0
    asr_error_non_native = 0.0
    audio = true
"""

import base64
import json
import sys

from mcap.reader import make_reader
from PIL import Image, ImageDraw

BLUE, RED, GREY, INK = (40, 90, 200), (210, 40, 40), (150, 150, 150), (20, 20, 20)
# MediaPipe's hand skeleton: wrist to each finger, finger by finger.
BONES = [(0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10), (10, 11),
         (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (17, 18), (18, 19), (19, 20),
         (0, 17)]


def events(path):
    out = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            stream = channel.topic.split("/", 3)[3]
            try:
                out.append((stream, message.log_time, json.loads(message.data)))
            except ValueError:
                continue
    return out


def on(evs, stream):
    return [(t, e) for s, t, e in evs if s == stream]


def draw_hands(draw, hands, w, h, colour, dx, dy, scale):
    for hand in hands:
        pts = [(dx + p["x"] * w * scale, dy + p["y"] * h * scale) for p in hand["landmarks"]]
        for a, b in BONES:
            draw.line([pts[a], pts[b]], fill=colour, width=2)
        for x, y in pts:
            draw.ellipse([x - 3, y - 3, x + 3, y + 3], fill=colour)


def main():
    recorded, rerun, out = events(sys.argv[1]), events(sys.argv[2]), sys.argv[3]
    trials = on(recorded, "study/trial")
    t0, t1 = trials[0][0] - 500_000_000, trials[-1][0] + 300_000_000
    cams = sorted({s.split("/")[1] for s, _, _ in recorded if s.endswith("/rgb")})

    # The frame: the first in which both detectors found a hand, else the first with the
    # simulated detector's hand at its most confident.
    def hands_at(evs, cam):
        return {e["frame_stamp_ns"]: e["hands"] for _, e in on(evs, f"camera/{cam}/hands")}

    pick = None
    for cam in cams:
        rec, mp = hands_at(recorded, cam), hands_at(rerun, cam)
        both = [s for s in sorted(rec) if rec[s] and mp.get(s)]
        if both:
            pick = (cam, both[0])
            break
    if pick is None:
        cam = cams[0]
        rec = hands_at(recorded, cam)
        stamp = max((s for s in rec if rec[s]), key=lambda s: max(h["score"] for h in rec[s]))
        pick = (cam, stamp)
    cam, stamp = pick
    frame = next(e for _, e in on(recorded, f"camera/{cam}/rgb")
                 if e["timestamp"]["sec"] * 1_000_000_000 + e["timestamp"]["nsec"] == stamp)
    w, h = frame["width"], frame["height"]
    image = Image.frombytes("RGB", (w, h), base64.b64decode(frame["data"]))
    scale = 640 / w
    canvas = Image.new("RGB", (1280, 860), (255, 255, 255))
    canvas.paste(image.resize((640, int(h * scale))), (0, 0))
    draw = ImageDraw.Draw(canvas)
    draw_hands(draw, hands_at(recorded, cam).get(stamp, []), w, h, BLUE, 0, 0, scale)
    draw_hands(draw, hands_at(rerun, cam).get(stamp, []), w, h, RED, 0, 0, scale)
    draw.text((8, 8), f"camera {cam} at {(stamp - t0) / 1e9:.2f} s: the simulated detector's hand "
              "(blue), MediaPipe's (red)", fill=(255, 255, 255))
    # The hand, enlarged, below the text.
    shown = hands_at(recorded, cam).get(stamp, []) + hands_at(rerun, cam).get(stamp, [])
    if shown:
        cx = sum(p["x"] for hand in shown for p in hand["landmarks"]) / (21 * len(shown)) * w
        cy = sum(p["y"] for hand in shown for p in hand["landmarks"]) / (21 * len(shown)) * h
        zoom, cw, ch = 2.2, 160.0, 96.0
        x0, y0 = max(0, cx - cw / 2), max(0, cy - ch / 2)
        crop = image.crop((int(x0), int(y0), int(x0 + cw), int(y0 + ch)))
        inset = (660, 280)
        canvas.paste(crop.resize((int(cw * zoom), int(ch * zoom))), inset)
        for hands, colour in [(hands_at(recorded, cam).get(stamp, []), BLUE),
                              (hands_at(rerun, cam).get(stamp, []), RED)]:
            moved = [{"landmarks": [{"x": (p["x"] * w - x0) / w, "y": (p["y"] * h - y0) / h}
                                    for p in hand["landmarks"]]} for hand in hands]
            draw_hands(draw, moved, w, h, colour, inset[0], inset[1], zoom)
        draw.rectangle([inset[0], inset[1], inset[0] + cw * zoom, inset[1] + ch * zoom], outline=GREY)
        draw.text((inset[0] + cw * zoom + 10, inset[1]), "the hand, x2.2", fill=GREY)

    # What each run heard, planned and said.
    x, y = 660, 12

    def line(text, colour=INK, gap=18):
        nonlocal y
        draw.text((x, y), text, fill=colour)
        y += gap

    line("Recorded (simulated detector and recogniser)", BLUE, 22)
    for t, e in on(recorded, "speech/words"):
        line(f"  heard at {(t - t0) / 1e9:5.2f} s: \"{e['text']}\"", BLUE)
    for t, e in on(recorded, "robot/say"):
        line(f"  robot at {(t - t0) / 1e9:5.2f} s: {e['text'][:70]}", BLUE)
    end = [e for _, e in trials if e.get("phase") == "end"]
    line(f"  trial: planning ok {end[-1].get('planning_ok') if end else None}, "
         f"executed {end[-1].get('execution_ok') if end else None}", BLUE, 30)
    line("Re-run: MediaPipe on the frames, Whisper tiny.en on the audio", RED, 22)
    for t, e in on(rerun, "speech/words"):
        line(f"  heard at {(t - t0) / 1e9:5.2f} s: \"{e['text']}\"", RED)
    for t, e in on(rerun, "robot/say"):
        text = e["text"]
        line(f"  robot at {(t - t0) / 1e9:5.2f} s: {text[:70]}", RED)
        if len(text) > 70:
            line(f"      {text[70:140]}", RED)
    end = [e for _, e in on(rerun, "study/trial") if e.get("phase") == "end"]
    line(f"  trial: planning ok {end[-1].get('planning_ok') if end else None}, "
         f"executed {end[-1].get('execution_ok') if end else None}", RED, 30)
    found = {}
    for name, evs in [("simulated detector", recorded), ("MediaPipe", rerun)]:
        n = sum(1 for c in cams for _, e in on(evs, f"camera/{c}/hands") if e["hands"])
        total = sum(len(on(evs, f"camera/{c}/hands")) for c in cams)
        found[name] = f"{n} of {total}"
    line(f"Frames with a hand: simulated detector {found['simulated detector']}, "
         f"MediaPipe {found['MediaPipe']}", INK)

    # The timeline.
    top, left, right = 500, 60, 1260

    def px(t):
        return left + (t - t0) / (t1 - t0) * (right - left)

    draw.line([(left, top + 340), (right, top + 340)], fill=GREY)
    for s in range(0, int((t1 - t0) / 1e9) + 1):
        xs = px(t0 + s * 1_000_000_000)
        draw.line([(xs, top + 336), (xs, top + 344)], fill=GREY)
        draw.text((xs - 4, top + 346), f"{s}", fill=GREY)
    draw.text((left - 50, top + 346), "seconds", fill=GREY)
    # Waveform: min and max per pixel column.
    mid, half = top + 50, 40
    draw.text((4, mid - 6), "audio", fill=INK)
    columns = {}
    for t, e in on(recorded, "audio/mic0"):
        raw = base64.b64decode(e["data"])
        rate = e["sample_rate_hz"]
        for i in range(0, len(raw) // 2, 40):
            v = int.from_bytes(raw[2 * i:2 * i + 2], "little", signed=True)
            c = int(px(e["stamp_ns"] + i * 1_000_000_000 // rate))
            lo, hi = columns.get(c, (0, 0))
            columns[c] = (min(lo, v), max(hi, v))
    peak = max([max(-lo, hi) for lo, hi in columns.values()] + [1])
    for c, (lo, hi) in columns.items():
        if left <= c <= right:
            draw.line([(c, mid - hi / peak * half), (c, mid - lo / peak * half)], fill=INK)
    # Words where they were spoken.
    for row, (evs, colour, name) in enumerate([(recorded, BLUE, "words"), (rerun, RED, "Whisper")]):
        yy = top + 105 + row * 30
        draw.text((4, yy), name, fill=colour)
        for _, e in on(evs, "speech/words"):
            for word in e["words"]:
                a, b = px(word["start_ns"]), px(word["end_ns"])
                draw.rectangle([a, yy, max(b, a + 2), yy + 14], outline=colour)
                draw.text((a + 2, yy + 1), word["text"], fill=colour)
    # Frames in which each detector found a hand, per camera.
    for row, (evs, colour, name) in enumerate([(recorded, BLUE, "hands"), (rerun, RED, "MediaPipe")]):
        yy = top + 180 + row * 50
        draw.text((4, yy + 12), name, fill=colour)
        for k, c in enumerate(cams):
            for _, e in on(evs, f"camera/{c}/hands"):
                xs = px(e["frame_stamp_ns"])
                if e["hands"]:
                    draw.rectangle([xs - 2, yy + k * 14, xs + 2, yy + k * 14 + 10], fill=colour)
                else:
                    draw.line([(xs, yy + k * 14 + 5), (xs, yy + k * 14 + 6)], fill=GREY)
    # What the robot said, in each run.
    for row, (evs, colour) in enumerate([(recorded, BLUE), (rerun, RED)]):
        yy = top + 290 + row * 20
        draw.text((4, yy), "robot", fill=colour)
        for t, _ in on(evs, "robot/say"):
            draw.polygon([(px(t), yy), (px(t) - 5, yy + 12), (px(t) + 5, yy + 12)], fill=colour)
    canvas.save(out)


main()
