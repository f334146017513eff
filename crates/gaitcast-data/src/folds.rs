//! Splits by user: leave-one-user-out, k-fold by user, and explicit train/test splits whose
//! test users may come from a second dataset (external validation).
//!
//! A user is identified by dataset *and* user id ([`UserKey`]), so `p01` of one dataset and
//! `p01` of another are different people. Every split is checked on construction: train and
//! test are non-empty and disjoint, so no sample of a test user can reach training.

use crate::error::DataError;
use crate::schema::{Sequence, UserId};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use std::collections::BTreeSet;
use std::fmt;

/// A user of a dataset.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct UserKey {
    pub dataset: String,
    pub user: UserId,
}

impl UserKey {
    pub fn new(dataset: &str, user: UserId) -> Self {
        Self {
            dataset: dataset.to_string(),
            user,
        }
    }
}

impl fmt::Display for UserKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.dataset, self.user)
    }
}

/// One fold: who trains, who is tested.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    pub name: String,
    pub train: Vec<UserKey>,
    pub test: Vec<UserKey>,
}

impl Split {
    /// Builds a split, checking that both sides are non-empty and disjoint.
    pub fn new(
        name: impl Into<String>,
        train: Vec<UserKey>,
        test: Vec<UserKey>,
    ) -> Result<Split, DataError> {
        let name = name.into();
        let tr: BTreeSet<&UserKey> = train.iter().collect();
        let te: BTreeSet<&UserKey> = test.iter().collect();
        if tr.is_empty() || te.is_empty() {
            return Err(DataError::Config(format!(
                "split {name}: train and test users must both be non-empty"
            )));
        }
        if let Some(u) = tr.intersection(&te).next() {
            return Err(DataError::Config(format!(
                "split {name}: user {u} is in both train and test"
            )));
        }
        Ok(Split { name, train, test })
    }

    /// The sequences of `dataset` whose users are on the train side.
    pub fn train_sequences<'a>(&self, dataset: &str, seqs: &'a [Sequence]) -> Vec<&'a Sequence> {
        select(dataset, seqs, &self.train)
    }

    /// The sequences of `dataset` whose users are on the test side.
    pub fn test_sequences<'a>(&self, dataset: &str, seqs: &'a [Sequence]) -> Vec<&'a Sequence> {
        select(dataset, seqs, &self.test)
    }
}

fn select<'a>(dataset: &str, seqs: &'a [Sequence], users: &[UserKey]) -> Vec<&'a Sequence> {
    seqs.iter()
        .filter(|s| {
            users
                .iter()
                .any(|u| u.dataset == dataset && u.user == s.user)
        })
        .collect()
}

/// Distinct users of a dataset's sequences, sorted.
pub fn users_of(dataset: &str, seqs: &[Sequence]) -> Vec<UserKey> {
    let set: BTreeSet<UserKey> = seqs
        .iter()
        .map(|s| UserKey::new(dataset, s.user.clone()))
        .collect();
    set.into_iter().collect()
}

/// One fold per user: that user is tested, all others train.
pub fn leave_one_user_out(users: &[UserKey]) -> Result<Vec<Split>, DataError> {
    if users.len() < 2 {
        return Err(DataError::Config(format!(
            "leave-one-user-out needs at least 2 users, found {}",
            users.len()
        )));
    }
    users
        .iter()
        .map(|test| {
            let train = users.iter().filter(|u| *u != test).cloned().collect();
            Split::new(format!("loso-{}", test.user), train, vec![test.clone()])
        })
        .collect()
}

/// `k` folds over users shuffled by `seed`; fold sizes differ by at most one.
pub fn k_fold_by_user(users: &[UserKey], k: usize, seed: u64) -> Result<Vec<Split>, DataError> {
    if k < 2 || k > users.len() {
        return Err(DataError::Config(format!(
            "k-fold by user needs 2 <= k <= {} users, got k = {k}",
            users.len()
        )));
    }
    let mut order = users.to_vec();
    order.sort();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    (0..k)
        .map(|f| {
            let test: Vec<UserKey> = order
                .iter()
                .enumerate()
                .filter(|(i, _)| i % k == f)
                .map(|(_, u)| u.clone())
                .collect();
            let train = order
                .iter()
                .filter(|u| !test.contains(u))
                .cloned()
                .collect();
            Split::new(format!("kfold-{f}-of-{k}"), train, test)
        })
        .collect()
}

/// Takes `count` users out of `train` (shuffled by `seed`) for validation, e.g. early stopping.
pub fn hold_out(
    train: &[UserKey],
    count: usize,
    seed: u64,
) -> Result<(Vec<UserKey>, Vec<UserKey>), DataError> {
    if count == 0 || count >= train.len() {
        return Err(DataError::Config(format!(
            "cannot hold out {count} of {} training users for validation",
            train.len()
        )));
    }
    let mut order = train.to_vec();
    order.sort();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    let val = order.split_off(order.len() - count);
    Ok((order, val))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn users(dataset: &str, n: usize) -> Vec<UserKey> {
        (1..=n)
            .map(|i| UserKey::new(dataset, UserId::new(format!("u{i:02}")).expect("valid id")))
            .collect()
    }

    fn assert_disjoint(s: &Split) {
        for u in &s.test {
            assert!(!s.train.contains(u), "{u} on both sides of {}", s.name);
        }
    }

    #[test]
    fn loso_tests_every_user_once_and_never_trains_on_it() {
        let u = users("a", 5);
        let folds = leave_one_user_out(&u).expect("5 users");
        assert_eq!(folds.len(), 5);
        for (f, user) in folds.iter().zip(&u) {
            assert_eq!(f.test, vec![user.clone()]);
            assert_eq!(f.train.len(), 4);
            assert_disjoint(f);
        }
        assert!(leave_one_user_out(&u[..1]).is_err());
    }

    #[test]
    fn k_fold_partitions_users() {
        let u = users("a", 7);
        let folds = k_fold_by_user(&u, 3, 9).expect("valid k");
        let mut tested: Vec<UserKey> = folds.iter().flat_map(|f| f.test.clone()).collect();
        tested.sort();
        assert_eq!(tested, u);
        for f in &folds {
            assert_disjoint(f);
            assert_eq!(f.train.len() + f.test.len(), 7);
            assert!((2..=3).contains(&f.test.len()));
        }
        assert_eq!(folds, k_fold_by_user(&u, 3, 9).expect("valid k"));
        assert!(k_fold_by_user(&u, 8, 0).is_err());
    }

    #[test]
    fn explicit_splits_reject_overlap_and_allow_external_users() {
        let a = users("a", 3);
        let b = users("b", 2);
        assert!(Split::new("x", a.clone(), vec![a[0].clone()]).is_err());
        assert!(Split::new("x", vec![], b.clone()).is_err());
        // The same user id in another dataset is another person.
        let s = Split::new("external", a.clone(), b.clone()).expect("disjoint");
        assert_eq!(s.test[0].user, a[0].user);
        assert_disjoint(&s);
    }

    #[test]
    fn hold_out_is_disjoint_and_seeded() {
        let u = users("a", 6);
        let (tr, val) = hold_out(&u, 2, 1).expect("valid");
        assert_eq!((tr.len(), val.len()), (4, 2));
        assert!(val.iter().all(|v| !tr.contains(v)));
        assert_eq!(hold_out(&u, 2, 1).expect("valid"), (tr, val));
        assert!(hold_out(&u, 6, 1).is_err());
    }
}
