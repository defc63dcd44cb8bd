//! rerun output for deixis: the layer that turns sessions and simulated geometry into rerun
//! entities. Kept in its own crate so rerun's heavy dependency tree stays out of the agents.

/// A failure to create or write a rerun recording.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// rerun could not open the sink.
    #[error("cannot write rerun recording {path}: {reason}")]
    Sink {
        /// Why.
        reason: String,
        /// The .rrd file.
        path: std::path::PathBuf,
    },
}

/// Opens a recording stream that saves to an `.rrd` file.
pub fn save_to(
    application: &str,
    path: &std::path::Path,
) -> Result<rerun::RecordingStream, ViewError> {
    let id =
        rerun::ApplicationId::try_from(application.to_string()).map_err(|e| ViewError::Sink {
            reason: format!("application id {application:?}: {e}"),
            path: path.to_path_buf(),
        })?;
    rerun::RecordingStreamBuilder::new(id)
        .save(path)
        .map_err(|e| ViewError::Sink {
            reason: e.to_string(),
            path: path.to_path_buf(),
        })
}
