//! `gaitcast model alias set | list | history`: names that point at a model (`production`),
//! every change kept in the registry (`aliases.jsonl`, table `model_aliases`, views
//! `current_aliases` and `fleet`); `gaitcast publish @production` publishes what one names.

use anyhow::Result;
use clap::Subcommand;
use gaitcast_registry::{ModelRef, Registry};

use super::registry::{open_read, root, say_warnings};

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Model aliases: `set`, `list`, `history`.
    #[command(subcommand)]
    Alias(AliasCommand),
}

#[derive(Subcommand)]
pub enum AliasCommand {
    /// Point NAME at a model (any reference `publish` takes: an id or prefix, `@alias`,
    /// `experiment:model`, `best`); the change is appended to the registry's alias history.
    Set {
        name: String,
        model: String,
        /// Why, kept with the change.
        #[arg(long)]
        note: Option<String>,
    },
    /// Every alias and the model it names now.
    List,
    /// Every change of one alias, oldest first.
    History { name: String },
}

pub fn run(c: &ModelCommand) -> Result<()> {
    let ModelCommand::Alias(c) = c;
    match c {
        AliasCommand::Set { name, model, note } => {
            let reference: ModelRef = model.parse()?;
            let mut reg = Registry::open(root()?)?;
            let resolved = reg.resolve_model(&reference)?;
            let change = reg.set_alias(name, &resolved.entry.model_id, note.as_deref())?;
            say_warnings(reg.take_warnings());
            println!(
                "@{} → {} ({} {}; {}), change #{} at {}",
                change.alias,
                change.model_id,
                resolved.entry.experiment,
                resolved.entry.model,
                resolved.how,
                change.id,
                change.set_at
            );
        }
        AliasCommand::List => {
            let aliases = open_read()?.aliases()?;
            if aliases.is_empty() {
                println!("no alias is set (gaitcast model alias set NAME MODEL)");
            }
            for a in aliases {
                println!(
                    "@{}  {}  set {}{}",
                    a.alias,
                    a.model_id,
                    a.set_at,
                    a.note.map(|n| format!("  ({n})")).unwrap_or_default()
                );
            }
        }
        AliasCommand::History { name } => {
            let history = open_read()?.alias_history(name)?;
            if history.is_empty() {
                println!("@{name} was never set");
            }
            for a in history {
                println!(
                    "#{:<3} {}  {}{}",
                    a.id,
                    a.set_at,
                    a.model_id,
                    a.note.map(|n| format!("  ({n})")).unwrap_or_default()
                );
            }
        }
    }
    Ok(())
}
