//! The protocol's routes as a plan of strides: the sections of each route, the ramps and the
//! landings between them, the standing at both ends, and where each labelled section begins.

use super::draws::Draws;
use super::gait::{Coeffs, Shape, UserParams, harmonic, mode_shape};
use super::{ACT_LANDING, ACT_LEVEL, ACT_STAIR_ASCENT, ACT_STAIR_DESCENT, ACT_STANDING};
use crate::schema::{Class, Label};
use rand::Rng;

/// Strides per ramp: 10 steps.
pub(super) const STRIDES_PER_RAMP: usize = 5;
/// Landings: LG shape, slower and smaller (a turn on a small platform).
const LANDING_AMPLITUDE: f64 = 0.75;
const LANDING_CADENCE: f64 = 0.80;
/// Standing at each end: this many phase units, stretched to a duration in the range below.
const STANDING_STRIDES: usize = 3;
const STANDING_SECONDS: (f64, f64) = (3.0, 5.0);
/// Posture while standing, above the user's offset, per leg.
const STANDING_POSTURE_DEG: (f64, f64) = (0.0, 4.0);

/// Per-stride jitter (Gaussian σ, relative), clamped at three σ so no stride is absurd.
const STRIDE_CADENCE_JITTER: f64 = 0.03;
const STRIDE_AMPLITUDE_JITTER: f64 = 0.03;

/// A section of a route.
#[derive(Debug, Clone, Copy)]
enum Section {
    Stairs { class: Class, ramps: usize },
    Level { metres: f64 },
}

fn route_sections(route: usize) -> Vec<Section> {
    use Section::{Level, Stairs};
    let up = |ramps| Stairs {
        class: Class::SA,
        ramps,
    };
    let down = |ramps| Stairs {
        class: Class::SD,
        ramps,
    };
    match route {
        1 => vec![up(10), Level { metres: 140.0 }, down(10)],
        2 => vec![down(10), Level { metres: 40.0 }, up(10)],
        _ => vec![
            down(8),
            Level { metres: 70.0 },
            up(2),
            down(2),
            Level { metres: 70.0 },
            up(8),
        ],
    }
}

/// One stride of the plan.
#[derive(Debug, Clone, Copy)]
pub(super) struct Stride {
    pub(super) activity: u16,
    pub(super) cadence: f64,
    pub(super) legs: [Coeffs; 2],
}

/// The strides of one sequence and where its labelled sections begin.
pub(super) struct Plan {
    pub(super) strides: Vec<Stride>,
    /// (first stride, label) of each section, standing included.
    pub(super) sections: Vec<(usize, Label)>,
}

struct PlanBuilder<'a> {
    user: &'a UserParams,
    exo: bool,
    plan: Plan,
}

impl PlanBuilder<'_> {
    /// Appends `n` walking strides of `shape`, scaled by `amp` and `cad`, with per-stride jitter.
    fn walk(&mut self, n: usize, shape: Shape, amp: f64, cad: f64, activity: u16, d: &mut Draws) {
        for _ in 0..n {
            let cadence = shape.cadence * cad * self.user.cadence * d.jitter(STRIDE_CADENCE_JITTER);
            let stride_amp = amp * self.user.amplitude * d.jitter(STRIDE_AMPLITUDE_JITTER);
            let mut legs = [[0.0; 5]; 2];
            for (leg, coeffs) in legs.iter_mut().enumerate() {
                let scale = stride_amp * self.user.leg_scale(leg);
                let mut a1 = shape.a1 * scale;
                let mut a2 = shape.a2 * scale;
                let mut mean = shape.mean + self.user.offset_deg;
                if self.exo {
                    // More swing flexion, stance extension unchanged: grow the amplitude and
                    // lift the mean by the first harmonic's growth.
                    mean += self.user.exo_gain * a1;
                    a1 *= 1.0 + self.user.exo_gain;
                    a2 *= 1.0 + self.user.exo_gain;
                }
                *coeffs = harmonic(mean, a1, shape.p1, a2, shape.p2);
            }
            self.plan.strides.push(Stride {
                activity,
                cadence,
                legs,
            });
        }
    }

    fn landing(&mut self, d: &mut Draws) {
        let n = d.rng.random_range(1..=2);
        self.walk(
            n,
            mode_shape(Class::LG),
            LANDING_AMPLITUDE,
            LANDING_CADENCE,
            ACT_LANDING,
            d,
        );
    }

    fn standing(&mut self, d: &mut Draws) {
        self.plan
            .sections
            .push((self.plan.strides.len(), Label::Excluded));
        let seconds = d.uniform(STANDING_SECONDS.0, STANDING_SECONDS.1);
        // The phase keeps running while standing (amplitude zero) so that the timeline stays
        // one phase; its rate only sets the duration.
        let cadence = STANDING_STRIDES as f64 / seconds;
        let mut legs = [[0.0; 5]; 2];
        for coeffs in &mut legs {
            coeffs[0] =
                self.user.offset_deg + d.uniform(STANDING_POSTURE_DEG.0, STANDING_POSTURE_DEG.1);
        }
        for _ in 0..STANDING_STRIDES {
            self.plan.strides.push(Stride {
                activity: ACT_STANDING,
                cadence,
                legs,
            });
        }
    }
}

pub(super) fn build_plan(user: &UserParams, route: usize, exo: bool, d: &mut Draws) -> Plan {
    let mut b = PlanBuilder {
        user,
        exo,
        plan: Plan {
            strides: Vec::new(),
            sections: Vec::new(),
        },
    };
    b.standing(d);
    let mut previous_was_stairs = false;
    for section in route_sections(route) {
        match section {
            Section::Stairs { class, ramps } => {
                // Two staircases in a row: the turn between them belongs to the first (the
                // participant is still on the staircase; the switch changes on the new ramp).
                if previous_was_stairs {
                    b.landing(d);
                }
                b.plan
                    .sections
                    .push((b.plan.strides.len(), Label::Class(class)));
                let activity = if class == Class::SA {
                    ACT_STAIR_ASCENT
                } else {
                    ACT_STAIR_DESCENT
                };
                for ramp in 0..ramps {
                    if ramp > 0 {
                        b.landing(d);
                    }
                    b.walk(STRIDES_PER_RAMP, mode_shape(class), 1.0, 1.0, activity, d);
                }
                previous_was_stairs = true;
            }
            Section::Level { metres } => {
                b.plan
                    .sections
                    .push((b.plan.strides.len(), Label::Class(Class::LG)));
                let n = (metres / user.stride_length_m).round().max(1.0) as usize;
                b.walk(n, mode_shape(Class::LG), 1.0, 1.0, ACT_LEVEL, d);
                previous_was_stairs = false;
            }
        }
    }
    b.standing(d);
    b.plan
}
