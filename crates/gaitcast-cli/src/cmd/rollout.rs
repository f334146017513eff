//! `gaitcast publish` to a group of suits: each in turn, or in two stages (`--stage`), with
//! each suit's status.

use anyhow::Result;
use gaitcast_registry::{DeviceName, ModelEntry};

use super::bridge::{PublishArgs, publish_and_record};

/// A group publication: every suit in turn, or with `--stage` the first share of them, then the
/// rest only when each of those accepted with a fresh ack. Prints each suit's status; true when
/// every suit accepted.
pub(super) fn rollout(
    devices: &[DeviceName],
    entry: &ModelEntry,
    delta: i64,
    a: &PublishArgs,
) -> Result<bool> {
    let first = a.stage.map_or(devices.len(), |s| {
        ((s * devices.len() as f64).ceil() as usize).clamp(1, devices.len())
    });
    let stages: Vec<&[DeviceName]> = if first < devices.len() {
        vec![&devices[..first], &devices[first..]]
    } else {
        vec![devices]
    };
    let mut table: Vec<(String, usize, String, bool)> = Vec::new();
    let mut halted = None;
    for (k, stage) in stages.iter().enumerate() {
        if stages.len() > 1 {
            println!(
                "stage {} of {}: {} suit(s)",
                k + 1,
                stages.len(),
                stage.len()
            );
        }
        for device in stage.iter() {
            let note = if stages.len() > 1 {
                format!("rollout stage {} of {}; ", k + 1, stages.len())
            } else {
                String::new()
            };
            let published = publish_and_record(device, entry, delta, &a.lab, &note)?;
            let good = published.accepted && !published.stale;
            table.push((device.to_string(), k + 1, device_status(&published), good));
        }
        let bad: Vec<&str> = table
            .iter()
            .filter(|r| r.1 == k + 1 && !r.3)
            .map(|r| r.0.as_str())
            .collect();
        if !bad.is_empty() && k + 1 < stages.len() {
            halted = Some(format!(
                "halted after stage {}: {} did not accept with a fresh ack; the {} suit(s) of the next stage were left on what they serve",
                k + 1,
                bad.join(", "),
                stages[k + 1..].iter().map(|s| s.len()).sum::<usize>()
            ));
            for later in stages[k + 1..].iter().flat_map(|s| s.iter()) {
                table.push((
                    later.to_string(),
                    k + 2,
                    "not published (halted)".into(),
                    false,
                ));
            }
            break;
        }
    }
    println!(
        "rollout of {} to {} suit(s):",
        entry.model_id,
        devices.len()
    );
    let width = table.iter().map(|r| r.0.len()).max().unwrap_or(0);
    for (device, stage, status, _) in &table {
        println!("  {device:width$}  stage {stage}  {status}");
    }
    if let Some(why) = &halted {
        println!("{why}");
    }
    Ok(halted.is_none() && table.iter().all(|r| r.3))
}

/// One suit's outcome in a group publication, in words: `accepted`, `accepted but stale`,
/// `refused: <reason>`, `unreachable` (no answer: recorded `timeout`), or the recorded outcome.
fn device_status(p: &gaitcast_lab::publish::Published) -> String {
    match p.outcome.as_str() {
        _ if p.accepted && p.stale => "accepted but stale (no fresh timestamp statement)".into(),
        _ if p.accepted => "accepted".into(),
        "rejected" => format!("refused: {}", p.said),
        "timeout" => "unreachable (no answer before the timeout)".into(),
        other => format!("{other}: {}", p.said),
    }
}
