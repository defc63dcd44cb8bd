"""The tables of bench/README.md's peers section, from bench/results/peers.json.

Usage: python3 bench/peers/tables.py [bench/results/peers.json]
(a part run's file, `deixis-bench peers --sinks ... --out FILE`, gives its loads' tables alone)
Prints Markdown: per load, each sink's zero-loss rate (and by round), MB/s at it, the burst,
CPU and peak RSS, then the ratios; then the disk (dd), kill -9 and playback.
"""

import json
import sys

ORDER = ["deixis", "python", "rosbag", "zenoh_raw", "bare_writer", "ros_raw"]


def number(v):
    return f"{v:,.0f}"


def rate(sink, top):
    r = sink["zero_loss_msgs_per_s"]
    if r is None or r == 0:
        return f"< {number(top[0])}"
    text = number(r)
    return f"≥ {text}" if r >= top[-1] else text


def main(path):
    d = json.load(open(path))
    for load, unit in [("small", "msg/s"), ("frame", "frames/s")]:
        block = d["loads"].get(load)
        if not block:
            continue
        ladder = block["ladder_per_s"]
        title = "Small events" if load == "small" else "Frames"
        print(f"**{title}** (ladder {', '.join(number(x) for x in ladder)} {unit}):\n")
        burst = None
        print(
            f"| sink | zero-loss rate, {unit} (by round) | MB/s at it | burst: received/s, lost (median) | CPU, cores at the zero-loss rate | peak RSS |"
        )
        print("| --- | ---: | ---: | ---: | ---: | ---: |")
        for key in ORDER:
            s = block["sinks"].get(key)
            if not s:
                continue
            burst = s["burst"]["messages"]
            rounds = ", ".join(number(x) for x in s["zero_loss_by_round"])
            received = s["burst"].get("received_per_s")
            received = "-" if received is None or key == "rosbag" else number(received)
            cpu = s.get("cpu_cores_at_zero_loss_rate")
            rss = s.get("peak_rss_mb_at_zero_loss_rate")
            print(
                f"| {s['name']} | {rate(s, ladder)} ({rounds}) | {s['zero_loss_mb_per_s']:,.1f} | {received}, {number(s['burst']['lost'])} | {'-' if cpu is None else f'{cpu:.2f}'} | {'-' if rss is None else f'{rss:.1f} MB'} |"
            )
        ratios = ", ".join(
            f"{k.replace('_over_', ' / ').replace('_', ' ')} {v:.2f}"
            for k, v in block["ratios_of_zero_loss_rates"].items()
            if v is not None
        )
        print(f"\nBurst: {number(burst)} messages." + (f" Ratios of zero-loss rates: {ratios}." if ratios else "") + "\n")
    disk, dd = d["disk_sequential_write_mb_per_s"], d.get("disk_dd") or {}
    line = f"**Disk** (dd of 1 GiB from /dev/zero, fdatasync): {number(disk)} MB/s"
    if dd.get("cpu_s") is not None:
        seconds = 1024 * 1024 * 1024 / 1e6 / disk
        line += f", dd's CPU {dd['cpu_s']:.2f} s ({dd['cpu_s'] / seconds:.2f} cores over its {seconds:.1f} s)"
    if dd.get("peak_rss_mb") is not None:
        line += f", peak RSS {dd['peak_rss_mb']:.1f} MB"
    print(line + ".\n")
    kill = d["kill_9_after_6000_small_events_at_2000_per_s"]
    if not kill:
        # A part run (`--sinks`, `--loads`): no kill -9 or playback runs.
        return
    print(
        f"**kill -9** right after 6,000 small events at 2,000/s: deixis lost {number(kill['deixis']['lost'])}, "
        f"the Python recorder {number(kill['python']['lost'])}, rosbag {number(kill['rosbag']['lost'])}.\n"
    )
    p = d["playback_1khz"]
    print("| player | inter-arrival error p50 / p99 / max | lateness p50 / p99 / max | lost | as fast as it goes |")
    print("| --- | --- | --- | ---: | --- |")
    for key, name, fast, flag in [
        ("deixis_play", "`deixis play --rate 1`", "as_fast_as_possible", "`--rate 0`"),
        ("rosbag_play", "`rosbag play`", "immediate", "`--immediate`"),
    ]:
        t = p[key]["timing"]
        i, l = t["inter_arrival_error_us"], t["lateness_us"]
        f = p[key][fast]
        print(
            f"| {name} | {i['p50']:.0f} / {i['p99']:.0f} / {i['max']:.0f} µs | {l['p50']:.0f} / {l['p99']:.0f} / {l['max']:.0f} µs | {t['lost']} | {flag}: {number(f['received'])} of {number(p['messages'])} received, {f['wall_s']:.2f} s |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "bench/results/peers.json")
