use super::*;

#[test]
fn permutations_enumerate_every_order_once() {
    let mut seen: Vec<Vec<usize>> = (0..6).map(|i| permutation(3, i)).collect();
    assert_eq!(seen[0], vec![0, 1, 2]);
    assert_eq!(seen[5], vec![2, 1, 0]);
    seen.sort();
    seen.dedup();
    assert_eq!(seen.len(), 6);
}
