//! `deixis schemas`: writes the JSON Schemas shipped under schemas/json/.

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
pub fn rendered() -> Vec<(String, String)> {
    deixis_schemas::json_schemas()
        .into_iter()
        .map(|(name, schema)| {
            (
                format!("{name}.json"),
                serde_json::to_string_pretty(&schema).unwrap_or_default() + "\n",
            )
        })
        .collect()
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
