//! What the bridge's bench examples share: a free loopback port, the median and minimum of a
//! timing series, and their one argument, `--reps N`.

/// A free TCP port on 127.0.0.1 (bound, read, released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The median and the minimum of `xs` (not empty).
pub fn stats(mut xs: Vec<f64>) -> (f64, f64) {
    xs.sort_by(f64::total_cmp);
    (xs[xs.len() / 2], xs[0])
}

/// `--reps N` from the command line (N > 0), 20 without it; any other argument is refused.
pub fn reps() -> usize {
    let mut reps = 20usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--reps" => {
                reps = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .filter(|&n| n > 0)
                    .expect("--reps N (N > 0)");
            }
            other => panic!("unknown argument {other:?} (use --reps N)"),
        }
    }
    reps
}
