//! The node and interval evaluations split into tasks of a few dozen points, run on the
//! calling thread and helper threads.
//!
//! Each task writes its own disjoint part of the results, and the tasks of one call are
//! fixed by the node count alone, so every result is the same, bit for bit, on any
//! number of threads. Anything that sums over tasks is summed by the caller afterwards,
//! in a fixed order.
//!
//! Threads: one, the calling thread, unless `RAYON_NUM_THREADS` asks for more (read once,
//! at the first evaluation that has more than one task). More threads pay where
//! evaluations follow each other closely; in a solve, the solver's own work between two
//! callbacks lets the helpers fall asleep, and on the 2-core development machine (a
//! virtual machine) a sleeping core took about 1.8 ms to wake, longer than a callback,
//! so solves gained nothing. A caller that already runs on a rayon pool's thread shares
//! that pool instead. A process forked after the helpers started evaluates serially (the
//! helpers are not copied).

use std::any::Any;
use std::ops::Range;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock, PoisonError};

/// Points (nodes or intervals) per task: a multiple of the model tapes' 16 lanes. Measured
/// on the 2-core development machine (ballbot, N = 100 and 200, every scheme): 16, 32 and
/// 48 points per task time the same within the noise; 32 keeps 3 to 6 tasks at those N.
pub(crate) const TASK_POINTS: usize = 32;

/// The fewest nodes at which the evaluations are split into tasks. Below it a call is one
/// task on the calling thread: split at N = 50 (tasks of 12 points) the ballbot's
/// evaluations took 5-13 % longer.
pub(crate) const PARALLEL_MIN_NODES: usize = 64;

/// The ranges `0..count` is split into: one range below [`PARALLEL_MIN_NODES`] nodes, else
/// ranges of [`TASK_POINTS`] with a short remainder merged into the last one (so every
/// task has at least half of `TASK_POINTS` points: the model tapes' many-point paths never
/// fall back to their few-point ones).
pub(crate) fn task_ranges(count: usize, nodes: usize) -> Vec<Range<usize>> {
    if nodes < PARALLEL_MIN_NODES || count < 2 * TASK_POINTS {
        return std::iter::once(0..count).collect();
    }
    let mut ranges: Vec<Range<usize>> = (0..count)
        .step_by(TASK_POINTS)
        .map(|a| a..(a + TASK_POINTS).min(count))
        .collect();
    if ranges.last().is_some_and(|r| r.len() < TASK_POINTS / 2) {
        let last = ranges.pop().expect("at least two ranges");
        ranges.last_mut().expect("at least one range").end = last.end;
    }
    ranges
}

/// `data` cut into one piece per range (`stride` entries per point); the ranges are
/// consecutive from 0.
pub(crate) fn pieces<'a>(
    data: &'a mut [f64],
    ranges: &[Range<usize>],
    stride: usize,
) -> Vec<&'a mut [f64]> {
    let mut rest = data;
    ranges
        .iter()
        .map(|r| {
            let (piece, tail) = std::mem::take(&mut rest).split_at_mut(r.len() * stride);
            rest = tail;
            piece
        })
        .collect()
}

/// The helper threads of this process, started on first use.
struct Helpers {
    /// The process that started them.
    pid: u32,
    /// `None` with one thread, or if the threads could not be started.
    pool: Option<rayon::ThreadPool>,
}

static HELPERS: OnceLock<Helpers> = OnceLock::new();

/// Threads for the evaluations, the calling one included: `RAYON_NUM_THREADS` if it is
/// a positive number, else 1.
fn thread_count() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(1)
}

/// This process's helper pool, if it has more than the calling thread.
fn helpers() -> Option<&'static rayon::ThreadPool> {
    let h = HELPERS.get_or_init(|| {
        let helpers = thread_count() - 1;
        let pool = (helpers > 0)
            .then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(helpers)
                    .thread_name(|i| format!("rusttraj-nodes-{i}"))
                    .build()
                    .ok()
            })
            .flatten();
        Helpers {
            pid: std::process::id(),
            pool,
        }
    });
    h.pool.as_ref().filter(|_| h.pid == std::process::id())
}

/// Runs `work` on every task: on the calling thread alone for a single task or without
/// helpers, else on the calling thread and the helpers, each taking the next task until
/// none is left. A panic in a task is raised here once every task started has ended.
pub(crate) fn run<T: Send>(tasks: Vec<T>, work: impl Fn(T) + Sync) {
    if tasks.len() < 2 {
        tasks.into_iter().for_each(work);
        return;
    }
    let count = tasks.len();
    let queue = Mutex::new(tasks.into_iter());
    let step = || {
        let task = queue.lock().unwrap_or_else(PoisonError::into_inner).next();
        task.map(&work).is_some()
    };
    if rayon::current_thread_index().is_some() {
        // On a pool's thread, rayon's scope waits by running the jobs nobody took.
        let others = (rayon::current_num_threads() - 1).min(count - 1);
        rayon::scope(|s| {
            for _ in 0..others {
                s.spawn(|_| while step() {});
            }
            while step() {}
        });
    } else if let Some(pool) = helpers() {
        let others = pool.current_num_threads().min(count - 1);
        with_helpers(pool, others, &step);
    } else {
        while step() {}
    }
}

/// Runs `step` (which runs the next task, `false` once none is left) on the calling
/// thread until it returns `false`, while up to `others` of `pool`'s threads call it too
/// as soon as they are free. Unlike a rayon scope, the caller never waits for a helper
/// that has not started: on a loaded machine, where the helpers get no core in time, it
/// does the work alone at the serial cost. It waits only for the tasks helpers started.
fn with_helpers(pool: &rayon::ThreadPool, others: usize, step: &(dyn Fn() -> bool + Sync)) {
    // SAFETY: helpers call `step` only between entering (while `open`) and leaving, and
    // this function returns only after closing and seeing no helper inside (both under
    // the same lock), also when `step` panics here; a helper's panic is caught and ends
    // its stay inside. So no call outlives the borrow the lifetime is erased from.
    let step: &'static (dyn Fn() -> bool + Sync) = unsafe { std::mem::transmute(step) };
    let call = Arc::new(Call {
        step,
        state: Mutex::new(CallState {
            open: true,
            inside: 0,
            panic: None,
        }),
        left: Condvar::new(),
    });
    for _ in 0..others {
        let call = Arc::clone(&call);
        pool.spawn(move || call.help());
    }
    let mine = catch_unwind(AssertUnwindSafe(|| while step() {}));
    let mut state = call.lock();
    state.open = false;
    while state.inside > 0 {
        state = call
            .left
            .wait(state)
            .unwrap_or_else(PoisonError::into_inner);
    }
    let theirs = state.panic.take();
    drop(state);
    if let Err(payload) = mine {
        resume_unwind(payload);
    }
    if let Some(payload) = theirs {
        resume_unwind(payload);
    }
}

/// One call of [`with_helpers`], shared with the helpers.
struct Call {
    /// The caller's `step`, valid while `state.open` or `state.inside > 0`.
    step: &'static (dyn Fn() -> bool + Sync),
    state: Mutex<CallState>,
    /// Signalled when the last helper inside leaves.
    left: Condvar,
}

struct CallState {
    /// Whether helpers may still enter (the caller has not finished).
    open: bool,
    /// Helpers running a step.
    inside: usize,
    /// The first panic of a helper's step.
    panic: Option<Box<dyn Any + Send>>,
}

impl Call {
    fn lock(&self) -> MutexGuard<'_, CallState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// A helper's part: steps while the call is open and tasks are left.
    fn help(&self) {
        loop {
            {
                let mut state = self.lock();
                if !state.open {
                    return;
                }
                state.inside += 1;
            }
            let more = catch_unwind(AssertUnwindSafe(|| (self.step)()));
            let mut state = self.lock();
            state.inside -= 1;
            let more = match more {
                Ok(more) => more,
                Err(payload) => {
                    state.panic.get_or_insert(payload);
                    false
                }
            };
            if state.inside == 0 && !state.open {
                self.left.notify_all();
            }
            if !more {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_every_point_once_in_order() {
        for nodes in [2, 25, 63, 64, 65, 100, 200, 1001] {
            for count in [nodes - 1, nodes] {
                let ranges = task_ranges(count, nodes);
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges.last().unwrap().end, count);
                for pair in ranges.windows(2) {
                    assert_eq!(pair[0].end, pair[1].start);
                }
                if ranges.len() > 1 {
                    assert!(ranges.iter().all(|r| r.len() >= TASK_POINTS / 2));
                }
                assert_eq!(ranges.len() == 1, nodes < PARALLEL_MIN_NODES || count < 64);
            }
        }
    }

    #[test]
    fn every_task_runs_once_on_any_pool() {
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut out = vec![0usize; 50];
            pool.install(|| {
                let tasks: Vec<(usize, &mut usize)> = out.iter_mut().enumerate().collect();
                run(tasks, |(i, o)| *o += i + 1);
            });
            assert_eq!(out, (1..=50).collect::<Vec<_>>());
        }
        let mut out = vec![0usize; 50];
        let tasks: Vec<(usize, &mut usize)> = out.iter_mut().enumerate().collect();
        run(tasks, |(i, o)| *o += i + 1);
        assert_eq!(out, (1..=50).collect::<Vec<_>>());
    }

    #[test]
    fn a_panicking_task_is_raised_after_the_others_ended() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        for panicking in [0, 7, 49] {
            let done = Mutex::new(vec![false; 50]);
            let result = catch_unwind(AssertUnwindSafe(|| {
                let tasks: Vec<usize> = (0..50).collect();
                with_helpers_of(&pool, tasks, |i| {
                    std::thread::sleep(std::time::Duration::from_micros(200));
                    assert!(i != panicking, "task {i}");
                    done.lock().unwrap()[i] = true;
                });
            }));
            let message = result.unwrap_err();
            assert_eq!(
                message.downcast_ref::<String>().unwrap(),
                &format!("task {panicking}")
            );
            // Nothing still runs: every task but the panicking one may have run, none later.
            let snapshot = done.lock().unwrap().clone();
            std::thread::sleep(std::time::Duration::from_millis(5));
            assert_eq!(*done.lock().unwrap(), snapshot);
            assert!(!snapshot[panicking]);
        }
    }

    /// [`run`]'s path for a caller outside any pool, with `pool` as the helpers.
    fn with_helpers_of(pool: &rayon::ThreadPool, tasks: Vec<usize>, work: impl Fn(usize) + Sync) {
        let queue = Mutex::new(tasks.into_iter());
        let step = || {
            let task = queue.lock().unwrap_or_else(PoisonError::into_inner).next();
            task.map(&work).is_some()
        };
        with_helpers(pool, pool.current_num_threads(), &step);
    }
}
