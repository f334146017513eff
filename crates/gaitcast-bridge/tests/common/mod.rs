//! Fixtures for the bridge's integration tests: the bundle fixtures of `gaitcast-bundle`
//! (included by path, so they exist once), free loopback ports and gait-like samples.
#![allow(dead_code)] // each test binary uses a part

#[path = "../../../gaitcast-bundle/tests/common/mod.rs"]
mod bundles;

pub use bundles::*;

/// The tests' suits' own key (signs their acks; the tests' labs enroll its public half).
pub fn suit_key() -> gaitcast_bridge::SuitKey {
    gaitcast_bridge::SuitKey::from_seed([77; 32])
}

/// A loopback TCP port nobody listens on right now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port()
}

/// A gait-like sample stream: thigh angles swinging at `hz` in antiphase, with velocities.
pub fn gait_samples(len: usize, hz: f64) -> Vec<gaitcast_suit::pipeline::Sample> {
    use gaitcast_suit::pipeline::{LegSample, Sample};
    let w = 2.0 * std::f64::consts::PI * hz;
    (0..len)
        .map(|k| {
            let t = k as f64 / 30.0;
            let leg = |phase: f64| LegSample {
                angle_deg: (10.0 + 25.0 * (w * t + phase).sin()) as f32,
                velocity_dps: Some((25.0 * w * (w * t + phase).cos()) as f32),
            };
            let (left, right) = (leg(0.0), leg(std::f64::consts::PI));
            Sample {
                features: vec![left.angle_deg, right.angle_deg],
                left,
                right,
            }
        })
        .collect()
}
