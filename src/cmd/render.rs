//! `deixis render`: a picture of the simulated Panda and its world, optionally after running
//! a few primitives, for a visual check.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use deixis_panda::{Panda, Safety};
use deixis_schemas::Primitive;

use super::agent::Task;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The world.
    #[arg(long, value_enum, default_value = "fetch_tools")]
    task: Task,
    /// Primitives to run first, as JSON (`{"primitive":"pick_up_obj_at_pos","pos_m":[0.4,0.1,0.0125]}`),
    /// one per flag, in order.
    #[arg(long = "then", value_name = "JSON")]
    then: Vec<String>,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: &RenderArgs) -> anyhow::Result<ExitCode> {
    let mut panda = Panda::new(args.task.world(), Safety::default());
    for (i, text) in args.then.iter().enumerate() {
        let primitive: Primitive = serde_json::from_str(text)
            .with_context(|| format!("--then #{}: not a primitive: {text}", i + 1))?;
        panda
            .start(&primitive)
            .map_err(|f| anyhow::anyhow!("--then #{}: {:?}: {}", i + 1, f.reason, f.detail))?;
        panda.run_to_end();
    }
    let png = deixis_panda::render::render(&panda.state).to_png()?;
    std::fs::write(&args.out, png)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
