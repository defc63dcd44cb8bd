//! Any bytes as a ROS 1 bag or a ROS 2 MCAP file for `deixis import`, and every message in it
//! as an image, a camera calibration and audio.
#![no_main]

use deixis_recordings::ros::{self, RosAudio, RosCameraInfo, RosImage};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let messages = if ros::is_bag(data) {
        ros::read_bag(data)
    } else {
        ros::read_ros2_mcap(data)
    };
    for message in messages.iter().flatten() {
        let _ = RosImage::decode(message);
        let _ = RosCameraInfo::decode(message);
        let _ = RosAudio::decode(message);
    }
});
