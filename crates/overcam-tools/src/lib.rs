//! overcam-tools: the fixture renderers and benchmark drivers of overcam, one binary each in
//! `src/bin/` (`render_*` write the ground-truth sets the tests and the OpenCV cross-check
//! read, `bench_*` time overcam for `benches/*.py` and `scripts/bench-all.sh`,
//! `experiment_demo` times the experiment). This library holds what several of them share.

pub mod pose_markers;

/// Median of `runs` timings of `f` (milliseconds), after one untimed warm-up call: the
/// per-image statistic of the `bench_*` drivers (robust to one interrupted call).
pub fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let start = std::time::Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    let n = t.len();
    if n % 2 == 1 {
        t[n / 2]
    } else {
        (t[n / 2 - 1] + t[n / 2]) / 2.0
    }
}
