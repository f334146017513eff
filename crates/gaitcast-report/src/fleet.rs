//! The deployment page (`reports/deployments.html`): which model each suit serves and which
//! aliases name it, each suit's deployments, and every alias with its changes.

use serde::Serialize;

use crate::error::Result;

/// One suit on the page.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FleetSuit {
    pub suit: String,
    /// The model of its last accepted deployment.
    pub serving: Option<String>,
    /// The aliases that name that model now, comma-separated.
    pub aliases: Option<String>,
    pub last_outcome: String,
    pub last_at: String,
    /// Its deployments, newest first.
    pub deployments: Vec<FleetDeployment>,
}

/// One deployment of a suit.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FleetDeployment {
    pub id: i64,
    pub published_at: String,
    pub model_id: String,
    pub outcome: String,
    pub detail: String,
}

/// One change of an alias.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AliasRow {
    pub id: i64,
    pub alias: String,
    pub model_id: String,
    pub set_at: String,
    pub note: String,
    /// Whether it is the alias's latest change (what the alias names now).
    pub current: bool,
}

/// Everything the deployment page shows.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FleetData {
    pub suits: Vec<FleetSuit>,
    /// Every alias change, by alias then in order.
    pub aliases: Vec<AliasRow>,
}

/// Renders the deployment page.
pub fn render_fleet(data: &FleetData) -> Result<String> {
    crate::render("fleet.html", data)
}
