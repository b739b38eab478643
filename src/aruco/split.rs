//! The candidate stage as claimed tasks ([`Plan::PerWindow`](crate::schedule::Plan), chosen
//! for mid-sized images on 2+ threads): each window's threshold (in one band) and its
//! contours are separate tasks, claimed in a fixed order by the plan's workers, rayon tasks
//! of the caller's pool. Whole windows as tasks cannot balance three windows on two threads (one
//! thread runs two of them while the other idles); with thresholds and contours apart, one
//! thread starts the smallest window's contours (the noisiest, the most work) while the
//! other runs the remaining thresholds.
//!
//! Claim order: T₀, C₀, T₁ … Tₖ₋₁, C₁ … Cₖ₋₁ (T a threshold, C its contours). The order is
//! topological, so a thread that claims Cᵢ finds Tᵢ finished or running on another thread,
//! and waits for it by spinning (bounded: that thread is running it). Each window's output
//! does not depend on which thread ran it.

use super::candidates::{scale_candidates, threshold_scale, Limits, ScaleScratch};
use super::pair::lock;
use super::types::Candidate;
use image::GrayImage;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// One window's shared state.
struct Slot<'a> {
    scratch: Mutex<&'a mut ScaleScratch>,
    thresholded: AtomicBool,
    found: Mutex<Vec<Candidate>>,
}

/// Sets `failed` if dropped while unwinding, so no thread waits for a task that died.
pub(super) struct FailOnUnwind<'a>(pub(super) &'a AtomicBool);

impl Drop for FailOnUnwind<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.store(true, Ordering::Release);
        }
    }
}

/// The task at claim position `k` of `n` windows: (window, is the threshold).
pub(super) fn task(k: usize, n: usize) -> (usize, bool) {
    match k {
        0 => (0, true),
        1 => (0, false),
        _ if k < n + 1 => (k - 1, true),
        _ => (k - n, false),
    }
}

/// Every window's candidates (in window order), computed by `workers` rayon tasks together.
pub(super) fn claimed_windows(
    gray: &GrayImage,
    windows: &[u32],
    c: f64,
    limits: &Limits,
    scales: &mut [ScaleScratch],
    workers: usize,
) -> Vec<Vec<Candidate>> {
    let n = windows.len();
    let slots: Vec<Slot<'_>> = scales[..n]
        .iter_mut()
        .map(|s| Slot {
            scratch: Mutex::new(s),
            thresholded: AtomicBool::new(false),
            found: Mutex::new(Vec::new()),
        })
        .collect();
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let work = || {
        let _guard = FailOnUnwind(&failed);
        loop {
            let k = next.fetch_add(1, Ordering::Relaxed);
            if k >= 2 * n {
                return;
            }
            let (i, is_threshold) = task(k, n);
            let slot = &slots[i];
            if is_threshold {
                let mut s = lock(&slot.scratch);
                threshold_scale(gray, windows[i], c, 1, &mut s);
                drop(s);
                slot.thresholded.store(true, Ordering::Release);
            } else {
                while !slot.thresholded.load(Ordering::Acquire) {
                    if failed.load(Ordering::Acquire) {
                        return;
                    }
                    std::hint::spin_loop();
                }
                let found = scale_candidates(limits, &mut lock(&slot.scratch));
                *lock(&slot.found) = found;
            }
        }
    };
    (0..workers.clamp(1, n.max(1)))
        .into_par_iter()
        .for_each(|_| work());
    slots
        .into_iter()
        .map(|s| s.found.into_inner().unwrap_or_else(|e| e.into_inner()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_claim_order_is_every_task_once_each_threshold_before_its_contours() {
        for n in 1..8 {
            let order: Vec<(usize, bool)> = (0..2 * n).map(|k| task(k, n)).collect();
            for i in 0..n {
                let t = order.iter().position(|&x| x == (i, true));
                let c = order.iter().position(|&x| x == (i, false));
                assert!(
                    matches!((t, c), (Some(t), Some(c)) if t < c),
                    "n {n} window {i}"
                );
            }
            let mut sorted = order.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), 2 * n);
        }
    }
}
