//! `deixis-bench`: the benchmarks behind `just bench-*`, kept out of the shipped `deixis`
//! binary. Each subcommand measures one thing and writes its JSON under bench/results (the
//! keys are the ones bench/README.md reads); the micro-benchmarks (IK, the interpreter, gesture
//! inference) are criterion benches (`cargo bench -p deixis-bench`).
//!

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use deixis_bench::{
    compression, depth, lab_load, landmarks, panda, peers, planner, play, record, referent, replay,
    study, tls, video,
};

/// deixis's benchmarks (`just bench`); results under bench/results.
#[derive(Parser, Debug)]
#[command(name = "deixis-bench", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Publish COUNT valid events as fast as the bus takes them.
    Publish(record::PublishArgs),
    /// Count messages as they arrive (no decoding, no writing): the ceiling.
    Count(record::CountArgs),
    /// Run the recorder benchmark suite and write the results.
    Record(record::SuiteArgs),
    /// Run the simulated Panda's benchmarks and write the results.
    Panda(panda::PandaArgs),
    /// Run the synthetic-study benchmarks and write the results.
    Study(study::StudyBenchArgs),
    /// Run the planner's benchmark and write the results.
    Planner(planner::PlannerBenchArgs),
    /// Referent detection over the paper's spacing x distance experiment.
    Referent(referent::ReferentBenchArgs),
    /// MediaPipe's hand models (ONNX, ort) per frame.
    Landmarks(landmarks::LandmarksBenchArgs),
    /// Re-run the default study through planner=rules.
    Replay(replay::ReplayBenchArgs),
    /// `deixis play`'s timing, taken at a subscriber in another process, and its memory.
    Play(play::PlayBenchArgs),
    /// Take each message's arrival where it arrives (`bench play`'s subscriber).
    Arrivals(play::ArrivalsArgs),
    /// Frames through a router over mutual TLS against plain TCP.
    Tls(tls::TlsBenchArgs),
    /// `info` on 5 GB files: deixis, the Python mcap reader, rosbag.
    PeersInfo(peers::InfoArgs),
    /// The image lane's compression (none, lz4, zstd 1) on rendered and noisy frames.
    Compression(compression::CompressionArgs),
    /// Lossless 16-bit depth codecs (zstd, zstd on row deltas, 16-bit PNG, RVL), each decoded
    /// frame checked against its original.
    Depth(depth::DepthArgs),
    /// The RGB video lane (OpenH264 as deixis runs it) beside x264, SVT-AV1, libaom and rav1e:
    /// size, Y PSNR and CPU per frame on study frames and a photograph's pan.
    Video(video::VideoArgs),
    /// deixis beside ROS 1's rosbag, a hand-written Python recorder and the ceilings.
    Peers(peers::PeersArgs),
    /// A lab's load (3 RGB-D cameras at 640 x 480 and 30 Hz, hands, speech, the Panda, a
    /// microphone) into one recorder: loss, rates and each process's CPU.
    LabLoad(lab_load::LabLoadArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Publish(args) => record::publish(&args),
        Command::Count(args) => record::count(&args),
        Command::Record(args) => record::suite(&args),
        Command::Panda(args) => panda::run(&args),
        Command::Study(args) => study::run(&args),
        Command::Planner(args) => planner::run(&args),
        Command::Referent(args) => referent::run(&args),
        Command::Landmarks(args) => landmarks::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Play(args) => play::run(&args),
        Command::Tls(args) => tls::run(&args),
        Command::Arrivals(args) => play::arrivals(&args),
        Command::Peers(args) => peers::run(&args),
        Command::Compression(args) => compression::run(&args),
        Command::Depth(args) => depth::run(&args),
        Command::Video(args) => video::run(&args),
        Command::PeersInfo(args) => peers::info(&args),
        Command::LabLoad(args) => lab_load::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
