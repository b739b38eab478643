//! overcam-tools: the fixture renderers and benchmark drivers of overcam, one binary each in
//! `src/bin/` (`render_*` write the ground-truth sets the tests and the OpenCV cross-check
//! read, `bench_*` time overcam for `benches/*.py` and `scripts/bench-all.sh`,
//! `experiment_demo` times the experiment). This library holds what several of them share.

pub mod pose_markers;
