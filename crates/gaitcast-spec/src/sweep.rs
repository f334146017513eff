//! Sweeps: `grid` (cartesian product) and `random` (seeded samples) over model parameters.
//!
//! A sweep key is `<model>.<parameter>`, with nested parameters joined by dots
//! (`tcn.augment.gain`). The key must name a model of the spec and a parameter of its canonical
//! form ([`crate::ModelSpec::to_json`]); `arch` cannot be swept.
//!
//! Expansion:
//! - grid: every combination of the listed values, axes in key order (2 × 3 values give 6
//!   points);
//! - random: `count` samples; parameter `key` of sample `i` is the `i`-th draw of a SplitMix64
//!   stream seeded with `seed` mixed with the first 8 bytes of sha256(`key`), so adding a
//!   parameter leaves the draws of the others unchanged, and the values do not depend on any
//!   external RNG crate's version;
//! - both: every grid point with every random sample (a key may not be in both).
//!
//! Each model gets the points projected onto its own keys: a grid over `tcn.lr` and `rf.trees`
//! gives the TCN one variant per learning rate and the forest one per tree count. Each variant
//! is applied to the model's canonical form and read back through the same validation as a
//! model entry, so a swept value is checked like a written one; the problem is reported at the
//! sweep value. Variants that resolve to the same configuration (a repeated grid value, a
//! repeated random choice) are kept once, in order of first appearance.

use crate::error::Problems;
use crate::model::ModelSpec;
use crate::path::FieldPath;
use crate::raw::{RawDistribution, RawSweep};
use serde_json::Value as Json;
use serde_yaml::Value as Yaml;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

/// One configuration of a model: its name, the swept values and the checked spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// The model's name in `models`.
    pub model: String,
    /// The swept parameters and their resolved values, keyed like the sweep (`tcn.lr`); empty
    /// for a model no sweep touches.
    pub sweep: BTreeMap<String, Json>,
    pub spec: ModelSpec,
}

/// A sweep key split into the model and the parameter path.
struct Key {
    text: String,
    model: String,
    param: Vec<String>,
}

/// One swept value, with where it came from (for messages).
#[derive(Clone)]
struct Setting {
    key: usize,
    value: Yaml,
    at: FieldPath,
}

/// SplitMix64 (Steele, Lea and Flood 2014): tiny, fast and fixed forever, so sampled values
/// and with them run ids never move.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform number in [0, 1) with 53 random bits.
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn stream(seed: u64, key: &str) -> SplitMix64 {
    let digest = Sha256::digest(key.as_bytes());
    let mut b = [0u8; 8];
    b.copy_from_slice(&digest[..8]);
    SplitMix64(seed ^ u64::from_le_bytes(b))
}

/// The value at `path` in a canonical model object.
fn lookup<'a>(json: &'a Json, path: &[String]) -> Option<&'a Json> {
    path.iter().try_fold(json, |v, k| v.as_object()?.get(k))
}

fn set(json: &mut Json, path: &[String], value: Json) {
    let mut v = json;
    for k in &path[..path.len() - 1] {
        match v.as_object_mut().and_then(|m| m.get_mut(k)) {
            Some(next) => v = next,
            None => return,
        }
    }
    if let (Some(m), Some(last)) = (v.as_object_mut(), path.last()) {
        m.insert(last.clone(), value);
    }
}

/// Expands `sweep` over the base `models` (name, spec, in file order). Every model gets at
/// least one variant; problem paths are absolute.
pub(crate) fn expand(
    sweep: Option<&RawSweep>,
    models: &[(String, ModelSpec)],
    p: &mut Problems,
) -> Vec<Variant> {
    let empty = RawSweep {
        grid: BTreeMap::new(),
        random: None,
        halving: None,
    };
    let sweep = sweep.unwrap_or(&empty);

    // Keys, checked against the models' canonical forms as the grid and then the random
    // parameters name them.
    let mut keys: Vec<Key> = Vec::new();
    let grid = grid_points(sweep, models, &mut keys, p);
    let samples = random_samples(sweep, models, &mut keys, p);

    let points: Vec<Vec<Setting>> = grid
        .iter()
        .flat_map(|g| {
            samples.iter().map(move |r| {
                let mut q = g.clone();
                q.extend(r.iter().cloned());
                q
            })
        })
        .collect();
    project(models, &points, &keys, p)
}

/// Checks the sweep key `text` against the models' canonical forms; a good key joins `keys`
/// and its index comes back, a bad one is a problem at `at`.
fn check_key(
    keys: &mut Vec<Key>,
    models: &[(String, ModelSpec)],
    text: &str,
    at: FieldPath,
    p: &mut Problems,
) -> Option<usize> {
    let base = |name: &str| models.iter().find(|(n, _)| n == name).map(|(_, s)| s);
    let Some((model, param)) = text.split_once('.') else {
        p.push(at, "a sweep key is `<model>.<parameter>`, e.g. `tcn.lr`");
        return None;
    };
    let Some(spec) = base(model) else {
        let names: Vec<&str> = models.iter().map(|(n, _)| n.as_str()).collect();
        p.push(
            at,
            format!("no model named `{model}` (models: {})", names.join(", ")),
        );
        return None;
    };
    let param: Vec<String> = param.split('.').map(str::to_string).collect();
    if param == ["arch"] {
        p.push(at, "arch cannot be swept: write one model per architecture");
        return None;
    }
    if lookup(&spec.to_json(), &param).is_none() {
        p.push(
            at,
            format!(
                "model `{model}` ({}) has no parameter `{}`",
                spec.arch(),
                param.join(".")
            ),
        );
        return None;
    }
    keys.push(Key {
        text: text.to_string(),
        model: model.to_string(),
        param,
    });
    Some(keys.len() - 1)
}

/// The grid's points: every combination of its axes' values, axes in key order (one empty
/// point without a grid).
fn grid_points(
    sweep: &RawSweep,
    models: &[(String, ModelSpec)],
    keys: &mut Vec<Key>,
    p: &mut Problems,
) -> Vec<Vec<Setting>> {
    let grid_path = FieldPath::root().key("sweep").key("grid");
    let mut axes: Vec<Vec<Setting>> = Vec::new();
    for (text, values) in &sweep.grid {
        let at = grid_path.key(text);
        let Some(k) = check_key(keys, models, text, at.clone(), p) else {
            continue;
        };
        if values.is_empty() {
            p.push(at, "a grid axis needs at least one value");
            continue;
        }
        axes.push(
            values
                .iter()
                .enumerate()
                .map(|(i, v)| Setting {
                    key: k,
                    value: v.clone(),
                    at: at.index(i),
                })
                .collect(),
        );
    }
    let mut grid: Vec<Vec<Setting>> = vec![Vec::new()];
    for axis in &axes {
        grid = grid
            .iter()
            .flat_map(|point| {
                axis.iter().map(move |s| {
                    let mut q = point.clone();
                    q.push(s.clone());
                    q
                })
            })
            .collect();
    }
    grid
}

/// The random samples: `count` of them, sample `i` holding the `i`-th draw of every parameter
/// (one empty sample without random parameters).
fn random_samples(
    sweep: &RawSweep,
    models: &[(String, ModelSpec)],
    keys: &mut Vec<Key>,
    p: &mut Problems,
) -> Vec<Vec<Setting>> {
    let sweep_path = FieldPath::root().key("sweep");
    let params_path = sweep_path.key("random").key("params");
    let mut samples: Vec<Vec<Setting>> = vec![Vec::new()];
    if let Some(random) = &sweep.random {
        let count = crate::check::at_least(
            p,
            &sweep_path.key("random").key("count"),
            "count",
            random.count,
            1,
        );
        let mut columns: Vec<Vec<Setting>> = Vec::new();
        for (text, dist) in &random.params {
            let at = params_path.key(text);
            if sweep.grid.contains_key(text) {
                p.push(at, format!("`{text}` is swept by both grid and random"));
                continue;
            }
            let Some(k) = check_key(keys, models, text, at.clone(), p) else {
                continue;
            };
            let Some(values) = sample(dist, count, random.seed, text, &at, p) else {
                continue;
            };
            columns.push(
                values
                    .into_iter()
                    .map(|value| Setting {
                        key: k,
                        value,
                        at: at.clone(),
                    })
                    .collect(),
            );
        }
        if !columns.is_empty() {
            samples = (0..count)
                .map(|i| columns.iter().map(|c| c[i].clone()).collect())
                .collect();
        }
    }
    samples
}

/// Per model: the points projected onto its keys, applied, checked and deduplicated.
fn project(
    models: &[(String, ModelSpec)],
    points: &[Vec<Setting>],
    keys: &[Key],
    p: &mut Problems,
) -> Vec<Variant> {
    let mut out = Vec::new();
    for (name, spec) in models {
        let mut seen: Vec<Json> = Vec::new();
        for point in points {
            let mine: Vec<&Setting> = point
                .iter()
                .filter(|s| keys[s.key].model == *name)
                .collect();
            let Some(variant) = apply(name, spec, &mine, keys, p) else {
                continue;
            };
            let canon = variant.spec.to_json();
            if !seen.contains(&canon) {
                seen.push(canon);
                out.push(variant);
            }
        }
    }
    out
}

/// `count` values of `dist`, or `None` (with a problem) for an impossible distribution.
fn sample(
    dist: &RawDistribution,
    count: usize,
    seed: u64,
    key: &str,
    at: &FieldPath,
    p: &mut Problems,
) -> Option<Vec<Yaml>> {
    let mut rng = stream(seed, key);
    let range = |v: &[f64], name: &str, p: &mut Problems| -> Option<(f64, f64)> {
        match v {
            [lo, hi] if lo.is_finite() && hi.is_finite() && lo <= hi => Some((*lo, *hi)),
            _ => {
                p.push(
                    at.key(name),
                    format!("{name} needs [low, high] with low <= high, got {v:?}"),
                );
                None
            }
        }
    };
    match dist {
        RawDistribution::Uniform(v) => {
            let (lo, hi) = range(v, "uniform", p)?;
            Some(
                (0..count)
                    .map(|_| Yaml::from(lo + rng.unit() * (hi - lo)))
                    .collect(),
            )
        }
        RawDistribution::LogUniform(v) => {
            let (lo, hi) = range(v, "log-uniform", p)?;
            if lo <= 0.0 {
                p.push(
                    at.key("log-uniform"),
                    format!("log-uniform needs low > 0, got {lo}"),
                );
                return None;
            }
            let (a, b) = (lo.ln(), hi.ln());
            Some(
                (0..count)
                    .map(|_| Yaml::from((a + rng.unit() * (b - a)).exp().clamp(lo, hi)))
                    .collect(),
            )
        }
        RawDistribution::IntUniform(v) => match v.as_slice() {
            [lo, hi] if lo <= hi => {
                // The span fits in u64 for any i64 pair; the modulo bias is below 2^-40 for
                // spans under 2^24, far below anything a sweep notices.
                let span = (*hi as i128 - *lo as i128 + 1) as u128;
                Some(
                    (0..count)
                        .map(|_| {
                            let off = (rng.next() as u128 % span) as i128;
                            Yaml::from((*lo as i128 + off) as i64)
                        })
                        .collect(),
                )
            }
            _ => {
                p.push(
                    at.key("int-uniform"),
                    format!("int-uniform needs [low, high] with low <= high, got {v:?}"),
                );
                None
            }
        },
        RawDistribution::Choice(values) => {
            if values.is_empty() {
                p.push(at.key("choice"), "choice needs at least one value");
                return None;
            }
            Some(
                (0..count)
                    .map(|_| values[(rng.next() % values.len() as u64) as usize].clone())
                    .collect(),
            )
        }
    }
}

/// Applies one model's settings to its base and checks the result.
fn apply(
    name: &str,
    base: &ModelSpec,
    settings: &[&Setting],
    keys: &[Key],
    p: &mut Problems,
) -> Option<Variant> {
    if settings.is_empty() {
        return Some(Variant {
            model: name.to_string(),
            sweep: BTreeMap::new(),
            spec: base.clone(),
        });
    }
    let mut json = base.to_json();
    for s in settings {
        match serde_json::to_value(&s.value) {
            Ok(v) => set(&mut json, &keys[s.key].param, v),
            Err(e) => {
                p.push(s.at.clone(), format!("cannot use this value: {e}"));
                return None;
            }
        }
    }
    let yaml = match serde_yaml::to_value(&json) {
        Ok(y) => y,
        Err(e) => {
            p.push(
                settings[0].at.clone(),
                format!("cannot apply the sweep: {e}"),
            );
            return None;
        }
    };
    let spec = match ModelSpec::parse(&yaml) {
        Ok(spec) => spec,
        Err(problems) => {
            for (rel, msg) in problems.into_vec() {
                // Report at the setting the problem is about, else at the first one (a
                // problem of a combination, such as channels against dilations).
                let setting = settings
                    .iter()
                    .find(|s| {
                        rel.starts_with(&FieldPath::keys(
                            keys[s.key].param.iter().map(String::as_str),
                        ))
                    })
                    .unwrap_or(&settings[0]);
                let field = FieldPath::root().key("models").key(name).join(&rel);
                p.push(setting.at.clone(), format!("{field}: {msg}"));
            }
            return None;
        }
    };
    let canon = spec.to_json();
    let sweep = settings
        .iter()
        .map(|s| {
            let k = &keys[s.key];
            let v = lookup(&canon, &k.param).cloned().unwrap_or(Json::Null);
            (k.text.clone(), v)
        })
        .collect();
    Some(Variant {
        model: name.to_string(),
        sweep,
        spec,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_is_the_reference_sequence() {
        // First outputs of SplitMix64 seeded with 0 (as in the reference implementation).
        let mut r = SplitMix64(0);
        assert_eq!(r.next(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next(), 0x6E78_9E6A_A1B9_65F4);
        assert!((0..1000).all(|_| (0.0..1.0).contains(&r.unit())));
    }

    #[test]
    fn set_and_lookup_nested() {
        let mut j = serde_json::json!({"a": {"b": 1}, "c": 2});
        set(&mut j, &["a".into(), "b".into()], serde_json::json!(5));
        assert_eq!(
            lookup(&j, &["a".into(), "b".into()]),
            Some(&serde_json::json!(5))
        );
        assert_eq!(lookup(&j, &["a".into(), "x".into()]), None);
    }
}
