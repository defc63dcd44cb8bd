// The ROS 1 side of `just bench-peers`: publishes COUNT std_msgs/UInt8MultiArray messages of
// SIZE bytes on TOPIC at RATE messages a second (0: as fast as roscpp takes them), each
// carrying its sequence number in its first 8 bytes (little-endian). It waits until SUBS
// subscribers are connected, so no message goes before a recorder listens.
//
// g++ -O2 -std=c++17 ros_pub.cpp -o ros_pub $(pkg-config --cflags --libs roscpp std_msgs)
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include <ros/ros.h>
#include <std_msgs/UInt8MultiArray.h>

int main(int argc, char** argv) {
  ros::init(argc, argv, "deixis_bench_pub", ros::init_options::AnonymousName);
  if (argc < 6) {
    std::fprintf(stderr, "usage: ros_pub TOPIC COUNT SIZE RATE SUBS\n");
    return 2;
  }
  const char* topic = argv[1];
  const uint64_t count = std::strtoull(argv[2], nullptr, 10);
  const size_t size = std::strtoull(argv[3], nullptr, 10);
  const double rate = std::strtod(argv[4], nullptr);
  const uint32_t subs = std::strtoul(argv[5], nullptr, 10);
  ros::NodeHandle node;
  ros::Publisher pub = node.advertise<std_msgs::UInt8MultiArray>(topic, 100000);
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (pub.getNumSubscribers() < subs && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (pub.getNumSubscribers() < subs) {
    std::fprintf(stderr, "ros_pub: no subscriber on %s\n", topic);
    return 1;
  }
  // Let the subscriber's connection settle (roscpp connects publisher links asynchronously).
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  std_msgs::UInt8MultiArray msg;
  msg.data.resize(size < 8 ? 8 : size);
  for (size_t i = 8; i < msg.data.size(); ++i) msg.data[i] = static_cast<uint8_t>((i * 2654435761u) >> 13);
  const auto start = std::chrono::steady_clock::now();
  for (uint64_t seq = 0; seq < count; ++seq) {
    if (rate > 0) {
      auto due = start + std::chrono::nanoseconds(static_cast<int64_t>(seq * 1e9 / rate));
      std::this_thread::sleep_until(due);
    }
    std::memcpy(msg.data.data(), &seq, 8);
    pub.publish(msg);
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // Let the last messages leave before the node goes.
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  std::printf("{\"published\": %llu, \"seconds\": %.6f}\n", static_cast<unsigned long long>(count), s);
  return 0;
}
