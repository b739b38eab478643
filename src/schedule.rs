//! Execution strategy: every decision of how an algorithm spreads over threads (row bands,
//! threshold windows as tasks, a helper thread, parallel decoding, point batches) is made here, once per call
//! from the image size and an [`Execution`] value, and handed down to the algorithm as a
//! [`Plan`]. No algorithm reads the pool, a global or a thread-local to choose for itself.
//!
//! An [`Execution`] names the thread count the work will run on and whether the spinning
//! helper thread may be used; [`Execution::current`] takes them from the rayon pool of the
//! calling thread. The choices are pure functions of (image size, windows, threads, helper),
//! so they are unit-tested here, and every plan gives the serial plan's output bit for bit
//! (tests in the algorithms and `tests/schedule_plans.rs`).
//!
//! This module sits at the bottom of the crate: it imports no algorithm.

/// Images with fewer pixels are not split into row bands, nor their windows into rayon tasks:
/// waking rayon's workers costs more than the work (a 140×174 crop took as long on 2 threads
/// as on 1, whatever the split). On 2+ threads, with the helper allowed, their windows are
/// shared with the spinning helper thread ([`Plan::Paired`]).
pub const SERIAL_PIXELS: usize = 1 << 17;

/// Images from [`SERIAL_PIXELS`] to below this many pixels run each window's threshold in one
/// band, thresholds and contours as claimed tasks of their own ([`Plan::PerWindow`]) on 2+
/// threads. Measured (bench_detect, 2 threads, 6 interleaved rounds): against whole windows
/// as rayon tasks, 640x480 tutorial photos 9 % faster, custom-dictionary photos 14 %, 799x533
/// AprilTag photos 8 %; against banded thresholds then contours, whole windows had been 2-7 %
/// faster. On 1080p photos the claimed tasks were faster on one photo and slower on two, so
/// larger images are banded ([`Plan::Banded`]).
pub const WHOLE_WINDOW_PIXELS: usize = 1 << 19;

/// Row bands per thread in [`Plan::Banded`]: enough to balance load, few enough that
/// re-summing the first rows of each band (one window) stays small against the band's running
/// updates.
pub const BANDS_PER_THREAD: usize = 4;

/// Depth levels of the decoding stage with fewer groups are decoded on the calling thread.
/// Measured (release, `bench_detect --overhead`/`--stages`): a parallel iterator of 2+ items
/// started from a thread outside the rayon pool costs ≈ 10 µs (a round trip to a worker),
/// decoding one group ≈ 6–7 µs; on 2 threads splitting n groups saves ≈ 3.5·n µs, so it pays
/// from about 3.
pub const PARALLEL_DECODE_MIN_GROUPS: usize = 4;

/// Batches of points (`camera::undistort_points`) at least this long are split over rayon.
pub const PARALLEL_MIN_POINTS: usize = 1024;

/// How the candidate stage of one image runs its threshold windows (and how a threshold is
/// split). Every plan gives the same output, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Plan {
    /// One window after another on the calling thread, each threshold in one band.
    Serial,
    /// The windows shared between the calling thread and a helper thread that spins between
    /// frames (`aruco::pair`), each threshold in one band; the calling thread alone when the
    /// helper cannot be started or has gone to sleep between slow frames.
    Paired,
    /// Each window's threshold (one band) and its contours as separate tasks, claimed in a
    /// fixed order by `workers` tasks of the rayon pool (`aruco::split`).
    PerWindow {
        /// Rayon tasks claiming the work (at least 1).
        workers: usize,
    },
    /// The thresholds one after another, each split into `bands` row bands over rayon; then
    /// the contours of all windows in parallel.
    Banded {
        /// Row bands per threshold (at least 1; capped at the image height where used).
        bands: usize,
    },
}

impl Plan {
    /// Row bands of one threshold under this plan (1 except [`Plan::Banded`]).
    pub fn threshold_bands(self) -> usize {
        match self {
            Plan::Banded { bands } => bands.max(1),
            _ => 1,
        }
    }
}

/// Where work will run: the thread count and the options of the plans. Choose it once, at the
/// top of a call (a frame, an image), and pass it down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Execution {
    threads: usize,
    helper: bool,
    plan: Option<Plan>,
}

impl Default for Execution {
    /// [`Execution::current`].
    fn default() -> Self {
        Self::current()
    }
}

impl Execution {
    /// Everything on the calling thread: the reference every plan must equal.
    pub fn serial() -> Self {
        Self {
            threads: 1,
            helper: false,
            plan: Some(Plan::Serial),
        }
    }

    /// The rayon pool of the calling thread (`rayon::current_num_threads`). The spinning
    /// helper is allowed only when the caller is not itself one of the pool's threads: inside
    /// a pool, an outer parallel loop is already using the threads.
    pub fn current() -> Self {
        let threads = rayon::current_num_threads().max(1);
        Self {
            threads,
            helper: threads >= 2 && rayon::current_thread_index().is_none(),
            plan: None,
        }
    }

    /// `threads` threads (at least 1), the helper allowed when `threads ≥ 2`. The work itself
    /// runs in whatever rayon pool the caller is in: this sets the plan's split only.
    pub fn with_threads(threads: usize) -> Self {
        let threads = threads.max(1);
        Self {
            threads,
            helper: threads >= 2,
            plan: None,
        }
    }

    /// The same, with the spinning helper thread ([`Plan::Paired`]) allowed or not.
    /// Measured (bench_detect `--plan`, the 140x174 crop photo, 2 threads, frames back to back,
    /// 12 interleaved rounds of 300 calls, quiet machine): 0.076 ms median with the helper,
    /// 0.082 ms as claimed rayon tasks ([`Plan::PerWindow`]), 0.114 ms serial; with 1 ms
    /// between frames the helper has parked and the caller runs alone, while rayon tasks were
    /// slower than serial (0.155 against 0.141 ms). With the second core busy with other work
    /// the helper gains nothing (0.087 against 0.085 ms serial).
    pub fn spinning_helper(self, allowed: bool) -> Self {
        Self {
            helper: allowed,
            ..self
        }
    }

    /// The same, with `plan` used for every image whatever its size (tests, benchmarks).
    pub fn forced(self, plan: Plan) -> Self {
        Self {
            plan: Some(plan),
            ..self
        }
    }

    /// The thread count the plans are chosen for.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Whether [`Plan::Paired`] may be chosen.
    pub fn helper_allowed(&self) -> bool {
        self.helper
    }

    /// The plan of the candidate stage for a `width`×`height` image with `windows` threshold
    /// windows (the forced plan if any):
    /// - one thread, or no window: [`Plan::Serial`];
    /// - below [`SERIAL_PIXELS`]: [`Plan::Paired`] with 2+ windows and the helper allowed,
    ///   else [`Plan::Serial`];
    /// - below [`WHOLE_WINDOW_PIXELS`]: [`Plan::PerWindow`] with 2+ windows (one worker per
    ///   thread, at most one per window), else [`Plan::Serial`];
    /// - larger: [`Plan::Banded`] with [`BANDS_PER_THREAD`] bands per thread, at most one per
    ///   row.
    pub fn plan_for(&self, width: u32, height: u32, windows: usize) -> Plan {
        if let Some(plan) = self.plan {
            return plan;
        }
        let pixels = width as usize * height as usize;
        if self.threads < 2 || windows == 0 {
            Plan::Serial
        } else if pixels < SERIAL_PIXELS {
            if self.helper && windows >= 2 {
                Plan::Paired
            } else {
                Plan::Serial
            }
        } else if pixels < WHOLE_WINDOW_PIXELS {
            if windows >= 2 {
                Plan::PerWindow {
                    workers: self.threads.min(windows),
                }
            } else {
                Plan::Serial
            }
        } else {
            self.banded(height)
        }
    }

    /// Row bands of a threshold alone (`adaptive_threshold_mean_inv`): one below
    /// [`SERIAL_PIXELS`] or on one thread, else [`BANDS_PER_THREAD`] per thread, at most one
    /// per row; a forced plan's bands.
    pub fn threshold_bands(&self, width: u32, height: u32) -> usize {
        if let Some(plan) = self.plan {
            return plan.threshold_bands();
        }
        if self.threads < 2 || (width as usize * height as usize) < SERIAL_PIXELS {
            1
        } else {
            self.banded(height).threshold_bands()
        }
    }

    /// Whether `items` independent items (a depth level of candidate groups to decode, markers
    /// to refine) go to rayon: on 2+ threads, from [`PARALLEL_DECODE_MIN_GROUPS`] items; never
    /// under a forced [`Plan::Serial`].
    pub fn parallel_items(&self, items: usize) -> bool {
        self.threads >= 2 && items >= PARALLEL_DECODE_MIN_GROUPS && self.plan != Some(Plan::Serial)
    }

    /// Whether a batch of `points` independent points (`camera::undistort_points`) goes to
    /// rayon: on 2+ threads, from [`PARALLEL_MIN_POINTS`]; never under a forced
    /// [`Plan::Serial`].
    pub fn parallel_points(&self, points: usize) -> bool {
        self.threads >= 2 && points >= PARALLEL_MIN_POINTS && self.plan != Some(Plan::Serial)
    }

    fn banded(&self, height: u32) -> Plan {
        Plan::Banded {
            bands: (self.threads * BANDS_PER_THREAD)
                .min(height as usize)
                .max(1),
        }
    }
}

/// How a command spreads a list of independent inputs (files) over threads: `workers` inputs
/// at a time, each processed with `per_input`. Decoding one file and detecting in it are
/// serial work of a few milliseconds, so on 2+ threads whole files in parallel beat splitting
/// each image ([`Execution::files`]); outputs stay in input order ([`run_in_order`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FilePlan {
    /// Inputs in flight at once (at least 1); 1 runs them one after another on the calling
    /// thread.
    pub workers: usize,
    /// How each input's own work is spread.
    pub per_input: Execution,
}

impl Execution {
    /// The plan for `inputs` independent inputs:
    /// - one thread or one input: one at a time, each with this execution (every thread on the
    ///   one image);
    /// - at least as many inputs as threads: one input per thread, each serial;
    /// - fewer inputs than threads: every input at once, the threads shared among them, no
    ///   helper (the other inputs are using the cores).
    pub fn files(&self, inputs: usize) -> FilePlan {
        if self.threads < 2 || inputs < 2 {
            FilePlan {
                workers: 1,
                per_input: *self,
            }
        } else if inputs >= self.threads {
            FilePlan {
                workers: self.threads,
                per_input: Execution {
                    plan: self.plan,
                    ..Execution::serial()
                },
            }
        } else {
            FilePlan {
                workers: inputs,
                per_input: Execution::with_threads(self.threads / inputs).spinning_helper(false),
            }
        }
    }
}

/// Runs `work(state, index, execution)` for every index in `0..count` as `plan` says, and
/// hands each result to `emit` on the calling thread in index order as soon as it and all
/// before it are done, so output streams while later inputs are still being worked on. Each
/// worker makes its own `state` with `init` (a detector and its buffers) and reuses it for
/// every input it takes. With several workers they run as tasks of the calling thread's rayon
/// pool (the global pool outside one), so the per-input work's own parallel loops share that
/// pool instead of oversubscribing the cores. When `emit` fails no further input is started;
/// the error is returned once the inputs in flight are done. `work` must not hold a lock
/// across parallel loops of its own: while a thread waits in such a loop rayon may run another
/// input's task on it, and that task would wait for the lock forever.
pub fn run_in_order<S, R, E>(
    plan: FilePlan,
    count: usize,
    init: impl Fn() -> S + Sync,
    work: impl Fn(&mut S, usize, &Execution) -> R + Sync,
    mut emit: impl FnMut(usize, R) -> Result<(), E>,
) -> Result<(), E>
where
    R: Send,
{
    use std::collections::BTreeMap;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let workers = plan.workers.clamp(1, count.max(1));
    if workers == 1 {
        let mut state = init();
        for i in 0..count {
            emit(i, work(&mut state, i, &plan.per_input))?;
        }
        return Ok(());
    }
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<(usize, R)>();
    // A caller that is itself one of the pool's threads must keep running the pool's tasks
    // while it waits, or a pool of one thread would never start the workers.
    let in_pool = rayon::current_thread_index().is_some();
    rayon::in_place_scope(|tasks| {
        let (next, stop, init, work) = (&next, &stop, &init, &work);
        for _ in 0..workers {
            let tx = tx.clone();
            tasks.spawn(move |_| {
                let mut state = init();
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= count || tx.send((i, work(&mut state, i, &plan.per_input))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut waiting = BTreeMap::new();
        let mut due = 0;
        let mut failed = None;
        loop {
            let (i, result) = if in_pool {
                match rx.try_recv() {
                    Ok(message) => message,
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => break,
                    Err(std::sync::mpsc::TryRecvError::Empty) => {
                        if rayon::yield_now() != Some(rayon::Yield::Executed) {
                            std::thread::sleep(std::time::Duration::from_micros(50));
                        }
                        continue;
                    }
                }
            } else {
                match rx.recv() {
                    Ok(message) => message,
                    Err(_) => break,
                }
            };
            if failed.is_some() {
                continue;
            }
            waiting.insert(i, result);
            while let Some(result) = waiting.remove(&due) {
                if let Err(e) = emit(due, result) {
                    stop.store(true, Ordering::Relaxed);
                    failed = Some(e);
                    break;
                }
                due += 1;
            }
        }
        failed.map_or(Ok(()), Err)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_thread_is_serial_at_every_size() {
        let one = Execution::with_threads(1);
        for (w, h) in [(140, 174), (640, 480), (1920, 1080), (3840, 2160)] {
            assert_eq!(one.plan_for(w, h, 3), Plan::Serial);
            assert_eq!(one.threshold_bands(w, h), 1);
            assert!(!one.parallel_items(100));
        }
        assert_eq!(Execution::with_threads(0).threads(), 1);
        assert_eq!(Execution::serial().plan_for(3840, 2160, 3), Plan::Serial);
        assert!(!Execution::serial().parallel_items(100));
    }

    #[test]
    fn plans_by_size_on_two_threads() {
        let two = Execution::with_threads(2);
        assert_eq!(two.plan_for(140, 174, 3), Plan::Paired);
        assert_eq!(
            two.spinning_helper(false).plan_for(140, 174, 3),
            Plan::Serial
        );
        assert_eq!(two.plan_for(140, 174, 1), Plan::Serial);
        assert_eq!(two.plan_for(640, 480, 3), Plan::PerWindow { workers: 2 });
        assert_eq!(two.plan_for(799, 533, 3), Plan::PerWindow { workers: 2 });
        assert_eq!(two.plan_for(640, 480, 1), Plan::Serial);
        assert_eq!(two.plan_for(1280, 960, 3), Plan::Banded { bands: 8 });
        assert_eq!(two.plan_for(1920, 1080, 3), Plan::Banded { bands: 8 });
        assert_eq!(two.plan_for(1920, 1080, 1), Plan::Banded { bands: 8 });
        assert_eq!(two.plan_for(200_000, 5, 3), Plan::Banded { bands: 5 });
        assert_eq!(two.plan_for(1920, 1080, 0), Plan::Serial);
        // The boundaries.
        assert_eq!(two.plan_for(512, 255, 3), Plan::Paired);
        assert_eq!(two.plan_for(512, 256, 3), Plan::PerWindow { workers: 2 });
        assert_eq!(two.plan_for(1024, 511, 3), Plan::PerWindow { workers: 2 });
        assert_eq!(two.plan_for(1024, 512, 3), Plan::Banded { bands: 8 });
    }

    #[test]
    fn workers_and_bands_follow_the_threads() {
        let four = Execution::with_threads(4);
        assert_eq!(four.plan_for(640, 480, 3), Plan::PerWindow { workers: 3 });
        assert_eq!(four.plan_for(640, 480, 6), Plan::PerWindow { workers: 4 });
        assert_eq!(four.plan_for(1920, 1080, 3), Plan::Banded { bands: 16 });
        assert_eq!(four.threshold_bands(1920, 1080), 16);
        assert_eq!(four.threshold_bands(140, 174), 1);
        assert!(four.parallel_items(PARALLEL_DECODE_MIN_GROUPS));
        assert!(!four.parallel_items(PARALLEL_DECODE_MIN_GROUPS - 1));
        assert!(four.parallel_points(PARALLEL_MIN_POINTS));
        assert!(!four.parallel_points(PARALLEL_MIN_POINTS - 1));
        assert!(!Execution::with_threads(1).parallel_points(1 << 20));
    }

    #[test]
    fn a_forced_plan_wins_at_every_size() {
        let plan = Plan::Banded { bands: 3 };
        let forced = Execution::with_threads(2).forced(plan);
        for (w, h) in [(140, 174), (640, 480), (1920, 1080)] {
            assert_eq!(forced.plan_for(w, h, 3), plan);
            assert_eq!(forced.threshold_bands(w, h), 3);
        }
        assert_eq!(Plan::Banded { bands: 0 }.threshold_bands(), 1);
        assert_eq!(Plan::PerWindow { workers: 2 }.threshold_bands(), 1);
    }

    #[test]
    fn the_current_pool_is_read_once_into_the_value() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let inside = pool.install(Execution::current);
        assert_eq!(inside.threads(), 3);
        // On one of the pool's threads: an outer loop uses them, no helper.
        assert!(!inside.helper_allowed());
        assert_eq!(inside.plan_for(140, 174, 3), Plan::Serial);
        assert_eq!(Execution::default(), Execution::current());
    }

    #[test]
    fn files_go_one_per_thread_when_there_are_enough() {
        let two = Execution::with_threads(2);
        assert_eq!(two.files(36).workers, 2);
        assert_eq!(two.files(36).per_input.threads(), 1);
        assert_eq!(
            two.files(36).per_input.plan_for(1920, 1080, 3),
            Plan::Serial
        );
        assert_eq!(
            two.files(1),
            FilePlan {
                workers: 1,
                per_input: two
            }
        );
        let one = Execution::with_threads(1);
        assert_eq!(
            one.files(36),
            FilePlan {
                workers: 1,
                per_input: one
            }
        );
        let eight = Execution::with_threads(8).files(3);
        assert_eq!(eight.workers, 3);
        assert_eq!(eight.per_input.threads(), 2);
        assert!(!eight.per_input.helper_allowed());
    }

    /// Results arrive out of order from the workers (later inputs are quicker here) and are
    /// emitted in input order, each input worked on exactly once, on every plan; from inside
    /// a pool too, even one of a single thread asked for more workers than it has.
    #[test]
    fn results_come_out_in_input_order_on_every_plan() {
        for (pool_threads, threads) in [(3, 1), (3, 2), (3, 3), (1, 2)] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(pool_threads)
                .build()
                .unwrap();
            let plan = Execution::with_threads(threads).files(20);
            let mut seen = Vec::new();
            let done: Result<(), ()> = pool.install(|| {
                run_in_order(
                    plan,
                    20,
                    || 0usize,
                    |calls, i, _| {
                        *calls += 1;
                        std::thread::sleep(std::time::Duration::from_micros(
                            ((20 - i) * 200) as u64,
                        ));
                        i * i
                    },
                    |i, r| {
                        seen.push((i, r));
                        Ok(())
                    },
                )
            });
            done.unwrap();
            assert_eq!(
                seen,
                (0..20).map(|i| (i, i * i)).collect::<Vec<_>>(),
                "{threads} of {pool_threads}"
            );
        }
    }

    #[test]
    fn a_failing_emit_stops_new_inputs_and_is_returned() {
        let started = std::sync::atomic::AtomicUsize::new(0);
        let plan = Execution::with_threads(2).files(1000);
        let mut emitted = 0;
        let got = run_in_order(
            plan,
            1000,
            || (),
            |_, i, _| {
                started.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                std::thread::sleep(std::time::Duration::from_micros(100));
                i
            },
            |i, _| {
                emitted += 1;
                if i == 5 {
                    Err("broken pipe")
                } else {
                    Ok(())
                }
            },
        );
        assert_eq!(got, Err("broken pipe"));
        assert_eq!(emitted, 6);
        assert!(started.load(std::sync::atomic::Ordering::Relaxed) < 1000);
        let none: Result<(), ()> = run_in_order(plan, 0, || (), |_, i, _| i, |_, _| Err(()));
        assert_eq!(none, Ok(()));
    }
}
