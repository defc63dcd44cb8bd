//! Helpers for the commands that start other processes: the demo and the benchmarks.

use std::process::{Child, Command};

/// A loopback TCP port nobody listens on (yet).
pub fn free_loopback_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// Sends SIGINT to a child, as Ctrl-C would.
pub fn interrupt(child: &Child) -> std::io::Result<()> {
    let status = Command::new("kill")
        .arg("-INT")
        .arg(child.id().to_string())
        .status()?;
    if status.success() {
        Ok(())
    } else {
        Err(std::io::Error::other(format!(
            "kill -INT {} failed",
            child.id()
        )))
    }
}
