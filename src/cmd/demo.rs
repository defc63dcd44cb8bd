//! `deixis demo`: a short live session, every agent its own process, recorded and summarised.

use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};

use anyhow::Context as _;
use clap::Args;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the recording.
    #[arg(long, value_name = "DIR", default_value = "out/demo")]
    out: PathBuf,
    /// Seconds of live session.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
}

/// A free loopback TCP port (bound, then released for zenoh to take).
pub(crate) fn free_port() -> anyhow::Result<u16> {
    let listener =
        std::net::TcpListener::bind("127.0.0.1:0").context("cannot find a free loopback port")?;
    Ok(listener.local_addr()?.port())
}

/// Sends SIGINT to a child, as Ctrl-C would.
pub(crate) fn interrupt(child: &std::process::Child) -> anyhow::Result<()> {
    let status = Command::new("kill")
        .arg("-INT")
        .arg(child.id().to_string())
        .status()
        .context("cannot run kill")?;
    anyhow::ensure!(status.success(), "kill -INT {} failed", child.id());
    Ok(())
}

pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0,
        "--seconds must be positive"
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let exe = std::env::current_exe().context("cannot find the deixis executable")?;
    let file = args.out.join("demo.mcap");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    println!(
        "[1/3] recorder listening on {endpoint}, writing {}",
        file.display()
    );
    let mut recorder = Command::new(&exe)
        .args([
            "record",
            "--study",
            "demo",
            "--session",
            "s1",
            "--participant",
            "P00",
            "--listen",
            &endpoint,
            "--out",
        ])
        .arg(&file)
        .stdout(Stdio::piped())
        .spawn()
        .context("cannot start the recorder")?;
    println!(
        "[2/3] fake-sensors: 3 RGB-D cameras at 30 Hz, hands and speech for {} s",
        args.seconds
    );
    let sensors = Command::new(&exe)
        .args([
            "agent",
            "fake-sensors",
            "--study",
            "demo",
            "--session",
            "s1",
            "--wait-for-recorder",
            "15",
            "--connect",
            &endpoint,
        ])
        .args(["--duration", &args.seconds.to_string()])
        .status();
    interrupt(&recorder)?;
    let output = recorder
        .wait_with_output()
        .context("recorder did not finish")?;
    let sensors = sensors.context("cannot start fake-sensors")?;
    anyhow::ensure!(sensors.success(), "fake-sensors failed ({sensors})");
    anyhow::ensure!(
        output.status.success(),
        "recorder failed ({})",
        output.status
    );
    print!("{}", String::from_utf8_lossy(&output.stdout));
    recorder = Command::new(&exe)
        .arg("info")
        .arg(&file)
        .spawn()
        .context("cannot run deixis info")?;
    println!("[3/3] summary of {}:", file.display());
    let status = recorder.wait()?;
    anyhow::ensure!(status.success(), "deixis info failed");
    Ok(ExitCode::SUCCESS)
}
