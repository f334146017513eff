//! The suit pipeline, one sample at a time: streaming TCN → current step → reference.
//!
//! This is the closed loop of the paper's Fig. 2 without the PID: per sample,
//!
//! 1. the TCN ([`TcnStreamer`]) turns the model's features into the target-window
//!    probabilities, offsets `−N ..= N`;
//! 2. a [`PhaseEstimator`] per leg reads that leg's thigh angle and velocity and reports T1 / T2
//!    (with the predicted T3) as they are detected;
//! 3. at a T2, the step is classified from the window emitted at that sample
//!    ([`estimate_step`], a [`StepEvent`]), and that class sets the leg's assistance gain;
//! 4. the [`ReferenceGenerator`] gives each leg's motor reference.
//!
//! [`Controller`] is steps 2–4 fed with windows computed elsewhere (the paper runs the network on
//! a Jetson and the controller on a microcontroller; tests feed hand-made windows).
//! [`Pipeline`] owns the streamer too, and keeps the last input window of raw samples so that
//! [`Pipeline::swap_model`] can install new weights between two samples and replay that history
//! into the new streamer: its next output is what it would have been had it run from the start
//! (the TCN's output depends on its receptive field only). Gait phase and step history are not
//! touched by a swap.
//!
//! A T2 without a T1 in the last `max_stride_s` (the first swing after standing, or at the start)
//! classifies no step: that swing keeps the leg's last class (level ground when there is none).
//!
//! Sample indices count from the first sample pushed (0).

use std::collections::VecDeque;

use gaitcast_data::{Class, Sequence};
use gaitcast_models::{Architecture, TcnStreamer, TrainedModel};
use serde::{Deserialize, Serialize};

use crate::error::{Result, SuitError};
use crate::phase::{GaitEvent, LegPhase, PhaseConfig, PhaseEstimator};
use crate::reference::{ReferenceConfig, ReferenceGenerator};
use crate::step::{argmax, estimate_step, probs_at};

/// The column names read for the legs' angles and velocities.
pub const LEFT_ANGLE: &str = "left_thigh_angle";
pub const RIGHT_ANGLE: &str = "right_thigh_angle";
pub const LEFT_VELOCITY: &str = "left_thigh_velocity";
pub const RIGHT_VELOCITY: &str = "right_thigh_velocity";

/// A leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Leg {
    Left,
    Right,
}

impl Leg {
    /// Both legs, in the order of the per-leg arrays of [`Output`].
    pub const BOTH: [Leg; 2] = [Leg::Left, Leg::Right];

    /// `left` or `right`.
    pub fn name(self) -> &'static str {
        match self {
            Leg::Left => "left",
            Leg::Right => "right",
        }
    }

    /// 0 for the left leg, 1 for the right.
    pub fn index(self) -> usize {
        match self {
            Leg::Left => 0,
            Leg::Right => 1,
        }
    }
}

/// One leg's thigh signals at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegSample {
    /// Thigh angle, degrees, flexion positive.
    pub angle_deg: f32,
    /// Thigh angular velocity, deg/s; derived from the angle when absent.
    pub velocity_dps: Option<f32>,
}

/// One sample of the suit's sensors.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The model's input features, in the model's order ([`Pipeline::features`]).
    pub features: Vec<f32>,
    pub left: LegSample,
    pub right: LegSample,
}

impl Sample {
    /// The signals of `leg`.
    pub fn leg(&self, leg: Leg) -> &LegSample {
        match leg {
            Leg::Left => &self.left,
            Leg::Right => &self.right,
        }
    }
}

/// A classified step: emitted at the sample where its T2 is detected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvent {
    pub leg: Leg,
    /// Start of stance (sample index).
    pub t1: u64,
    /// Transition to swing.
    pub t2: u64,
    /// Predicted end of swing.
    pub t3: u64,
    /// The sample where T2 was detected, whose target window was averaged.
    pub detected_at: u64,
    pub class: Class,
    /// Mean probabilities over the step, [`Class::ALL`] order.
    pub probs: [f32; 3],
}

/// What the pipeline says after a sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// The sample's index.
    pub index: u64,
    /// The probabilities at offset 0 (now), [`Class::ALL`] order.
    pub probs_now: [f32; 3],
    /// Their argmax.
    pub class_now: Class,
    /// The gait events detected at this sample, per leg.
    pub gait_events: Vec<(Leg, GaitEvent)>,
    /// The steps classified at this sample (at most one per leg).
    pub steps: Vec<StepEvent>,
    /// Per leg ([`Leg::index`]): the phase after this sample.
    pub phase: [LegPhase; 2],
    /// Per leg: the class of the leg's current (last classified) step.
    pub step_class: [Option<Class>; 2],
    /// Per leg: the motor reference.
    pub reference: [f64; 2],
}

/// Settings of the whole pipeline: `phase:` and `reference:` sections.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct PipelineConfig {
    pub phase: PhaseConfig,
    pub reference: ReferenceConfig,
}

impl PipelineConfig {
    pub fn check(&self) -> Result<()> {
        self.phase.check()?;
        self.reference.check()
    }
}

/// Gait phase, step estimation and reference, fed with target windows computed elsewhere.
#[derive(Debug, Clone)]
pub struct Controller {
    half: usize,
    legs: [PhaseEstimator; 2],
    class: [Option<Class>; 2],
    reference: ReferenceGenerator,
    next: u64,
}

impl Controller {
    /// A controller for samples at `rate_hz` and target windows of half-width `target_half` (N).
    pub fn new(config: &PipelineConfig, rate_hz: f64, target_half: usize) -> Result<Self> {
        config.check()?;
        let leg = || PhaseEstimator::new(config.phase.clone(), rate_hz);
        Ok(Self {
            half: target_half,
            legs: [leg()?, leg()?],
            class: [None; 2],
            reference: ReferenceGenerator::new(config.reference.clone())?,
            next: 0,
        })
    }

    /// N.
    pub fn target_half(&self) -> usize {
        self.half
    }

    /// Changes N, for a model with another target window (takes effect at the next sample).
    pub fn set_target_half(&mut self, half: usize) {
        self.half = half;
    }

    /// Samples pushed so far (the index of the next one).
    pub fn samples_seen(&self) -> u64 {
        self.next
    }

    /// Checks a sample's leg signals without changing anything.
    pub fn check_sample(&self, sample: &Sample) -> Result<()> {
        for leg in Leg::BOTH {
            let s = sample.leg(leg);
            if !s.angle_deg.is_finite() || s.velocity_dps.is_some_and(|v| !v.is_finite()) {
                return Err(SuitError::Input(format!(
                    "sample {}: {} thigh angle {} / velocity {:?} must be finite",
                    self.next,
                    leg.name(),
                    s.angle_deg,
                    s.velocity_dps
                )));
            }
        }
        Ok(())
    }

    /// One sample and the target window emitted for it, `[2N+1][3]` in [`Class::ALL`] order.
    /// Nothing changes when an error is returned.
    pub fn push(&mut self, sample: &Sample, window: &[f32]) -> Result<Output> {
        self.check_sample(sample)?;
        let probs_now = probs_at(window, self.half, 0)?;
        let k = self.next;
        let mut gait_events = Vec::new();
        let mut steps = Vec::new();
        for leg in Leg::BOTH {
            let s = sample.leg(leg);
            let event = self.legs[leg.index()]
                .push(f64::from(s.angle_deg), s.velocity_dps.map(f64::from))?;
            let Some(event) = event else { continue };
            gait_events.push((leg, event));
            if let GaitEvent::T2 {
                t1: Some(t1),
                t2,
                t3,
            } = event
                && let Some(step) = estimate_step(window, self.half, t1, t3, k)?
            {
                self.class[leg.index()] = Some(step.class);
                steps.push(StepEvent {
                    leg,
                    t1,
                    t2,
                    t3,
                    detected_at: k,
                    class: step.class,
                    probs: step.probs,
                });
            }
        }
        let phase = [self.legs[0].phase(), self.legs[1].phase()];
        let reference = [
            self.reference.value(&phase[0], self.class[0], k),
            self.reference.value(&phase[1], self.class[1], k),
        ];
        self.next += 1;
        Ok(Output {
            index: k,
            probs_now,
            class_now: argmax(&probs_now),
            gait_events,
            steps,
            phase,
            step_class: self.class,
            reference,
        })
    }
}

/// The streaming pipeline: a TCN and a [`Controller`] (see the module docs).
#[derive(Debug, Clone)]
pub struct Pipeline {
    config: PipelineConfig,
    features: Vec<String>,
    rate_hz: f64,
    stream: TcnStreamer,
    controller: Controller,
    /// The last `history_len` raw feature vectors, oldest first.
    history: VecDeque<Vec<f32>>,
    history_len: usize,
}

impl Pipeline {
    /// A pipeline around a trained TCN (other architectures cannot stream).
    pub fn new(model: &TrainedModel, config: PipelineConfig) -> Result<Self> {
        check_model(model)?;
        let stream = TcnStreamer::new(model)?;
        let half = model.meta.architecture.target_half();
        let controller = Controller::new(&config, model.meta.rate_hz, half)?;
        let history_len = model.meta.architecture.input_window();
        Ok(Self {
            config,
            features: model.meta.features.clone(),
            rate_hz: model.meta.rate_hz,
            stream,
            controller,
            history: VecDeque::with_capacity(history_len + 1),
            history_len,
        })
    }

    /// The features a [`Sample`] carries, in order.
    pub fn features(&self) -> &[String] {
        &self.features
    }

    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// N of the installed model.
    pub fn target_half(&self) -> usize {
        self.controller.target_half()
    }

    /// Samples pushed so far (the index of the next one).
    pub fn samples_seen(&self) -> u64 {
        self.controller.samples_seen()
    }

    /// Pushes one sample. Nothing changes when an error is returned.
    pub fn push(&mut self, sample: &Sample) -> Result<Output> {
        self.check_features(sample)?;
        self.controller.check_sample(sample)?;
        let window = self.stream.push(&sample.features)?;
        let out = self.controller.push(sample, window)?;
        // The oldest entry's buffer takes the new features: no allocation per sample once the
        // history is full (the TCN itself allocates nothing).
        let mut kept = if self.history.len() == self.history_len {
            self.history.pop_front().unwrap_or_default()
        } else {
            Vec::with_capacity(sample.features.len())
        };
        kept.clear();
        kept.extend_from_slice(&sample.features);
        self.history.push_back(kept);
        Ok(out)
    }

    /// Installs `model` between two samples. It must be a TCN with the same features (names and
    /// order), classes and rate; its target window may differ. The kept history (the last
    /// input window of the model installed before) is replayed into the new streamer, so when
    /// the new model's input window is not longer, its next output equals that of a pipeline
    /// that ran it from the start. On an error the old model stays.
    pub fn swap_model(&mut self, model: &TrainedModel) -> Result<()> {
        check_model(model)?;
        if model.meta.features != self.features {
            return Err(SuitError::Input(format!(
                "the new model reads {:?}, the pipeline carries {:?}",
                model.meta.features, self.features
            )));
        }
        if (model.meta.rate_hz - self.rate_hz).abs() > 1e-9 {
            return Err(SuitError::Input(format!(
                "the new model runs at {} Hz, the pipeline at {} Hz",
                model.meta.rate_hz, self.rate_hz
            )));
        }
        let mut stream = TcnStreamer::new(model)?;
        for features in &self.history {
            stream.push(features)?;
        }
        self.stream = stream;
        self.controller
            .set_target_half(model.meta.architecture.target_half());
        self.history_len = model.meta.architecture.input_window();
        while self.history.len() > self.history_len {
            self.history.pop_front();
        }
        Ok(())
    }

    fn check_features(&self, sample: &Sample) -> Result<()> {
        if sample.features.len() != self.features.len() {
            return Err(SuitError::Input(format!(
                "sample {}: {} feature values, the model reads {} ({:?})",
                self.samples_seen(),
                sample.features.len(),
                self.features.len(),
                self.features
            )));
        }
        if let Some((name, v)) = self
            .features
            .iter()
            .zip(&sample.features)
            .find(|(_, v)| !v.is_finite())
        {
            return Err(SuitError::Input(format!(
                "sample {}: feature {name} is {v}",
                self.samples_seen()
            )));
        }
        Ok(())
    }
}

fn check_model(model: &TrainedModel) -> Result<()> {
    if !matches!(model.meta.architecture, Architecture::Tcn(_)) {
        return Err(SuitError::Input(format!(
            "the suit streams a TCN; this model is a {}",
            model.meta.architecture.name()
        )));
    }
    if model.meta.classes != Class::ALL {
        return Err(SuitError::Input(format!(
            "the suit expects the classes SA, LG, SD in that order; the model has {:?}",
            model.meta.classes
        )));
    }
    Ok(())
}

/// The samples of a recorded sequence: `features` (a model's inputs) and the legs' angles by
/// name; the velocities when the sequence has them. A missing column is an error that names it
/// and the sequence.
pub fn samples_from_sequence(seq: &Sequence, features: &[String]) -> Result<Vec<Sample>> {
    seq.check_shape()
        .map_err(|m| SuitError::Input(format!("sequence {}: {m}", seq.id)))?;
    let column = |name: &str| {
        seq.feature(name).ok_or_else(|| {
            SuitError::Input(format!(
                "sequence {} has no column {name} (it has {:?})",
                seq.id, seq.feature_names
            ))
        })
    };
    let cols = features
        .iter()
        .map(|f| column(f))
        .collect::<Result<Vec<_>>>()?;
    let (la, ra) = (column(LEFT_ANGLE)?, column(RIGHT_ANGLE)?);
    let (lv, rv) = (seq.feature(LEFT_VELOCITY), seq.feature(RIGHT_VELOCITY));
    Ok((0..seq.len())
        .map(|t| Sample {
            features: cols.iter().map(|c| c[t]).collect(),
            left: LegSample {
                angle_deg: la[t],
                velocity_dps: lv.map(|v| v[t]),
            },
            right: LegSample {
                angle_deg: ra[t],
                velocity_dps: rv.map(|v| v[t]),
            },
        })
        .collect())
}

#[cfg(test)]
pub(crate) mod suit_tests {
    use super::*;
    use crate::phase::GaitPhase;
    use crate::phase::suit_tests::{RATE, sine_gait};
    use gaitcast_data::{Label, UserId};
    use gaitcast_models::init::ModelRng;
    use gaitcast_models::{ComputeDevice, ModelMeta, Normalization, TcnConfig};
    use rand::SeedableRng;

    /// A small untrained TCN (channels 4, N = `half`) over the two thigh angles.
    pub(crate) fn tiny_model(seed: u64, half: usize) -> TrainedModel {
        let arch = Architecture::Tcn(
            TcnConfig::new(2)
                .with_channels(vec![4, 4, 4])
                .with_target_half(half),
        );
        let device = ComputeDevice::Flex.device();
        let network = arch
            .init(&device, &mut ModelRng::seed_from_u64(seed))
            .expect("valid architecture");
        let meta = ModelMeta {
            architecture: arch,
            features: vec![LEFT_ANGLE.to_string(), RIGHT_ANGLE.to_string()],
            classes: Class::ALL.to_vec(),
            rate_hz: RATE,
            normalization: Normalization {
                mean: vec![5.0, 5.0],
                std: vec![15.0, 15.0],
            },
            training: None,
        };
        TrainedModel::new(meta, network, device).expect("consistent model")
    }

    /// A walking sequence: both legs sinusoidal in antiphase, with velocities.
    pub(crate) fn walking_sequence(id: &str, n: usize, labels: Vec<Label>) -> Sequence {
        let (la, lv) = sine_gait(n, 1.1, 20.0, 5.0, 0.0);
        let (ra, rv) = sine_gait(n, 1.1, 20.0, 5.0, std::f64::consts::PI);
        let f32s = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect::<Vec<f32>>();
        Sequence {
            id: id.to_string(),
            user: UserId::new("u1").expect("valid"),
            condition: "test".to_string(),
            rate_hz: RATE,
            feature_names: vec![
                LEFT_ANGLE.to_string(),
                RIGHT_ANGLE.to_string(),
                LEFT_VELOCITY.to_string(),
                RIGHT_VELOCITY.to_string(),
            ],
            columns: vec![f32s(la), f32s(ra), f32s(lv), f32s(rv)],
            labels,
            activity: vec![0; n],
        }
    }

    fn features() -> Vec<String> {
        vec![LEFT_ANGLE.to_string(), RIGHT_ANGLE.to_string()]
    }

    #[test]
    fn pipeline_emits_steps_phases_and_references() {
        let model = tiny_model(1, 10);
        let seq = walking_sequence("walk", 400, vec![Label::Class(Class::LG); 400]);
        let samples = samples_from_sequence(&seq, &features()).expect("columns");
        let mut p = Pipeline::new(&model, PipelineConfig::default()).expect("a TCN");
        let mut steps = Vec::new();
        for (i, s) in samples.iter().enumerate() {
            let out = p.push(s).expect("valid sample");
            assert_eq!(out.index, i as u64);
            assert!((out.probs_now.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            for (leg, step) in out.steps.iter().map(|s| (s.leg, s)) {
                assert_eq!(out.step_class[leg.index()], Some(step.class));
                assert!(step.t1 < step.t2 && step.t2 < step.t3 && step.t2 <= step.detected_at);
                assert!((step.probs.iter().sum::<f32>() - 1.0).abs() < 1e-4);
                assert_eq!(out.phase[leg.index()].phase, GaitPhase::Swing);
            }
            for leg in Leg::BOTH {
                let r = out.reference[leg.index()];
                match out.phase[leg.index()].phase {
                    GaitPhase::Stance => assert!((r + 0.05).abs() < 1e-12),
                    GaitPhase::Swing => assert!(r >= 0.0),
                    GaitPhase::Unknown => assert_eq!(r, 0.0),
                }
            }
            steps.extend(out.steps);
        }
        // 400 samples at 1.1 s per stride: about 12 strides per leg, the first without T1.
        for leg in Leg::BOTH {
            let n = steps.iter().filter(|s| s.leg == leg).count();
            assert!((10..=12).contains(&n), "{leg:?}: {n} steps");
        }
        assert_eq!(p.samples_seen(), 400);
    }

    #[test]
    fn pipeline_swap_keeps_history() {
        let model = tiny_model(2, 10);
        let seq = walking_sequence("walk", 300, vec![Label::Class(Class::LG); 300]);
        let samples = samples_from_sequence(&seq, &features()).expect("columns");
        let mut plain = Pipeline::new(&model, PipelineConfig::default()).expect("a TCN");
        let mut swapped = Pipeline::new(&model, PipelineConfig::default()).expect("a TCN");
        let other = tiny_model(3, 10);
        for (i, s) in samples.iter().enumerate() {
            // Before the history fills (10 < 57 samples) and after.
            if i == 10 || i == 150 {
                swapped.swap_model(&model).expect("same model");
            }
            let a = plain.push(s).expect("valid");
            let b = swapped.push(s).expect("valid");
            assert_eq!(a, b, "sample {i}");
        }
        // A model with other weights changes the outputs, but not the phase.
        let mut plain = Pipeline::new(&model, PipelineConfig::default()).expect("a TCN");
        let mut fresh = Pipeline::new(&other, PipelineConfig::default()).expect("a TCN");
        let mut swapped = Pipeline::new(&model, PipelineConfig::default()).expect("a TCN");
        for (i, s) in samples.iter().enumerate() {
            if i == 100 {
                swapped.swap_model(&other).expect("same features");
            }
            let a = plain.push(s).expect("valid");
            let f = fresh.push(s).expect("valid");
            let b = swapped.push(s).expect("valid");
            assert_eq!(a.phase, b.phase);
            if i >= 100 {
                // Warm at once: equal to a pipeline that ran the new model from the start.
                assert_eq!(f.probs_now, b.probs_now, "sample {i}");
            }
        }
        // Features must match.
        let mut m = tiny_model(4, 10);
        m.meta.features.reverse();
        assert!(swapped.swap_model(&m).is_err());
    }

    #[test]
    fn pipeline_rejects_bad_samples_without_changing_state() {
        let model = tiny_model(5, 5);
        let mut p = Pipeline::new(&model, PipelineConfig::default()).expect("a TCN");
        let good = Sample {
            features: vec![1.0, 2.0],
            left: LegSample {
                angle_deg: 1.0,
                velocity_dps: None,
            },
            right: LegSample {
                angle_deg: 2.0,
                velocity_dps: Some(0.0),
            },
        };
        let mut short = good.clone();
        short.features.pop();
        let mut nan = good.clone();
        nan.features[1] = f32::NAN;
        let mut nan_leg = good.clone();
        nan_leg.right.velocity_dps = Some(f32::NAN);
        for bad in [short, nan, nan_leg] {
            assert!(p.push(&bad).is_err());
            assert_eq!(p.samples_seen(), 0);
        }
        assert_eq!(p.push(&good).expect("valid").index, 0);
        let bad_config = PipelineConfig {
            reference: ReferenceConfig {
                base_amplitude: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(Pipeline::new(&model, bad_config).is_err());
    }

    #[test]
    fn samples_from_sequence_maps_columns_and_names_missing_ones() {
        let seq = walking_sequence("walk-7", 50, vec![Label::Excluded; 50]);
        let s = samples_from_sequence(&seq, &features()).expect("columns");
        assert_eq!(s.len(), 50);
        assert_eq!(s[3].features, vec![seq.columns[0][3], seq.columns[1][3]]);
        assert_eq!(s[3].left.angle_deg, seq.columns[0][3]);
        assert_eq!(s[3].right.velocity_dps, Some(seq.columns[3][3]));
        // Without velocities: None.
        let mut no_vel = seq.clone();
        no_vel.feature_names.truncate(2);
        no_vel.columns.truncate(2);
        let s = samples_from_sequence(&no_vel, &features()).expect("columns");
        assert_eq!(s[0].left.velocity_dps, None);
        // A missing model feature or angle names the column and the sequence.
        let err = samples_from_sequence(&seq, &["hip_torque".to_string()])
            .expect_err("missing feature")
            .to_string();
        assert!(
            err.contains("hip_torque") && err.contains("walk-7"),
            "{err}"
        );
        let mut no_right = seq.clone();
        no_right.feature_names[1] = "other".to_string();
        let err = samples_from_sequence(&no_right, &[LEFT_ANGLE.to_string()])
            .expect_err("missing angle")
            .to_string();
        assert!(err.contains(RIGHT_ANGLE) && err.contains("walk-7"), "{err}");
        // A ragged sequence is refused.
        let mut ragged = seq.clone();
        ragged.columns[2].pop();
        assert!(samples_from_sequence(&ragged, &features()).is_err());
    }

    #[test]
    fn pipeline_config_parses_kebab_case_and_denies_unknown_fields() {
        let c: PipelineConfig = serde_json::from_str(
            r#"{"phase": {"swing-fraction": 0.35}, "reference": {"stance-release": -0.1}}"#,
        )
        .expect("parses");
        assert_eq!(c.phase.swing_fraction, 0.35);
        assert_eq!(c.reference.stance_release, -0.1);
        assert!(c.check().is_ok());
        assert!(serde_json::from_str::<PipelineConfig>(r#"{"phases": {}}"#).is_err());
        assert!(
            serde_json::from_str::<PipelineConfig>(r#"{"phase": {"swing_fraction": 0.3}}"#)
                .is_err()
        );
    }
}
