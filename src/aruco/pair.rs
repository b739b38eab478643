//! [`Plan::Paired`](crate::schedule::Plan): the calling thread and one helper thread that
//! spins between frames share the threshold windows. The scheduling module chooses it for
//! small images on 2+ threads, when the caller is not one of the rayon pool's threads and the
//! [`Execution`](crate::schedule::Execution) allows the helper.
//!
//! On an image of a few tens of thousands of pixels each threshold window takes 20–50 µs.
//! rayon's workers fall asleep between such frames, and waking one costs what it would save
//! (measured: a 140×174 crop took as long on 2 threads as on 1, whatever the split). OpenCV's
//! own pool gains there because its workers spin. This helper does the same, for small images
//! only: after a frame it spins for [`SPIN`] before it parks, so back-to-back frames find it
//! awake. A parked helper is woken only when the previous frame ended less than 2·[`SPIN`]
//! ago: at camera rates (30 frames/s) the frames run on the calling thread alone, since
//! waking costs the caller a system call and the woken thread starts late on a cold core
//! (measured: slower than one thread).
//!
//! The windows are claimed one at a time, the largest first, from a shared counter by
//! whichever thread is free, so a helper that is late (descheduled, say) costs at most the
//! window it holds: the caller claims the rest itself. Each window's result is the one
//! thread's, so the output does not depend on who computed what.

use super::candidates::{scale_candidates_for, Limits, ScaleScratch};
use super::types::Candidate;
use image::GrayImage;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

/// How long the helper spins for the next frame before it parks.
pub(crate) const SPIN: Duration = Duration::from_micros(200);

/// One frame's inputs, shared with the helper.
struct Frame {
    gray: GrayImage,
    windows: Vec<u32>,
    c: f64,
    limits: Limits,
}

struct Shared {
    /// Generation (high 32 bits) and the next window to claim (low 32 bits).
    claim: AtomicU64,
    /// Windows of the current generation finished.
    done: AtomicUsize,
    frame: Mutex<Option<Arc<Frame>>>,
    /// Per window: its buffers and, after the frame, its candidates.
    scales: Vec<Mutex<(ScaleScratch, Vec<Candidate>)>>,
    sleeping: AtomicBool,
    exit: AtomicBool,
    /// A window panicked on the helper: the caller redoes the frame itself.
    failed: AtomicBool,
}

/// A lock that ignores poisoning (a panic is reported where it happened).
pub(super) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    /// Claims and runs windows of generation `gen` until none is left.
    fn work(&self, gen: u32, frame: &Frame) {
        let n = frame.windows.len();
        loop {
            let v = self.claim.load(SeqCst);
            let i = (v & 0xffff_ffff) as usize;
            if (v >> 32) as u32 != gen || i >= n {
                return;
            }
            if self
                .claim
                .compare_exchange(v, v + 1, SeqCst, SeqCst)
                .is_err()
            {
                continue;
            }
            // Largest window first: it takes longest, so the other thread takes the rest.
            let i = n - 1 - i;
            let mut slot = lock(&self.scales[i]);
            let (s, found) = &mut *slot;
            *found = scale_candidates_for(&frame.gray, frame.windows[i], frame.c, &frame.limits, s);
            drop(slot);
            self.done.fetch_add(1, SeqCst);
        }
    }
}

/// The helper thread and the state it shares with the caller.
pub(crate) struct Pair {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    generation: u32,
    /// The caller's handle on the last frame, reused when the helper has let it go.
    frame: Option<Arc<Frame>>,
    /// When the last frame ended.
    last_end: Option<Instant>,
}

impl std::fmt::Debug for Pair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pair")
            .field("windows", &self.shared.scales.len())
            .finish()
    }
}

impl Pair {
    /// A helper for up to `windows` threshold windows, or `None` when no thread can be started.
    pub(crate) fn new(windows: usize) -> Option<Self> {
        let shared = Arc::new(Shared {
            claim: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            frame: Mutex::new(None),
            scales: (0..windows).map(|_| Mutex::default()).collect(),
            sleeping: AtomicBool::new(false),
            exit: AtomicBool::new(false),
            failed: AtomicBool::new(false),
        });
        let theirs = Arc::clone(&shared);
        let thread = thread::Builder::new()
            .name("overcam-aruco-pair".into())
            .spawn(move || helper(&theirs))
            .ok()?;
        Some(Self {
            shared,
            thread: Some(thread),
            generation: 0,
            frame: None,
            last_end: None,
        })
    }

    /// How many windows this helper has buffers for.
    pub(crate) fn windows(&self) -> usize {
        self.shared.scales.len()
    }

    /// The candidates of every window of `gray`, in window order, computed by the caller and
    /// the helper together. `None` when the helper has failed once (the caller then runs the
    /// windows itself, which reports the failure where it happens).
    pub(crate) fn run(
        &mut self,
        gray: &GrayImage,
        windows: &[u32],
        c: f64,
        limits: &Limits,
    ) -> Option<Vec<Vec<Candidate>>> {
        let n = windows.len();
        let s = &self.shared;
        if n > s.scales.len() || s.failed.load(SeqCst) {
            return None;
        }
        let recent = self.last_end.is_some_and(|t| t.elapsed() < 2 * SPIN);
        if !recent && s.sleeping.load(SeqCst) {
            // The helper parked, and frames are not coming fast (a stream at camera rate):
            // waking it costs the caller a system call and the woken thread starts late on a
            // cold core (measured slower than one thread), so this frame runs here alone.
            let found = s.scales[..n]
                .iter()
                .zip(windows)
                .map(|(m, &win)| scale_candidates_for(gray, win, c, limits, &mut lock(m).0))
                .collect();
            self.last_end = Some(Instant::now());
            return Some(found);
        }
        let mut frame = self.frame.take().filter(|f| Arc::strong_count(f) == 1);
        match frame.as_mut().and_then(Arc::get_mut) {
            Some(f) => {
                if f.gray.dimensions() == gray.dimensions() {
                    f.gray.copy_from_slice(gray);
                } else {
                    f.gray = gray.clone();
                }
                f.windows.clear();
                f.windows.extend_from_slice(windows);
                f.c = c;
                f.limits = *limits;
            }
            None => {
                frame = Some(Arc::new(Frame {
                    gray: gray.clone(),
                    windows: windows.to_vec(),
                    c,
                    limits: *limits,
                }))
            }
        }
        let frame = frame?;
        *lock(&s.frame) = Some(Arc::clone(&frame));
        self.generation = self.generation.wrapping_add(1);
        let gen = self.generation;
        s.done.store(0, SeqCst);
        // Publishes the frame: the helper reads it after it sees the new generation.
        s.claim.store(u64::from(gen) << 32, SeqCst);
        if s.sleeping.load(SeqCst) {
            // Frames follow each other closely: woken now, it joins if it wakes in time and
            // spins for the next one.
            if let Some(t) = &self.thread {
                t.thread().unpark();
            }
        }
        s.work(gen, &frame);
        // The helper is inside a window it claimed: it finishes within one window's time.
        let mut spins = 0u32;
        while s.done.load(SeqCst) < n && !s.failed.load(SeqCst) {
            spins = spins.saturating_add(1);
            if spins < 1 << 14 {
                std::hint::spin_loop();
            } else {
                thread::yield_now();
            }
        }
        *lock(&s.frame) = None;
        self.frame = Some(frame);
        self.last_end = Some(Instant::now());
        if s.failed.load(SeqCst) {
            return None;
        }
        Some(
            s.scales[..n]
                .iter()
                .map(|m| std::mem::take(&mut lock(m).1))
                .collect(),
        )
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        self.shared.exit.store(true, SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// The helper's loop: wait (spin, then park) for a new generation, claim windows, repeat.
fn helper(s: &Shared) {
    let mut seen = 0u32;
    loop {
        let mut start = Instant::now();
        let mut spins = 0u32;
        let gen = loop {
            if s.exit.load(SeqCst) {
                return;
            }
            let gen = (s.claim.load(SeqCst) >> 32) as u32;
            if gen != seen {
                break gen;
            }
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            s.sleeping.store(true, SeqCst);
            // Re-checked after announcing the sleep: a frame posted before it is seen here,
            // one posted after it finds `sleeping` and unparks.
            if (s.claim.load(SeqCst) >> 32) as u32 == seen && !s.exit.load(SeqCst) {
                thread::park();
            }
            s.sleeping.store(false, SeqCst);
            start = Instant::now();
        };
        seen = gen;
        let Some(frame) = lock(&s.frame).clone() else {
            continue;
        };
        if catch_unwind(AssertUnwindSafe(|| s.work(gen, &frame))).is_err() {
            s.failed.store(true, SeqCst);
        }
    }
}
