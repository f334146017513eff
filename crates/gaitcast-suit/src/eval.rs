//! Offline evaluation of the suit pipeline on recorded, labelled sequences.
//!
//! [`evaluate_sequence`] runs exactly the online [`Pipeline`] over a sequence, sample by sample,
//! and scores what the controller would have done:
//!
//! - **Step classification.** Each [`StepEvent`] gets a ground-truth class: the majority of the
//!   scored labels over its span `T1 ..= T3` (T3 clipped to the sequence's end; ties go to the
//!   first class in SA, LG, SD order). A step whose span is mostly excluded (more than half of its
//!   samples `Excluded`: standing, other activities) has no truth and is not scored, but is kept
//!   in the records with `truth: None`. Accuracy is correct / scored.
//! - **Mode switches.** A ground-truth switch is a change between two scored classes along the
//!   labels, **ignoring excluded samples**: `LG, excluded…, SA` is a switch LG → SA, however long
//!   the excluded gap; the switch happens at the first sample of the new class (`sample`).
//!   Its latency is measured to the first step, of either leg, that is classified as the new
//!   class, among the steps that end (T3) at or after the switch and swing (T2) before the next
//!   switch:
//!   `latency_s = (T2 − switch sample) / rate`. Measured at T2, the instant the controller
//!   commits to the step's gain, it is negative when the step that contains the switch (its
//!   T2 before the label flips, its T3 after) is already classified as the new mode.
//!   `detection_latency_s` is the same against the sample where that T2 was detected (what an
//!   observer of the suit sees). A switch without such a step before the next switch (or the end
//!   of the sequence) is **missed**.
//! - **Steady and transition steps** (the field's step-level split; see below). Every scored
//!   step is `steady` or `transition`, and a transition step names its switch (`LG>SA`,
//!   `SA>LG`, `LG>SD`, `SD>LG`, …).
//! - **Lead or lag in steps.** Per switch, `lag_steps` counts steps (both legs, in T2 order)
//!   from the first new-mode step to the step that followed the switch, and `lag_s` the time
//!   between their T2s: negative when the switch was recognised *before* the first step of the
//!   new mode, 0 at that step, positive after it; `None` when the switch was missed or has no
//!   new-mode step.
//!
//! # Transition steps: the definition
//!
//! Gait-mode papers score decisions per step and split them into steady-state and transitional
//! steps; a transition counts as recognised in time when the new mode is decided before the
//! first step taken in it (Huang et al., IEEE TBME 58(10), 2011, the *transitional period* and
//! its *critical timing*; Camargo et al., IEEE TBME 68(5), 2021, who report steady and
//! transition accuracy separately). gaitcast's decision is the step class at T2, so its
//! version of the split reads, with the scored steps of a sequence in T2 order:
//!
//! 1. For a ground-truth switch A → B at sample `s`, the **first new-mode step** is the first
//!    scored step that ends at or after `s` (T3 ≥ `s`), swings before the next switch, and whose
//!    truth is B.
//! 2. Its **transition steps** are the scored step just before it (the step during which the
//!    change is prepared, still mostly A), the first new-mode step itself, and the scored step
//!    after it (the other leg's first step in B): three steps, tagged `A>B`. A step inside the
//!    span of two switches belongs to the earlier one.
//! 3. Every other scored step is **steady**.
//!
//! A switch without a new-mode step (its new mode too short or excluded) has no transition
//! steps and no lag.
//!
//! The records are plain structs with primitive fields, for Parquet or DuckDB.

use std::collections::BTreeMap;

use gaitcast_data::{Class, Label, Sequence};
use gaitcast_models::TrainedModel;

use crate::error::{Result, SuitError};
use crate::pipeline::{Pipeline, PipelineConfig, StepEvent, samples_from_sequence};

/// One classified step of a recorded sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    pub sequence: String,
    pub user: String,
    /// `left` or `right`.
    pub leg: &'static str,
    /// Sample indices in the sequence.
    pub t1: u64,
    pub t2: u64,
    pub t3: u64,
    pub detected_at: u64,
    /// The same in seconds from the sequence's start.
    pub t1_s: f64,
    pub t2_s: f64,
    pub t3_s: f64,
    pub detected_s: f64,
    /// Predicted class name (`SA`, `LG`, `SD`).
    pub class: &'static str,
    /// Ground-truth class name; `None` when the step is mostly excluded (not scored).
    pub truth: Option<&'static str>,
    /// `class == truth`, when scored.
    pub correct: Option<bool>,
    /// Mean probabilities over the step.
    pub p_sa: f32,
    pub p_lg: f32,
    pub p_sd: f32,
    /// `steady` or `transition` for a scored step (see the module docs); `None` when not scored.
    pub kind: Option<&'static str>,
    /// The switch a transition step belongs to, `from>to` (`LG>SA`); `None` for steady steps.
    pub transition: Option<&'static str>,
}

/// One ground-truth mode switch of a recorded sequence, and how the suit followed it.
#[derive(Debug, Clone, PartialEq)]
pub struct SwitchRecord {
    pub sequence: String,
    pub user: String,
    /// The first sample of the new mode, and its time (s).
    pub sample: u64,
    pub time_s: f64,
    /// Class names.
    pub from: &'static str,
    pub to: &'static str,
    /// Whether a step was classified as the new mode in time (not missed).
    pub detected: bool,
    /// That step's leg and T2 sample.
    pub step_leg: Option<&'static str>,
    pub step_t2: Option<u64>,
    /// `(T2 − sample) / rate`, seconds (see the module docs).
    pub latency_s: Option<f64>,
    /// `(detected_at − sample) / rate`, seconds.
    pub detection_latency_s: Option<f64>,
    /// The T2 of the first new-mode step (see the module docs); `None` when there is none.
    pub first_step_t2: Option<u64>,
    /// Steps from the first new-mode step to the step that followed the switch: negative when
    /// recognised before the first new-mode step. `None` when missed or without a new-mode step.
    pub lag_steps: Option<i64>,
    /// `(T2 of the following step − T2 of the first new-mode step) / rate`, seconds.
    pub lag_s: Option<f64>,
}

impl SwitchRecord {
    /// `from>to`, the name of its transition (`LG>SA`).
    pub fn transition(&self) -> &'static str {
        transition_name(self.from, self.to)
    }

    /// Recognised before the first step of the new mode.
    pub fn before_first_step(&self) -> bool {
        self.lag_steps.is_some_and(|lag| lag < 0)
    }
}

/// Aggregates over steps and switches.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EvalSummary {
    /// Steps classified, scored or not.
    pub n_steps: usize,
    /// Steps with a ground truth.
    pub n_scored: usize,
    pub n_correct: usize,
    /// `n_correct / n_scored`; `None` without scored steps.
    pub accuracy: Option<f64>,
    pub n_switches: usize,
    pub n_missed: usize,
    /// Over the detected switches, seconds.
    pub latency_median_s: Option<f64>,
    pub latency_mean_s: Option<f64>,
    /// Scored steps that are steady, and of them correct.
    pub n_steady: usize,
    pub n_steady_correct: usize,
    /// Scored steps that are transition steps, and of them correct.
    pub n_transition: usize,
    pub n_transition_correct: usize,
    /// Switches with a first new-mode step (those a lag can be measured for), and of them the
    /// ones recognised before that step.
    pub n_with_first_step: usize,
    pub n_before: usize,
    /// Median lag over the followed switches, in steps and seconds.
    pub lag_median_steps: Option<f64>,
    pub lag_median_s: Option<f64>,
}

impl EvalSummary {
    /// Correct / steady steps.
    pub fn steady_accuracy(&self) -> Option<f64> {
        ratio(self.n_steady_correct, self.n_steady)
    }

    /// Correct / transition steps.
    pub fn transition_accuracy(&self) -> Option<f64> {
        ratio(self.n_transition_correct, self.n_transition)
    }

    /// The share of switches (with a new-mode step) recognised before its first step.
    pub fn before_share(&self) -> Option<f64> {
        ratio(self.n_before, self.n_with_first_step)
    }
}

fn ratio(k: usize, n: usize) -> Option<f64> {
    (n > 0).then(|| k as f64 / n as f64)
}

/// Every transition name `from>to` of two distinct classes, in SA, LG, SD order of `from`.
pub const TRANSITIONS: [&str; 6] = ["SA>LG", "SA>SD", "LG>SA", "LG>SD", "SD>SA", "SD>LG"];

/// `from>to` for two class names (`LG`, `SA`): one of [`TRANSITIONS`], or `other` for a pair
/// that is not two distinct classes.
pub fn transition_name(from: &str, to: &str) -> &'static str {
    TRANSITIONS
        .iter()
        .find(|t| t.split_once('>') == Some((from, to)))
        .copied()
        .unwrap_or("other")
}

/// The evaluation of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceEval {
    pub sequence: String,
    pub user: String,
    pub n_samples: usize,
    pub rate_hz: f64,
    pub steps: Vec<StepRecord>,
    pub switches: Vec<SwitchRecord>,
    pub summary: EvalSummary,
}

/// Aggregates of one user's sequences.
#[derive(Debug, Clone, PartialEq)]
pub struct UserSummary {
    pub user: String,
    pub n_sequences: usize,
    pub summary: EvalSummary,
}

/// Runs the pipeline over `seq` with `model` (its rate must be the sequence's) and scores its
/// steps and the sequence's mode switches (see the module docs).
pub fn evaluate_sequence(
    model: &TrainedModel,
    seq: &Sequence,
    config: &PipelineConfig,
) -> Result<SequenceEval> {
    if (model.meta.rate_hz - seq.rate_hz).abs() > 1e-9 {
        return Err(SuitError::Input(format!(
            "sequence {} is sampled at {} Hz, the model at {} Hz",
            seq.id, seq.rate_hz, model.meta.rate_hz
        )));
    }
    let samples = samples_from_sequence(seq, &model.meta.features)?;
    let mut pipeline = Pipeline::new(model, config.clone())?;
    let mut steps = Vec::new();
    for sample in &samples {
        steps.extend(pipeline.push(sample)?.steps);
    }
    score_sequence(seq, &steps)
}

/// Scores step events against a sequence's labels (the part of [`evaluate_sequence`] after the
/// pipeline; step sample indices are the sequence's).
pub fn score_sequence(seq: &Sequence, steps: &[StepEvent]) -> Result<SequenceEval> {
    if !(seq.rate_hz.is_finite() && seq.rate_hz > 0.0) {
        return Err(SuitError::Input(format!(
            "sequence {} has sample rate {}",
            seq.id, seq.rate_hz
        )));
    }
    let rate = seq.rate_hz;
    let secs = |k: u64| k as f64 / rate;
    let user = seq.user.as_str().to_string();
    let mut ordered: Vec<&StepEvent> = steps.iter().collect();
    ordered.sort_by_key(|s| (s.t2, s.leg));
    let mut step_records: Vec<StepRecord> = ordered
        .iter()
        .map(|s| {
            let truth = step_truth(&seq.labels, s.t1, s.t3);
            StepRecord {
                sequence: seq.id.clone(),
                user: user.clone(),
                leg: s.leg.name(),
                t1: s.t1,
                t2: s.t2,
                t3: s.t3,
                detected_at: s.detected_at,
                t1_s: secs(s.t1),
                t2_s: secs(s.t2),
                t3_s: secs(s.t3),
                detected_s: secs(s.detected_at),
                class: s.class.name(),
                truth: truth.map(Class::name),
                correct: truth.map(|t| t == s.class),
                p_sa: s.probs[0],
                p_lg: s.probs[1],
                p_sd: s.probs[2],
                kind: truth.map(|_| "steady"),
                transition: None,
            }
        })
        .collect();

    let switches = true_switches(&seq.labels);
    let mut switch_records = Vec::with_capacity(switches.len());
    for (i, &(sample, from, to)) in switches.iter().enumerate() {
        let sample = sample as u64;
        let end = switches
            .get(i + 1)
            .map_or(u64::MAX, |&(next, _, _)| next as u64);
        let hit = ordered
            .iter()
            .position(|s| s.t3 >= sample && s.t2 < end && s.class == to);
        let first = step_records
            .iter()
            .position(|s| s.t3 >= sample && s.t2 < end && s.truth == Some(to.name()));
        if let Some(first) = first {
            tag_transition(
                &mut step_records,
                first,
                transition_name(from.name(), to.name()),
            );
        }
        let lag = hit.zip(first).map(|(h, f)| {
            let steps = h as i64 - f as i64;
            let seconds = (ordered[h].t2 as f64 - ordered[f].t2 as f64) / rate;
            (steps, seconds)
        });
        let hit = hit.map(|h| ordered[h]);
        let lat = |k: u64| (k as f64 - sample as f64) / rate;
        switch_records.push(SwitchRecord {
            sequence: seq.id.clone(),
            user: user.clone(),
            sample,
            time_s: secs(sample),
            from: from.name(),
            to: to.name(),
            detected: hit.is_some(),
            step_leg: hit.map(|s| s.leg.name()),
            step_t2: hit.map(|s| s.t2),
            latency_s: hit.map(|s| lat(s.t2)),
            detection_latency_s: hit.map(|s| lat(s.detected_at)),
            first_step_t2: first.map(|f| ordered[f].t2),
            lag_steps: lag.map(|(steps, _)| steps),
            lag_s: lag.map(|(_, seconds)| seconds),
        });
    }
    let summary = summarize(&step_records, &switch_records);
    Ok(SequenceEval {
        sequence: seq.id.clone(),
        user,
        n_samples: seq.len(),
        rate_hz: rate,
        steps: step_records,
        switches: switch_records,
        summary,
    })
}

/// Tags the scored step before `first`, `first` and the scored step after it as transition
/// steps of `name`, leaving a step already tagged (by an earlier switch) as it is.
fn tag_transition(steps: &mut [StepRecord], first: usize, name: &'static str) {
    let before = steps[..first].iter().rposition(|s| s.truth.is_some());
    let after = steps[first + 1..]
        .iter()
        .position(|s| s.truth.is_some())
        .map(|k| first + 1 + k);
    for k in [before, Some(first), after].into_iter().flatten() {
        let step = &mut steps[k];
        if step.transition.is_none() {
            step.kind = Some("transition");
            step.transition = Some(name);
        }
    }
}

/// The ground truth of a step spanning `t1 ..= t3` (clipped to the labels): the majority of its
/// scored labels, ties to the first class of [`Class::ALL`]; `None` when more than half of the
/// span is excluded or the span lies beyond the labels.
pub fn step_truth(labels: &[Label], t1: u64, t3: u64) -> Option<Class> {
    let len = labels.len() as u64;
    if t1 >= len || t1 > t3 {
        return None;
    }
    let span = &labels[t1 as usize..=t3.min(len - 1) as usize];
    let mut counts = [0usize; 3];
    let mut excluded = 0usize;
    for l in span {
        match l.class() {
            Some(c) => counts[c.index()] += 1,
            None => excluded += 1,
        }
    }
    if 2 * excluded > span.len() {
        return None;
    }
    let mut best = 0;
    for i in 1..3 {
        if counts[i] > counts[best] {
            best = i;
        }
    }
    (counts[best] > 0).then_some(Class::ALL[best])
}

/// The ground-truth mode switches of a label sequence, ignoring excluded samples:
/// `(first sample of the new class, from, to)`.
pub fn true_switches(labels: &[Label]) -> Vec<(usize, Class, Class)> {
    let mut out = Vec::new();
    let mut prev: Option<Class> = None;
    for (j, l) in labels.iter().enumerate() {
        if let Some(c) = l.class() {
            if let Some(p) = prev
                && p != c
            {
                out.push((j, p, c));
            }
            prev = Some(c);
        }
    }
    out
}

/// Accuracy over the scored steps, latency over the detected switches.
pub fn summarize(steps: &[StepRecord], switches: &[SwitchRecord]) -> EvalSummary {
    let n_scored = steps.iter().filter(|s| s.truth.is_some()).count();
    let n_correct = steps.iter().filter(|s| s.correct == Some(true)).count();
    let mut lat: Vec<f64> = switches.iter().filter_map(|s| s.latency_s).collect();
    lat.sort_by(f64::total_cmp);
    let count = |kind: &str, correct: bool| {
        steps
            .iter()
            .filter(|s| s.kind == Some(kind) && (!correct || s.correct == Some(true)))
            .count()
    };
    let mut lag_steps: Vec<f64> = switches
        .iter()
        .filter_map(|s| s.lag_steps.map(|l| l as f64))
        .collect();
    lag_steps.sort_by(f64::total_cmp);
    let mut lag_s: Vec<f64> = switches.iter().filter_map(|s| s.lag_s).collect();
    lag_s.sort_by(f64::total_cmp);
    EvalSummary {
        n_steady: count("steady", false),
        n_steady_correct: count("steady", true),
        n_transition: count("transition", false),
        n_transition_correct: count("transition", true),
        n_with_first_step: switches
            .iter()
            .filter(|s| s.first_step_t2.is_some())
            .count(),
        n_before: switches.iter().filter(|s| s.before_first_step()).count(),
        lag_median_steps: median(&lag_steps),
        lag_median_s: median(&lag_s),
        n_steps: steps.len(),
        n_scored,
        n_correct,
        accuracy: (n_scored > 0).then(|| n_correct as f64 / n_scored as f64),
        n_switches: switches.len(),
        n_missed: switches.iter().filter(|s| !s.detected).count(),
        latency_median_s: median(&lat),
        latency_mean_s: (!lat.is_empty()).then(|| lat.iter().sum::<f64>() / lat.len() as f64),
    }
}

/// One transition's steps: how many, and how many were correct.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransitionCount {
    /// `from>to` (one of [`TRANSITIONS`]).
    pub transition: &'static str,
    pub steps: usize,
    pub correct: usize,
}

/// The transition steps per transition, in [`TRANSITIONS`] order, those with steps only.
pub fn by_transition(steps: &[StepRecord]) -> Vec<TransitionCount> {
    TRANSITIONS
        .iter()
        .map(|&t| {
            let of: Vec<&StepRecord> = steps.iter().filter(|s| s.transition == Some(t)).collect();
            TransitionCount {
                transition: t,
                steps: of.len(),
                correct: of.iter().filter(|s| s.correct == Some(true)).count(),
            }
        })
        .filter(|c| c.steps > 0)
        .collect()
}

/// Pools sequences into one summary (steps and switches of all of them).
pub fn pool(evals: &[SequenceEval]) -> EvalSummary {
    let steps: Vec<StepRecord> = evals.iter().flat_map(|e| e.steps.clone()).collect();
    let switches: Vec<SwitchRecord> = evals.iter().flat_map(|e| e.switches.clone()).collect();
    summarize(&steps, &switches)
}

/// Pools sequences per user, users in order.
pub fn per_user(evals: &[SequenceEval]) -> Vec<UserSummary> {
    let mut by_user: BTreeMap<&str, Vec<SequenceEval>> = BTreeMap::new();
    for e in evals {
        by_user.entry(e.user.as_str()).or_default().push(e.clone());
    }
    by_user
        .into_iter()
        .map(|(user, evals)| UserSummary {
            user: user.to_string(),
            n_sequences: evals.len(),
            summary: pool(&evals),
        })
        .collect()
}

fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

#[cfg(test)]
mod suit_tests {
    use super::*;
    use crate::pipeline::suit_tests::{tiny_model, walking_sequence};
    use crate::pipeline::{Controller, Leg};
    use crate::pipeline::{Output, samples_from_sequence};

    const N: usize = 60;

    /// Runs the controller over `seq` with an oracle model that, at sample `k`, reports at offset
    /// `o` the label at `k + o − lag` (one-hot; uniform where excluded or outside the sequence,
    /// so that the step's mean ranks the classes as the majority of its scored labels does).
    fn oracle_steps(seq: &Sequence, lag: i64) -> Vec<StepEvent> {
        let mut c = Controller::new(&PipelineConfig::default(), seq.rate_hz, N).expect("valid");
        let samples = samples_from_sequence(seq, &[]).expect("columns");
        let mut steps = Vec::new();
        for (k, s) in samples.iter().enumerate() {
            let mut w = Vec::with_capacity((2 * N + 1) * 3);
            for o in -(N as i64)..=N as i64 {
                let t = k as i64 + o - lag;
                let class = usize::try_from(t)
                    .ok()
                    .and_then(|t| seq.labels.get(t))
                    .and_then(|l| l.class());
                let row = match class {
                    Some(c) => {
                        let mut row = [0.0f32; 3];
                        row[c.index()] = 1.0;
                        row
                    }
                    None => [1.0 / 3.0; 3],
                };
                w.extend_from_slice(&row);
            }
            let out: Output = c.push(s, &w).expect("valid");
            steps.extend(out.steps);
        }
        steps
    }

    /// 600 samples: excluded (standing) 0..30, LG 30..300, SA 300..450, excluded 450..480,
    /// SD 480..600.
    fn labelled() -> Sequence {
        let mut labels = vec![Label::Excluded; 30];
        labels.extend(vec![Label::Class(Class::LG); 270]);
        labels.extend(vec![Label::Class(Class::SA); 150]);
        labels.extend(vec![Label::Excluded; 30]);
        labels.extend(vec![Label::Class(Class::SD); 120]);
        walking_sequence("hand", 600, labels)
    }

    #[test]
    fn eval_switches_and_truth_by_construction() {
        let seq = labelled();
        assert_eq!(
            true_switches(&seq.labels),
            vec![(300, Class::LG, Class::SA), (480, Class::SA, Class::SD)]
        );
        // Majority over the span; mostly excluded: none; beyond the end: none.
        assert_eq!(step_truth(&seq.labels, 290, 305), Some(Class::LG));
        assert_eq!(step_truth(&seq.labels, 295, 315), Some(Class::SA));
        assert_eq!(step_truth(&seq.labels, 0, 40), None);
        assert_eq!(step_truth(&seq.labels, 440, 470), None);
        assert_eq!(step_truth(&seq.labels, 590, 700), Some(Class::SD));
        assert_eq!(step_truth(&seq.labels, 700, 710), None);
        // A tie goes to the first class in SA, LG, SD order.
        assert_eq!(step_truth(&seq.labels, 296, 303), Some(Class::SA));
    }

    #[test]
    fn eval_hand_made_steps_give_known_accuracy_and_latency() {
        let seq = labelled();
        let step = |leg, t1, t2, t3, class| StepEvent {
            leg,
            t1,
            t2,
            t3,
            detected_at: t2 + 2,
            class,
            probs: [0.0; 3],
        };
        let steps = vec![
            step(Leg::Left, 250, 270, 283, Class::LG),  // LG, correct
            step(Leg::Right, 268, 287, 300, Class::LG), // LG (majority), correct
            step(Leg::Left, 285, 303, 316, Class::SA),  // SA truth, correct: switch, T2 303
            step(Leg::Right, 300, 320, 333, Class::LG), // SA truth, wrong
            step(Leg::Left, 10, 25, 38, Class::LG),     // mostly excluded: not scored
            step(Leg::Right, 490, 510, 523, Class::SA), // SD truth, wrong; switch to SD missed
        ];
        let e = score_sequence(&seq, &steps).expect("scores");
        let s = e.summary;
        assert_eq!((s.n_steps, s.n_scored, s.n_correct), (6, 5, 3));
        assert_eq!(s.accuracy, Some(0.6));
        assert_eq!((s.n_switches, s.n_missed), (2, 1));
        let sw = &e.switches[0];
        assert!(sw.detected);
        assert_eq!(
            (sw.from, sw.to, sw.step_leg, sw.step_t2),
            ("LG", "SA", Some("left"), Some(303))
        );
        assert!((sw.latency_s.expect("detected") - 0.1).abs() < 1e-12);
        assert!((sw.detection_latency_s.expect("detected") - 5.0 / 30.0).abs() < 1e-12);
        assert!(!e.switches[1].detected && e.switches[1].latency_s.is_none());
        assert_eq!(s.latency_median_s, Some(0.1));
        // Records are in T2 order, with times.
        assert_eq!(e.steps[0].t2, 25);
        assert_eq!(e.steps[0].truth, None);
        assert!((e.steps[1].t2_s - 9.0).abs() < 1e-12);
        // Step-level: the step before the first new-mode step (303), that step and the next are
        // LG>SA transition steps; the first SD step is SA>SD's; the LG step at 270 is steady.
        let kinds: Vec<(u64, Option<&str>, Option<&str>)> = e
            .steps
            .iter()
            .map(|s| (s.t2, s.kind, s.transition))
            .collect();
        assert_eq!(
            kinds,
            vec![
                (25, None, None),
                (270, Some("steady"), None),
                (287, Some("transition"), Some("LG>SA")),
                (303, Some("transition"), Some("LG>SA")),
                (320, Some("transition"), Some("LG>SA")),
                (510, Some("transition"), Some("SA>SD")),
            ]
        );
        assert_eq!((s.n_steady, s.n_steady_correct), (1, 1));
        assert_eq!((s.n_transition, s.n_transition_correct), (4, 2));
        assert_eq!(
            by_transition(&e.steps),
            vec![
                TransitionCount {
                    transition: "SA>SD",
                    steps: 1,
                    correct: 0
                },
                TransitionCount {
                    transition: "LG>SA",
                    steps: 3,
                    correct: 2
                },
            ]
        );
        // LG>SA followed at its first new-mode step (lag 0); SA>SD missed (no lag).
        assert_eq!(
            (sw.first_step_t2, sw.lag_steps, sw.lag_s),
            (Some(303), Some(0), Some(0.0))
        );
        assert!(!sw.before_first_step());
        assert_eq!(e.switches[1].first_step_t2, Some(510));
        assert_eq!(e.switches[1].lag_steps, None);
        assert_eq!((s.n_with_first_step, s.n_before), (2, 0));
        assert_eq!(s.before_share(), Some(0.0));
        // A step containing the switch, classified early: negative latency.
        let early = vec![step(Leg::Left, 280, 295, 308, Class::SA)];
        let e = score_sequence(&seq, &early).expect("scores");
        assert!((e.switches[0].latency_s.expect("detected") + 5.0 / 30.0).abs() < 1e-12);
        // Its truth is still LG (20 of 29 samples), so with the first SA step after it the
        // switch was recognised one step before the new mode's first step.
        let ahead = vec![
            step(Leg::Left, 280, 295, 308, Class::SA),
            step(Leg::Right, 295, 312, 330, Class::SA),
        ];
        let a = score_sequence(&seq, &ahead).expect("scores");
        let w = &a.switches[0];
        assert_eq!((w.first_step_t2, w.lag_steps), (Some(312), Some(-1)));
        assert!((w.lag_s.expect("lag") + 17.0 / 30.0).abs() < 1e-12);
        assert!(w.before_first_step());
        assert_eq!(a.summary.before_share(), Some(1.0));
        assert_eq!(a.summary.transition_accuracy(), Some(0.5));
        assert_eq!(w.transition(), "LG>SA");
        assert_eq!(transition_name("LG", "LG"), "other");
        // Per-user pooling.
        let both = per_user(&[e.clone(), e]);
        assert_eq!(both.len(), 1);
        assert_eq!((both[0].n_sequences, both[0].summary.n_switches), (2, 4));
    }

    #[test]
    fn eval_oracle_controller_classifies_every_step() {
        // A perfect oracle: every scored step right, both switches found within a step.
        let seq = labelled();
        let steps = oracle_steps(&seq, 0);
        let e = score_sequence(&seq, &steps).expect("scores");
        let s = e.summary;
        assert!(s.n_scored >= 30, "{s:?}");
        assert_eq!(s.accuracy, Some(1.0), "{:?}", e.steps);
        assert_eq!(s.n_missed, 0);
        for sw in &e.switches {
            let l = sw.latency_s.expect("detected");
            // Within one stride (1.1 s) either way.
            assert!(l.abs() <= 1.1, "{sw:?}");
        }
        // A model that lags by 1.5 s detects the switches later, by about that lag.
        let late = score_sequence(&seq, &oracle_steps(&seq, 45)).expect("scores");
        for (a, b) in e.switches.iter().zip(&late.switches) {
            let (a, b) = (a.latency_s.expect("found"), b.latency_s.expect("found"));
            assert!(b > a + 0.5, "lagging oracle: {b} vs {a}");
        }
        assert!(late.summary.accuracy.expect("scored") < 1.0);
    }

    #[test]
    fn eval_sequence_runs_the_pipeline_and_checks_the_rate() {
        let model = tiny_model(7, 10);
        let seq = labelled();
        let e = evaluate_sequence(&model, &seq, &PipelineConfig::default()).expect("evaluates");
        assert_eq!(e.n_samples, 600);
        assert!(e.summary.n_steps >= 28, "{:?}", e.summary);
        assert_eq!(e.summary.n_switches, 2);
        let mut slow = seq.clone();
        slow.rate_hz = 60.0;
        let err = evaluate_sequence(&model, &slow, &PipelineConfig::default())
            .expect_err("rate mismatch")
            .to_string();
        assert!(err.contains("60"), "{err}");
    }
}
