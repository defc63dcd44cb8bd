// The ROS 1 counting subscriber of `just bench-peers`: counts std_msgs/UInt8MultiArray
// messages on TOPIC (no copy, no write: ROS's ceiling; tcpNoDelay, a queue of 100,000, each
// arrival stamped in its callback, served as it comes) until COUNT have come or none for 3 s,
// and writes each one's sequence number and arrival time (steady clock, ns) to OUT. Its last
// line is JSON: the count, bytes, span, and its own CPU seconds and peak RSS (it exits before
// the bench could read them from /proc).
//
// g++ -O2 -std=c++17 ros_count.cpp -o ros_count $(pkg-config --cflags --libs roscpp std_msgs)
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include <sys/resource.h>

#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <std_msgs/UInt8MultiArray.h>

static std::vector<std::pair<uint64_t, int64_t>> seen;
static uint64_t bytes = 0;

static int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

static void on_message(const std_msgs::UInt8MultiArray::ConstPtr& m) {
  uint64_t seq = 0;
  if (m->data.size() >= 8) std::memcpy(&seq, m->data.data(), 8);
  seen.emplace_back(seq, now_ns());
  bytes += m->data.size();
}

int main(int argc, char** argv) {
  ros::init(argc, argv, "deixis_bench_count", ros::init_options::AnonymousName);
  if (argc < 4) {
    std::fprintf(stderr, "usage: ros_count TOPIC COUNT OUT\n");
    return 2;
  }
  const uint64_t count = std::strtoull(argv[2], nullptr, 10);
  seen.reserve(count);
  ros::NodeHandle node;
  ros::Subscriber sub = node.subscribe(argv[1], 100000, on_message, ros::TransportHints().tcpNoDelay());
  std::printf("ready\n");
  std::fflush(stdout);
  int64_t last_change = now_ns();
  size_t last = 0;
  // The callback queue is served as messages arrive: callAvailable blocks on the queue's
  // condition variable until a callback is queued (or 10 ms pass, to check the end), so an
  // arrival is stamped as soon as roscpp hands it over, with no polling sleep in between.
  ros::CallbackQueue* queue = ros::getGlobalCallbackQueue();
  while (ros::ok() && seen.size() < count) {
    queue->callAvailable(ros::WallDuration(0.01));
    if (seen.size() != last) {
      last = seen.size();
      last_change = now_ns();
    } else if (now_ns() - last_change > (last == 0 ? 60'000'000'000LL : 3'000'000'000LL)) {
      break;
    }
  }
  FILE* out = std::fopen(argv[3], "w");
  if (!out) return 1;
  for (auto& [seq, at] : seen) std::fprintf(out, "%llu %lld\n", static_cast<unsigned long long>(seq), static_cast<long long>(at));
  std::fclose(out);
  const int64_t span = seen.size() > 1 ? seen.back().second - seen.front().second : 0;
  // Its own CPU (user + system) and peak resident memory: it exits before the bench could ask.
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  const double cpu_s = usage.ru_utime.tv_sec + usage.ru_utime.tv_usec / 1e6 + usage.ru_stime.tv_sec +
                       usage.ru_stime.tv_usec / 1e6;
  std::printf("{\"received\": %zu, \"payload_bytes\": %llu, \"span_ns\": %lld, \"cpu_s\": %.3f, \"peak_rss\": %lld}\n",
              seen.size(), static_cast<unsigned long long>(bytes), static_cast<long long>(span), cpu_s,
              static_cast<long long>(usage.ru_maxrss) * 1024);
  return 0;
}
