//! The re-run's output: the session file written as the components produce it, and its
//! provenance (the input's hash, what was swapped, what ran anew and each build).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Read;
use std::path::Path;

use deixis_recordings::{ChannelClass, SessionWriter};
use deixis_schemas::EventKind;
use sha2::Digest;

use super::diff::{Collector, Divergence};
use super::ReplayError;
use crate::pipeline::Swaps;

/// The output file and what the re-run produced.
pub(super) struct Out {
    pub(super) writer: SessionWriter<std::io::BufWriter<std::fs::File>>,
    pub(super) replayed: Collector,
    /// The first divergence of the compared streams, once found.
    pub(super) first_divergence: Option<Divergence>,
    pub(super) error: Option<String>,
    pub(super) prefix: String,
    /// Recorded inputs the driver refused (they did not decode).
    pub(super) rejected: u64,
}

impl Out {
    pub(super) fn component(&mut self, m: &deixis_runtime::Outgoing) {
        self.replayed.see(&m.stream, &m.payload, m.stamp_ns);
        let class =
            EventKind::of_stream(&m.stream).map_or(ChannelClass::Unknown, ChannelClass::Known);
        let topic = format!("{}{}", self.prefix, m.stream);
        self.kept(&topic, class, &m.payload, m.stamp_ns, m.stamp_ns, m.id.seq);
    }

    pub(super) fn kept(
        &mut self,
        topic: &str,
        class: ChannelClass,
        data: &[u8],
        publish: u64,
        log: u64,
        seq: u64,
    ) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self
            .writer
            .write(topic, class, data, log, publish, seq)
            .and_then(|()| self.writer.tick(log))
        {
            self.error = Some(e.to_string());
        }
    }
}

fn sha256(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    }))
}

/// The re-run's provenance: its input (name and SHA-256), what was swapped, what ran anew,
/// each component's build and the replayer's version.
pub(super) fn provenance(
    input: &Path,
    swaps: &Swaps,
    anew: &[String],
    builds: &BTreeMap<String, String>,
) -> Result<BTreeMap<String, String>, ReplayError> {
    let mut provenance = BTreeMap::new();
    provenance.insert(
        "input".to_string(),
        input
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
    );
    provenance.insert(
        "input_sha256".to_string(),
        sha256(input).map_err(|e| ReplayError::Input {
            path: input.into(),
            reason: e.to_string(),
        })?,
    );
    provenance.insert("swapped".to_string(), swaps.describe().join(","));
    provenance.insert("anew".to_string(), anew.join(","));
    for (id, build) in builds {
        provenance.insert(format!("build.{id}"), build.clone());
    }
    provenance.insert(
        "replayer".to_string(),
        format!("deixis-replay/{}", env!("CARGO_PKG_VERSION")),
    );
    Ok(provenance)
}
