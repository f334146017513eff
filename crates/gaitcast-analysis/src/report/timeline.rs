//! The paper's Fig. 6: the target-window probabilities over a span around a mode change.

use super::*;

/// The paper's Fig. 6: the first network run's model on its test user's first sequence, over a
/// 14 s span around the first change of walking mode.
pub(super) fn timeline(
    registry: &Path,
    runs: &[RunInfo],
    ds: &Dataset,
) -> Result<Option<Timeline>, AnalysisError> {
    let Some(run) = runs.iter().find(|r| {
        r.status == "done" && r.arch != "random-forest" && r.user.is_some() && r.arm.is_none()
    }) else {
        return Ok(None);
    };
    let user = run.user.clone().unwrap_or_default();
    let Some(entry) = ds.manifest.sequences.iter().find(|s| s.user == user) else {
        return Ok(None);
    };
    let seq = ds.load(entry)?;
    // Any stored model replays through the one interface (the figure keeps to networks: a
    // forest estimates offset 0 only).
    let model =
        gaitcast_models::Predictor::load(RegistryLayout::new(registry).run_model(&run.run_id))?;
    let probs = model.predict_sequence(&seq)?;
    let w = model.target_window();
    let width = w.len();
    let half = w.half;
    // Centre on the first labelled mode change.
    let change = (1..seq.len())
        .find(|&i| {
            seq.labels[i] != seq.labels[i - 1]
                && seq.labels[i] != Label::Excluded
                && seq.labels[i - 1] != Label::Excluded
        })
        .unwrap_or(seq.len() / 2);
    let span = (14.0 * seq.rate_hz) as usize;
    let lo = change.saturating_sub(span / 2);
    let hi = (lo + span).min(seq.len());
    let k = change.min(hi.saturating_sub(1)) - lo;
    let estimates = (lo..hi)
        .map(|t| {
            gaitcast_eval::argmax(&probs[(t * width + half) * 3..(t * width + half) * 3 + 3]).ok()
        })
        .collect();
    let kk = lo + k;
    let window = WindowProbs {
        offsets: w.offsets().map(|o| o as i32).collect(),
        probs: (0..width)
            .map(|j| {
                probs[(kk * width + j) * 3..(kk * width + j) * 3 + 3]
                    .iter()
                    .map(|&v| v as f64)
                    .collect()
            })
            .collect(),
    };
    let signals = model
        .features()
        .iter()
        .filter_map(|f| {
            let col = seq.feature(f)?;
            Some(Signal {
                name: f.clone(),
                unit: Some(if f.contains("velocity") {
                    "deg/s".into()
                } else {
                    "deg".into()
                }),
                values: col[lo..hi].iter().map(|&v| v as f64).collect(),
            })
        })
        .collect();
    Ok(Some(Timeline {
        model: run.model.clone(),
        user: Some(user),
        sequence: Some(seq.id.clone()),
        t: (lo..hi).map(|t| t as f64 / seq.rate_hz).collect(),
        signals,
        k,
        input_window: model.input_window(),
        labels: seq.labels[lo..hi]
            .iter()
            .map(|l| l.class().map(|c| c.index()))
            .collect(),
        estimates,
        window_probs: Some(window),
        step_probs: Vec::new(),
    }))
}
