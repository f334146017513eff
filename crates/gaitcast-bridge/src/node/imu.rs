//! The live IMU input: samples from the suit's `imu` key, resampled causally to the model's
//! rate when the IMU publishes at another ([`ImuResampler`]), as pipeline samples.

use std::time::Duration;

use gaitcast_suit::pipeline::{LegSample, Sample};
use zenoh::Wait;

use super::SuitNode;
use crate::error::{BridgeError, Result};
use crate::net::ImuMessage;

impl SuitNode {
    /// IMU samples from the suit's `imu` key, for [`run`](Self::run): yields until `idle`
    /// passes without a sample. Messages that lack a contract feature are skipped.
    pub fn imu_samples(&self, idle: Duration) -> Result<impl Iterator<Item = Sample> + use<>> {
        self.imu_samples_at(idle, None)
    }

    /// [`Self::imu_samples`] for an IMU that publishes at `rate_in` Hz instead of the model's
    /// rate: every channel goes through a [`ImuResampler`] (the causal anti-alias filter and
    /// resampler the causal import uses), so the pipeline sees samples at the model's rate that
    /// depend only on samples at or before their time. `None`: samples arrive at the model's
    /// rate and pass as they are.
    pub fn imu_samples_at(
        &self,
        idle: Duration,
        rate_in: Option<f64>,
    ) -> Result<impl Iterator<Item = Sample> + use<>> {
        let rate_out = self.current().map_or(30.0, |i| i.manifest.rate_hz);
        let mut resampler = match rate_in {
            Some(rate) if (rate - rate_out).abs() > 1e-9 => {
                Some(ImuResampler::new(rate, rate_out)?)
            }
            _ => None,
        };
        let sub = self
            .session
            .declare_subscriber(self.keys.imu())
            .wait()
            .map_err(BridgeError::zenoh(format!(
                "subscribe to {}",
                self.keys.imu()
            )))?;
        let features = self.contract_features.clone();
        Ok(std::iter::from_fn(move || {
            loop {
                let sample = sub.recv_timeout(idle).ok().flatten()?;
                let Ok(msg) = serde_json::from_slice::<ImuMessage>(&sample.payload().to_bytes())
                else {
                    continue;
                };
                let msg = match &mut resampler {
                    Some(r) => match r.push(&msg) {
                        Some(resampled) => resampled,
                        None => continue,
                    },
                    None => msg,
                };
                if let Some(s) = sample_from_imu(&msg, &features) {
                    return Some(s);
                }
            }
        }))
    }
}

/// Causal resampling of a live IMU stream, channel by channel: one
/// [`gaitcast_data::signal::CausalResampler`] per value name, fed one message at a time; a
/// message at the output rate comes out whenever an output instant is reached. A channel that
/// first appears later starts its own filter then.
///
/// A thigh that sends its raw sensor (`{side}_thigh_acc_x`, `{side}_thigh_acc_z`,
/// `{side}_thigh_gyro_y`, in the sensor's units: LSB) goes through the causal import's own chain
/// instead ([`gaitcast_data::live::ThighChain`]: tilt, complementary filter, resampler), which
/// gives `{side}_thigh_angle` and `{side}_thigh_velocity` exactly as the import computes them
/// (test `raw_thigh_channels_give_the_causal_imports_columns`).
#[derive(Debug)]
pub struct ImuResampler {
    rate_in: f64,
    rate_out: f64,
    channels: std::collections::BTreeMap<String, gaitcast_data::signal::CausalResampler>,
    thighs: std::collections::BTreeMap<&'static str, gaitcast_data::live::ThighChain>,
}

/// The thighs whose raw channels [`ImuResampler`] fuses.
const SIDES: [&str; 2] = ["left", "right"];
/// The raw channels of one thigh, after `{side}_thigh_`.
const RAW_AXES: [&str; 3] = ["acc_x", "acc_z", "gyro_y"];

impl ImuResampler {
    /// From `rate_in` Hz to `rate_out` Hz (`rate_out <= rate_in`); raw thigh gyroscopes at
    /// HuGaDB's scale ([`GYRO_DPS_PER_LSB`]).
    pub fn new(rate_in: f64, rate_out: f64) -> Result<Self> {
        // Checked once here, so that `push` cannot fail.
        gaitcast_data::signal::CausalResampler::new(rate_in, rate_out)
            .map_err(|e| BridgeError::Usage(format!("--imu-rate-hz {rate_in}: {e}")))?;
        Ok(Self {
            rate_in,
            rate_out,
            channels: std::collections::BTreeMap::new(),
            thighs: std::collections::BTreeMap::new(),
        })
    }

    /// Feeds one input message; the resampled message when an output instant was reached.
    pub fn push(&mut self, msg: &ImuMessage) -> Option<ImuMessage> {
        let mut out = std::collections::BTreeMap::new();
        let mut due = false;
        let mut raw_names = std::collections::BTreeSet::new();
        for side in SIDES {
            let names = RAW_AXES.map(|axis| format!("{side}_thigh_{axis}"));
            let Some([x, z, g]) = names
                .iter()
                .map(|n| msg.values.get(n).map(|v| f64::from(*v)))
                .collect::<Option<Vec<f64>>>()
                .and_then(|v| <[f64; 3]>::try_from(v).ok())
            else {
                continue;
            };
            raw_names.extend(names);
            let (rate_in, rate_out) = (self.rate_in, self.rate_out);
            let chain = self.thighs.entry(side).or_insert_with(|| {
                gaitcast_data::live::ThighChain::new(rate_in, rate_out, ALPHA, GYRO_DPS_PER_LSB)
                    .expect("rates checked in ImuResampler::new; the filter settings are fixed")
            });
            if let Some((angle, velocity)) = chain.push(x, z, g) {
                out.insert(format!("{side}_thigh_angle"), angle as f32);
                out.insert(format!("{side}_thigh_velocity"), velocity as f32);
                due = true;
            }
        }
        for (name, value) in &msg.values {
            if raw_names.contains(name) {
                continue;
            }
            let channel = self.channels.entry(name.clone()).or_insert_with(|| {
                gaitcast_data::signal::CausalResampler::new(self.rate_in, self.rate_out)
                    .expect("rates checked in ImuResampler::new")
            });
            if let Some(y) = channel.push(f64::from(*value)) {
                out.entry(name.clone()).or_insert(y as f32);
                due = true;
            }
        }
        due.then_some(ImuMessage { values: out })
    }
}

/// The complementary filter's gyroscope weight: the import's ([`gaitcast_data::hugadb::ImportOptions`]).
const ALPHA: f64 = 0.98;

/// The raw thigh gyroscope's scale: HuGaDB's sensor (16.4 LSB per °/s).
const GYRO_DPS_PER_LSB: f64 = 1.0 / gaitcast_data::hugadb::GYRO_LSB_PER_DPS;

/// A pipeline sample from an IMU message (`None` when a contract feature is missing).
pub fn sample_from_imu(msg: &ImuMessage, features: &[String]) -> Option<Sample> {
    let values = &msg.values;
    let leg = |side: &str| -> Option<LegSample> {
        Some(LegSample {
            angle_deg: *values.get(&format!("{side}_thigh_angle"))?,
            velocity_dps: values.get(&format!("{side}_thigh_velocity")).copied(),
        })
    };
    Some(Sample {
        features: features
            .iter()
            .map(|f| values.get(f).copied())
            .collect::<Option<Vec<f32>>>()?,
        left: leg("left")?,
        right: leg("right")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(values: &[(&str, f32)]) -> ImuMessage {
        ImuMessage {
            values: values.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        }
    }

    #[test]
    fn a_60_hz_stream_comes_out_at_30_hz_as_the_causal_import_computes_it() {
        let n = 600;
        let angle: Vec<f64> = (0..n)
            .map(|i| 30.0 * (i as f64 / 60.0 * std::f64::consts::TAU * 0.9).sin())
            .collect();
        let velocity: Vec<f64> = (0..n).map(|i| (i % 17) as f64 - 8.0).collect();
        let mut live = ImuResampler::new(60.0, 30.0).expect("rates");
        let mut out = Vec::new();
        for i in 0..n {
            let msg = message(&[
                ("left_thigh_angle", angle[i] as f32),
                ("left_thigh_velocity", velocity[i] as f32),
            ]);
            if let Some(m) = live.push(&msg) {
                out.push(m);
            }
        }
        // Input is f32 on the wire, as the live stream carries it.
        let wire = |x: &[f64]| x.iter().map(|v| f64::from(*v as f32)).collect::<Vec<_>>();
        let batch_angle =
            gaitcast_data::signal::resample_causal(&wire(&angle), 60.0, 30.0).expect("batch");
        let batch_velocity =
            gaitcast_data::signal::resample_causal(&wire(&velocity), 60.0, 30.0).expect("batch");
        assert_eq!(
            out.len(),
            batch_angle.len(),
            "one output per output instant"
        );
        assert_eq!(out.len(), n / 2);
        for (k, m) in out.iter().enumerate() {
            assert_eq!(
                m.values["left_thigh_angle"], batch_angle[k] as f32,
                "sample {k}"
            );
            assert_eq!(
                m.values["left_thigh_velocity"], batch_velocity[k] as f32,
                "sample {k}"
            );
        }
    }

    /// A real HuGaDB file's raw thigh channels, streamed at the source rate, give the causal
    /// import's angle and velocity columns sample for sample.
    #[test]
    fn raw_thigh_channels_give_the_causal_imports_columns() {
        use gaitcast_data::hugadb::{self, ImportOptions, LEFT_THIGH, RIGHT_THIGH};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/datasets/hugadb-v1/HuGaDB_v1_various_01_05.txt");
        let raw = hugadb::parse_file(&path).expect("the real file (../shared beside the clone)");
        let opts = ImportOptions::default();
        assert_eq!(opts.alpha, ALPHA, "the live chain's filter is the import's");
        let seq = hugadb::convert(&raw, &opts)
            .expect("converts")
            .sequence
            .expect("kept");
        let mut live = ImuResampler::new(opts.rate_in, opts.rate_out).expect("rates");
        let mut out = Vec::new();
        for row in &raw.rows {
            let mut values = vec![];
            for (side, base) in [("left", LEFT_THIGH), ("right", RIGHT_THIGH)] {
                for (axis, c) in [("acc_x", 0), ("acc_z", 2), ("gyro_y", 4)] {
                    values.push((format!("{side}_thigh_{axis}"), row[base + c] as f32));
                }
            }
            let msg = ImuMessage {
                values: values.into_iter().collect(),
            };
            if let Some(m) = live.push(&msg) {
                out.push(m);
            }
        }
        assert_eq!(out.len(), seq.len());
        for (i, m) in out.iter().enumerate() {
            for (c, name) in seq.feature_names.iter().enumerate() {
                assert_eq!(m.values[name], seq.columns[c][i], "{name} sample {i}");
            }
            assert!(
                !m.values.contains_key("left_thigh_acc_x"),
                "raw channels are consumed"
            );
        }
    }

    #[test]
    fn an_upsampling_or_invalid_rate_is_refused_by_the_flag_name() {
        for bad in [10.0, 0.0, f64::NAN, -60.0] {
            let error = ImuResampler::new(bad, 30.0)
                .expect_err("refused")
                .to_string();
            assert!(error.contains("--imu-rate-hz"), "{bad}: {error}");
        }
    }
}
