//! `deixis schemas`: writes the schemas shipped under schemas/json/: every event type's JSON
//! Schema, and the protobuf `FileDescriptorSet` (`.fds`) of the camera frames, which travel as
//! protobuf (their JSON Schema describes their JSON form, as `deixis` prints them and as
//! recordings made before protobuf frames hold them).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;

#[derive(Args, Debug)]
pub struct SchemasArgs {
    /// Folder to write `<schema name>.json` files into.
    #[arg(long, value_name = "DIR", default_value = "schemas/json")]
    out: PathBuf,
    /// Print README's table of streams (made from the table in `schemas/src/stream.rs`)
    /// instead of writing the schema files.
    #[arg(long)]
    streams: bool,
}

/// The schema files' contents, by file name.
pub fn rendered() -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    for (name, schema) in deixis_schemas::json_schemas() {
        if let Some(set) = deixis_schemas::proto::file_descriptor_set(&name) {
            out.push((format!("{name}.fds"), set));
        }
        out.push((
            format!("{name}.json"),
            (serde_json::to_string_pretty(&schema).unwrap_or_default() + "\n").into_bytes(),
        ));
    }
    out
}

pub fn run(args: &SchemasArgs) -> anyhow::Result<ExitCode> {
    if args.streams {
        print!("{}", deixis_schemas::stream::markdown_table());
        return Ok(ExitCode::SUCCESS);
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    for (name, text) in rendered() {
        let path = args.out.join(&name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "wrote {} schemas into {}",
        rendered().len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
