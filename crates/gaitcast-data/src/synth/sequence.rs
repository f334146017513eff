//! One sequence: the plan's phase integrated at the sample rate, the sensors sampled, the
//! switch's labels with their human delay, and the ground truth of it all.

use super::draws::Draws;
use super::gait::{UserParams, angle_at, cadence_at};
use super::protocol::build_plan;
use super::sensor::{ANGLE_NOISE_DEG, Drift, VELOCITY_NOISE_DEG_S};
use super::{Generated, TrueTransition, Truth};
use crate::schema::{Label, Sequence, UserId, thigh_features};

/// Human delay of each switch press, uniform.
pub(super) const SWITCH_DELAY_S: (f64, f64) = (0.2, 0.6);

pub(super) fn generate_sequence(
    user_id: &UserId,
    user: &UserParams,
    route: usize,
    exo: bool,
    rate_hz: f64,
    d: &mut Draws,
) -> Result<Generated, String> {
    let plan = build_plan(user, route, exo, d);
    let strides = &plan.strides;
    let n_strides = strides.len();
    let end = n_strides as f64;
    let dt = 1.0 / rate_hz;

    // Rough size, for one allocation: the slowest cadence bounds the duration.
    let min_cadence = strides
        .iter()
        .map(|s| s.cadence)
        .fold(f64::INFINITY, f64::min);
    if !(min_cadence.is_finite() && min_cadence > 0.0) {
        return Err(format!("route {route}: the plan has no positive cadence"));
    }
    let capacity = ((end / min_cadence) * rate_hz).ceil() as usize + 2;

    let mut columns: Vec<Vec<f32>> = (0..4).map(|_| Vec::with_capacity(capacity)).collect();
    let mut activity = Vec::with_capacity(capacity);
    let mut stride_starts_s = Vec::with_capacity(n_strides + 1);
    stride_starts_s.push(0.0);
    let mut drift = [Drift::new(d), Drift::new(d)];

    let mut phi = 0.0_f64;
    let mut i = 0usize;
    while phi < end {
        let f = cadence_at(strides, phi);
        for leg in 0..2 {
            let (theta, dtheta_dx) = angle_at(strides, leg, phi + 0.5 * leg as f64);
            let angle = theta + drift[leg].offset + ANGLE_NOISE_DEG * d.normal();
            let velocity = dtheta_dx * f + drift[leg].slope() + VELOCITY_NOISE_DEG_S * d.normal();
            columns[leg].push(angle as f32);
            columns[2 + leg].push(velocity as f32);
        }
        activity.push(strides[(phi as usize).min(n_strides - 1)].activity);
        for leg_drift in &mut drift {
            leg_drift.step(dt, d);
        }

        // Midpoint step of dφ/dt = f(φ).
        let next = phi + dt * cadence_at(strides, phi + 0.5 * dt * f);
        let mut k = phi.floor() + 1.0;
        while k <= next && k <= end {
            stride_starts_s.push((i as f64 + (k - phi) / (next - phi)) * dt);
            k += 1.0;
        }
        phi = next;
        i += 1;
    }
    let n = activity.len();

    // The switch: each press lags its true transition by a human delay, except the trims at
    // walk onset and walk end, which are exact.
    let mut transitions = Vec::with_capacity(plan.sections.len().saturating_sub(1));
    let mut last_press = 0.0_f64;
    for pair in plan.sections.windows(2) {
        let (_, from) = pair[0];
        let (start, to) = pair[1];
        let time_s = stride_starts_s
            .get(start)
            .copied()
            .ok_or_else(|| format!("route {route}: section start {start} was never reached"))?;
        let delay = if from == Label::Excluded || to == Label::Excluded {
            0.0
        } else {
            d.uniform(SWITCH_DELAY_S.0, SWITCH_DELAY_S.1)
        };
        // Presses come in route order even if a delay were longer than a section.
        let press_s = (time_s + delay).max(last_press);
        last_press = press_s;
        transitions.push(TrueTransition {
            time_s,
            press_s,
            from,
            to,
        });
    }
    let mut labels = Vec::with_capacity(n);
    let mut current = plan.sections.first().map_or(Label::Excluded, |s| s.1);
    let mut next_press = 0;
    for s in 0..n {
        let t = s as f64 * dt;
        while next_press < transitions.len() && transitions[next_press].press_s <= t {
            current = transitions[next_press].to;
            next_press += 1;
        }
        labels.push(current);
    }

    let condition = if exo { "exo-on" } else { "exo-off" };
    let sequence = Sequence {
        id: format!("{user_id}-r{route}-{condition}"),
        user: user_id.clone(),
        condition: condition.to_string(),
        rate_hz,
        feature_names: thigh_features().into_iter().map(|f| f.name).collect(),
        columns,
        labels,
        activity,
    };
    sequence.check_shape()?;
    Ok(Generated {
        sequence,
        truth: Truth {
            route,
            stride_starts_s,
            stride_activity: strides.iter().map(|s| s.activity).collect(),
            transitions,
        },
    })
}
