//! What a restarted node takes back from its state folder: the highest sequence it accepted
//! (`sequence.json`) and the model `current.json` points at, verified again against the present
//! trust store (see the module docs of [`crate::node`]).

use std::fs;
use std::sync::atomic::Ordering;

use gaitcast_layout::SuitLayout;

use super::{CurrentFile, Installed, SequenceFile, Shared};
use crate::bundle::{self, Policy};

/// Restores the persisted state into `shared`: the larger of `sequence.json`'s number and the
/// restored bundle's own, and the model when it still verifies. Why a model was not restored
/// goes to `warnings`.
pub(super) fn restore_state(
    layout: &SuitLayout,
    policy: &Policy,
    device: &str,
    shared: &Shared,
    warnings: &mut Vec<String>,
) {
    let persisted = fs::read(layout.sequence())
        .ok()
        .and_then(|b| serde_json::from_slice::<SequenceFile>(&b).ok())
        .map_or(0, |s| s.highest);
    shared.highest.store(persisted, Ordering::SeqCst);
    if let Some(installed) = restore(layout, policy, device, warnings) {
        shared
            .highest
            .fetch_max(installed.manifest.sequence, Ordering::SeqCst);
        shared.install(installed);
    }
}

/// The model `current.json` points at, verified again; `None` when there is none, the pointer
/// names a folder outside `models/` (said in `warnings`), or it no longer passes (said too).
fn restore(
    state: &SuitLayout,
    policy: &Policy,
    device: &str,
    warnings: &mut Vec<String>,
) -> Option<Installed> {
    let text = fs::read_to_string(state.current()).ok()?;
    let pointer: CurrentFile = serde_json::from_str(&text).ok()?;
    let Some(folder) = state.resolve_model_folder(&pointer.folder) else {
        warnings.push(format!(
            "suit: {} points at {:?}, which is not a folder under {}/; starting without a model",
            state.current().display(),
            pointer.folder,
            SuitLayout::MODELS_DIR
        ));
        return None;
    };
    let bytes = fs::read(folder.join(SuitLayout::BUNDLE_FILE)).ok()?;
    let staging = state.staging("restore");
    let _ = fs::remove_dir_all(&staging);
    // Its own bundle again: no sequence to be above, no clock (see the module docs).
    let freshness = bundle::Freshness {
        device: device.to_string(),
        highest: None,
        newest: None,
        now_unix: None,
    };
    let result = bundle::verify(&bytes, policy, &freshness, &staging);
    let _ = fs::remove_dir_all(&staging);
    match result {
        Ok(v) => Some(Installed {
            manifest: v.manifest,
            model: v.model,
            sha256: v.sha256,
            since: pointer.since,
        }),
        Err(e) => {
            warnings.push(format!(
                "suit: the persisted model {} no longer verifies ({e}); starting without it",
                pointer.model_id
            ));
            None
        }
    }
}
