"""Writes a deixis session's cameras and microphone as a ROS lab would have recorded them, for
the import tests (tests/import.rs): a ROS 1 bag through Debian's rosbag (python3-rosbag), or a
ROS 2 MCAP file with CDR messages through mcap-ros2-support.

- camera/<id>/rgb -> /cam<id>/image_raw, sensor_msgs/Image, bgr8 (the usual ROS camera order,
  so the import has to turn it back)
- the calibration -> /cam<id>/camera_info, sensor_msgs/CameraInfo (once per camera per frame)
- audio/mic0 -> /audio, audio_common_msgs/AudioDataStamped (16-bit mono PCM)

Usage: ros_export.py SESSION.mcap bag|ros2 OUT
"""

import base64
import json
import sys

sys.path.append("/usr/lib/python3/dist-packages")  # Debian's ROS 1 Python modules

from mcap.reader import make_reader  # noqa: E402


def deixis_messages(path):
    """(stream, log time, event as its JSON form) of every message: events are JSON, camera
    frames protobuf (read through the schema the file carries, with MCAP's protobuf reader)."""
    from mcap_protobuf.decoder import DecoderFactory

    factory = DecoderFactory()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            stream = channel.topic.split("/", 3)[3]
            if channel.message_encoding == "protobuf":
                m = factory.decoder_for("protobuf", schema)(message.data)
                event = {
                    "timestamp": {"sec": m.timestamp.seconds, "nsec": m.timestamp.nanos},
                    "frame_id": m.frame_id,
                    "width": m.width,
                    "height": m.height,
                    "encoding": m.encoding,
                    "data": base64.b64encode(m.data).decode(),
                }
            else:
                event = json.loads(message.data)
            yield stream, message.log_time, event


def frames(path):
    """(kind, camera or mic, log time ns, event) for what a ROS lab would have recorded."""
    calibration = {}
    for stream, t, event in deixis_messages(path):
        if stream == "calibration":
            calibration = {c["camera_id"]: c for c in event["cameras"]}
        elif stream.startswith("camera/") and stream.endswith("/rgb"):
            cam = stream.split("/")[1]
            yield "image", cam, t, event
            if cam in calibration:
                yield "info", cam, t, calibration[cam]
        elif stream == "audio/mic0":
            yield "audio", "mic0", t, event


def bgr(event):
    rgb = base64.b64decode(event["data"])
    out = bytearray(len(rgb))
    out[0::3], out[1::3], out[2::3] = rgb[2::3], rgb[1::3], rgb[0::3]
    return bytes(out)


def k_of(c):
    i = c["intrinsics"]
    return [i["fx"], 0.0, i["cx"], 0.0, i["fy"], i["cy"], 0.0, 0.0, 1.0]


def write_bag(session, out):
    import genpy.dynamic
    import rosbag
    import rospy
    from sensor_msgs.msg import CameraInfo, Image

    audio_types = genpy.dynamic.generate_dynamic(
        "audio_common_msgs/AudioDataStamped",
        "std_msgs/Header header\naudio_common_msgs/AudioData audio\n"
        + "=" * 80
        + "\nMSG: audio_common_msgs/AudioData\nuint8[] data\n"
        + "=" * 80
        + "\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n",
    )
    AudioDataStamped = audio_types["audio_common_msgs/AudioDataStamped"]
    AudioData = audio_types["audio_common_msgs/AudioData"]
    with rosbag.Bag(out, "w") as bag:
        for kind, cam, t, e in frames(session):
            when = rospy.Time(t // 1_000_000_000, t % 1_000_000_000)
            if kind == "image":
                m = Image()
                m.header.stamp = rospy.Time(e["timestamp"]["sec"], e["timestamp"]["nsec"])
                m.header.frame_id = e["frame_id"]
                m.height, m.width, m.encoding = e["height"], e["width"], "bgr8"
                m.is_bigendian, m.step, m.data = 0, e["width"] * 3, bgr(e)
                bag.write(f"/cam{cam}/image_raw", m, when)
            elif kind == "info":
                m = CameraInfo()
                m.header.stamp = when
                m.header.frame_id = e["frame_id"]
                m.height, m.width = e["intrinsics"]["height"], e["intrinsics"]["width"]
                m.distortion_model = "plumb_bob"
                m.D = [0.0] * 5
                m.K = k_of(e)
                bag.write(f"/cam{cam}/camera_info", m, when)
            else:
                m = AudioDataStamped()
                m.header.stamp = rospy.Time(e["stamp_ns"] // 1_000_000_000, e["stamp_ns"] % 1_000_000_000)
                m.audio = AudioData(data=base64.b64decode(e["data"]))
                bag.write("/audio", m, when)


HEADER = (
    "=" * 80
    + "\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + "=" * 80
    + "\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)
IMAGE = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
    "uint32 step\nuint8[] data\n" + HEADER
)
INFO = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n"
    "float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n"
    "sensor_msgs/RegionOfInterest roi\n" + HEADER + "=" * 80
    + "\nMSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\n"
    "uint32 width\nbool do_rectify\n"
)
AUDIO = (
    "std_msgs/Header header\naudio_common_msgs/AudioData audio\n" + HEADER + "=" * 80
    + "\nMSG: audio_common_msgs/AudioData\nuint8[] data\n"
)


def write_ros2(session, out):
    from mcap_ros2.writer import Writer

    with open(out, "wb") as f:
        w = Writer(f)
        image = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
        info = w.register_msgdef("sensor_msgs/msg/CameraInfo", INFO)
        audio = w.register_msgdef("audio_common_msgs/msg/AudioDataStamped", AUDIO)

        def header(ns, frame):
            return {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": frame}

        for kind, cam, t, e in frames(session):
            if kind == "image":
                stamp = e["timestamp"]["sec"] * 1_000_000_000 + e["timestamp"]["nsec"]
                msg = {
                    "header": header(stamp, e["frame_id"]),
                    "height": e["height"], "width": e["width"], "encoding": "bgr8",
                    "is_bigendian": 0, "step": e["width"] * 3, "data": bgr(e),
                }
                w.write_message(f"/cam{cam}/image_raw", image, msg, log_time=t, publish_time=stamp)
            elif kind == "info":
                msg = {
                    "header": header(t, e["frame_id"]),
                    "height": e["intrinsics"]["height"], "width": e["intrinsics"]["width"],
                    "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": k_of(e),
                    "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "p": [0.0] * 12,
                    "binning_x": 0, "binning_y": 0,
                    "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
                }
                w.write_message(f"/cam{cam}/camera_info", info, msg, log_time=t, publish_time=t)
            else:
                msg = {"header": header(e["stamp_ns"], "mic0"), "audio": {"data": base64.b64decode(e["data"])}}
                w.write_message("/audio", audio, msg, log_time=t, publish_time=e["stamp_ns"])
        w.finish()


if __name__ == "__main__":
    session, kind, out = sys.argv[1:4]
    (write_bag if kind == "bag" else write_ros2)(session, out)
