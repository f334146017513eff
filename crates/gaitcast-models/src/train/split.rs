//! Validation splits of the training sequences: whole users, or a share of every user's
//! sequences.

use super::*;

/// Splits sequences by user: `count` users of `dataset` (drawn by `seed`) for validation.
pub fn split_validation<'a>(
    dataset: &str,
    seqs: &[&'a Sequence],
    count: usize,
    seed: u64,
) -> Result<(Vec<&'a Sequence>, Vec<&'a Sequence>)> {
    let mut users: Vec<UserKey> = seqs
        .iter()
        .map(|s| UserKey::new(dataset, s.user.clone()))
        .collect();
    users.sort();
    users.dedup();
    let (_, val) = hold_out(&users, count, seed)?;
    let (v, t): (Vec<&Sequence>, Vec<&Sequence>) = seqs
        .iter()
        .copied()
        .partition(|s| val.iter().any(|u| u.user == s.user));
    Ok((t, v))
}

/// Holds out a share of every user's sequences for validation, so that validation represents
/// the whole training population instead of one drawn user: of a user's `n` sequences,
/// `⌈share · n⌉` (at least 1, at most `n − 1`; none of a user with a single sequence) are drawn
/// by `seed` and the user's own name, so one user's draw does not depend on which other users
/// are present. Returns (fit, validation), each in the input order.
pub fn split_validation_share<'a>(
    seqs: &[&'a Sequence],
    share: f64,
    seed: u64,
) -> Result<(Vec<&'a Sequence>, Vec<&'a Sequence>)> {
    use rand::seq::SliceRandom;
    if !(share.is_finite() && share > 0.0 && share < 1.0) {
        return Err(ModelError::Config(format!(
            "the validation share must be in (0, 1), got {share}"
        )));
    }
    let mut by_user: std::collections::BTreeMap<&str, Vec<&str>> = Default::default();
    for s in seqs {
        by_user
            .entry(s.user.as_str())
            .or_default()
            .push(s.id.as_str());
    }
    let mut held: std::collections::BTreeSet<(&str, &str)> = Default::default();
    for (user, mut ids) in by_user {
        let n = ids.len();
        if n < 2 {
            continue;
        }
        ids.sort_unstable();
        let take = ((share * n as f64).ceil() as usize).clamp(1, n - 1);
        // FNV-1a of the user's name, mixed with the seed: a stable per-user stream.
        let h = user.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ h);
        ids.shuffle(&mut rng);
        held.extend(ids[..take].iter().map(|id| (user, *id)));
    }
    let (val, fit): (Vec<&Sequence>, Vec<&Sequence>) = seqs
        .iter()
        .copied()
        .partition(|s| held.contains(&(s.user.as_str(), s.id.as_str())));
    if fit.is_empty() {
        return Err(ModelError::Training(
            "the validation share leaves no sequence to train on".into(),
        ));
    }
    Ok((fit, val))
}
