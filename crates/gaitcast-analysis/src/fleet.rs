//! The deployment page's data: each suit with the model it serves, the aliases naming it and
//! its deployments (newest first), and every alias change; from the registry's `fleet` view,
//! `deployments` and the alias log.

use gaitcast_registry::Registry;
use gaitcast_report::{AliasRow, FleetData, FleetDeployment, FleetSuit};

use crate::error::AnalysisError;

/// Gathers the deployment page of `reg`.
pub fn gather(reg: &Registry) -> Result<FleetData, AnalysisError> {
    let text = |v: Option<&gaitcast_registry::Value>| v.and_then(|v| v.as_str()).map(str::to_owned);
    let fleet = reg.query_with(
        "SELECT suit, serving, aliases, last_outcome, CAST(last_at AS VARCHAR) FROM fleet ORDER BY suit",
        &[],
    )?;
    let mut suits = Vec::new();
    for row in &fleet.rows {
        let suit = text(row.first()).unwrap_or_default();
        let deployments = reg
            .deployments_for(suit.as_str())?
            .into_iter()
            .rev()
            .map(|d| FleetDeployment {
                id: d.id,
                published_at: d.published_at,
                model_id: d.model_id,
                outcome: d.outcome,
                detail: d.detail.unwrap_or_default(),
            })
            .collect();
        suits.push(FleetSuit {
            serving: text(row.get(1)),
            aliases: text(row.get(2)),
            last_outcome: text(row.get(3)).unwrap_or_default(),
            last_at: text(row.get(4)).unwrap_or_default(),
            suit,
            deployments,
        });
    }
    // The whole alias log, read once: by alias, each alias's changes in order, its last one
    // what it names now.
    let mut changes = reg.alias_changes()?;
    changes.sort_by(|a, b| (&a.alias, a.id).cmp(&(&b.alias, b.id)));
    let aliases = changes
        .iter()
        .enumerate()
        .map(|(i, change)| AliasRow {
            current: changes
                .get(i + 1)
                .is_none_or(|next| next.alias != change.alias),
            id: change.id,
            alias: change.alias.clone(),
            model_id: change.model_id.clone(),
            set_at: change.set_at.clone(),
            note: change.note.clone().unwrap_or_default(),
        })
        .collect();
    Ok(FleetData { suits, aliases })
}
