//! `springbead scenes`: the built-in scenes.

use clap::Args;

use crate::scene::registry;

#[derive(Args)]
pub(super) struct ScenesArgs {
    /// Print the list as one JSON line.
    #[arg(long)]
    json: bool,
}

pub(super) fn run(args: &ScenesArgs) -> anyhow::Result<()> {
    if args.json {
        let list: Vec<_> = registry::SCENES
            .iter()
            .map(|e| serde_json::json!({ "name": e.name, "summary": e.summary }))
            .collect();
        println!("{}", serde_json::to_string(&list)?);
    } else {
        for e in registry::SCENES {
            println!("{:<8} {}", e.name, e.summary);
        }
    }
    Ok(())
}
