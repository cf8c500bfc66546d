//! The threads of the rayon pool held together over a batch of steps.
//!
//! A step has two parallel stages of a few hundred microseconds each (pairs, then gather), and
//! between them only microseconds of serial work. As separate rayon regions, a thread that has
//! finished its share goes idle, and rayon soon puts an idle thread to sleep; waking it for the
//! next region costs tens of microseconds on a VM. Measured on the `plain` bench drum with 2
//! threads (busy time per thread inside each region): the second thread was idle for a quarter
//! of the gather stage and a tenth of the pair stage.
//!
//! A [`Team`] keeps the other threads of the pool spinning between stages for as long as one
//! [`Team::with`] call lasts (one `World::run`). A stage is `n` chunks cut into one contiguous
//! range per member; the leader (the thread that called `with`) and every helper run their own
//! range, then take chunks from the backs of the others' until none are left, so the threads
//! end together whatever each chunk costs. Each member counts its finished chunks on a cache
//! line of its own, so no chunk writes a line that the other threads also write. The leader never waits for a helper
//! that has not started: with none (a pool of one, or the other threads busy with other work)
//! it runs every chunk itself. Which thread runs which chunk never changes a result: the
//! stages write disjoint outputs per chunk and reduce with order-free operations.

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::ptr;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use super::shared::Split;

/// Spins before a waiting thread starts yielding its core (about 50-100 us).
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

/// Waits until `ready()`, spinning first and then yielding the core to others.
#[inline]
fn wait_until(mut ready: impl FnMut() -> bool) {
    let mut spins = 0u32;
    while !ready() {
        if spins < SPINS_BEFORE_YIELD {
            spins += 1;
            std::hint::spin_loop();
        } else {
            std::thread::yield_now();
        }
    }
}

/// Most threads in a team (the rest of a larger pool does not help).
const MAX_MEMBERS: usize = 64;

/// Chunks `front..back` of one member's range, packed as `back << 32 | front`, alone on its
/// cache line.
#[repr(align(64))]
struct Range(AtomicU64);

impl Range {
    /// Takes the first chunk (the range's owner) or, with `last`, the last one (a member that
    /// has run out of its own).
    #[inline]
    fn take(&self, last: bool) -> Option<usize> {
        let mut w = self.0.load(Ordering::Relaxed);
        loop {
            let (front, back) = (w & 0xffff_ffff, w >> 32);
            if front >= back {
                return None;
            }
            let (rest, k) = if last {
                (w - (1 << 32), back - 1)
            } else {
                (w + 1, front)
            };
            match self
                .0
                .compare_exchange_weak(w, rest, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => return Some(k as usize),
                Err(now) => w = now,
            }
        }
    }
}

/// One stage: `n` chunks of work, cut into one contiguous range per member. A member runs its
/// own range from the front (so each thread works on the same particles stage after stage and
/// step after step, and their data stay in its cache), then takes chunks from the backs of
/// the others' ranges.
struct Stage<'f> {
    f: &'f (dyn Fn(usize) + Sync),
    members: usize,
    ranges: [Range; MAX_MEMBERS],
    /// Chunks finished, per member (each on its own cache line, so that finishing a chunk
    /// never waits for a line the other threads are writing).
    done: [Range; MAX_MEMBERS],
    panicked: AtomicBool,
    work: Option<&'f WorkClock>,
}

impl Stage<'_> {
    /// Takes and runs chunks, member `me`'s own first, until none are left.
    fn run_chunks(&self, me: usize) {
        let m = self.members;
        loop {
            let k = self.ranges[me]
                .take(false)
                .or_else(|| (1..m).find_map(|d| self.ranges[(me + d) % m].take(true)));
            let Some(k) = k else { return };
            let t0 = self.work.map(|_| Instant::now());
            if catch_unwind(AssertUnwindSafe(|| (self.f)(k))).is_err() {
                self.panicked.store(true, Ordering::Relaxed);
            }
            if let (Some(work), Some(t0)) = (self.work, t0) {
                work.add(me, t0);
            }
            self.done[me].0.fetch_add(1, Ordering::Release);
        }
    }
}

/// Time spent inside chunks, summed over the threads that ran them (ns). With the wall time
/// of the stages it separates the work from the waiting: on T threads the stages take at least
/// work / T, and a slower work rate than on one thread is the machine's (caches, shared cores).
/// Each member counts on a cache line of its own, so that counting does not move a line
/// between the threads after every chunk (which would slow the very run it measures).
#[derive(Debug)]
pub struct WorkClock([Count; MAX_MEMBERS]);

/// One member's counters (ns inside chunks, chunks run), alone on their cache line.
#[derive(Debug, Default)]
#[repr(align(64))]
struct Count(AtomicU64, AtomicU64);

impl Default for WorkClock {
    fn default() -> Self {
        WorkClock(std::array::from_fn(|_| Count::default()))
    }
}

impl Clone for WorkClock {
    fn clone(&self) -> Self {
        WorkClock(std::array::from_fn(|m| {
            let c = &self.0[m];
            Count(
                AtomicU64::new(c.0.load(Ordering::Relaxed)),
                AtomicU64::new(c.1.load(Ordering::Relaxed)),
            )
        }))
    }
}

impl WorkClock {
    /// Adds the time since `since` to member `me`'s count.
    #[inline]
    fn add(&self, me: usize, since: Instant) {
        let c = &self.0[me];
        c.0.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
        c.1.fetch_add(1, Ordering::Relaxed);
    }

    /// Per member of the team (the leader first, then the helpers in the order they joined, up
    /// to the last that ran a chunk): seconds inside chunks and chunks run.
    pub fn by_member(&self) -> Vec<(f64, u64)> {
        let all: Vec<(f64, u64)> = self
            .0
            .iter()
            .map(|c| {
                let ns = c.0.load(Ordering::Relaxed);
                (ns as f64 * 1e-9, c.1.load(Ordering::Relaxed))
            })
            .collect();
        let used = all.iter().rposition(|m| m.1 > 0).map_or(0, |k| k + 1);
        all[..used].to_vec()
    }

    /// Seconds counted so far, summed over the members.
    pub fn seconds(&self) -> f64 {
        let ns: u64 = self.0.iter().map(|c| c.0.load(Ordering::Relaxed)).sum();
        ns as f64 * 1e-9
    }
}

/// The leader and the helpers of one [`Team::with`] call.
pub struct Team<'w> {
    helpers: usize,
    /// Where chunk times are counted, if they are.
    work: Option<&'w WorkClock>,
    /// The stage being run, or null between stages.
    current: AtomicPtr<Stage<'static>>,
    /// Counts stages published, so a helper sees each new one.
    generation: AtomicU64,
    /// Helpers looking at `current` (the leader waits for none before the stage goes away).
    busy: AtomicUsize,
    /// Helpers that have joined (each takes the next member number).
    joined: AtomicUsize,
    stop: AtomicBool,
}

impl<'w> Team<'w> {
    fn new(helpers: usize, work: Option<&'w WorkClock>) -> Team<'w> {
        Team {
            helpers,
            work,
            current: AtomicPtr::new(ptr::null_mut()),
            generation: AtomicU64::new(0),
            busy: AtomicUsize::new(0),
            joined: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        }
    }

    /// A team of the calling thread alone: every stage runs its chunks in order.
    pub fn solo() -> Team<'static> {
        Team::solo_timed(None)
    }

    /// The same, counting the time of its chunks in `work`.
    pub fn solo_timed(work: Option<&'w WorkClock>) -> Team<'w> {
        Team::new(0, work)
    }

    /// Runs `body` with a team of the current rayon pool: the pool's other threads help with
    /// the team's stages until `body` returns. A pool of one gives [`Team::solo`].
    pub fn with<R: Send>(body: impl FnOnce(&Team) -> R + Send) -> R {
        Team::with_timed(None, body)
    }

    /// [`Team::with`], counting the time of every chunk in `work` (two clock reads per chunk,
    /// for benchmarks).
    pub fn with_timed<R: Send>(
        work: Option<&'w WorkClock>,
        body: impl FnOnce(&Team<'w>) -> R + Send,
    ) -> R {
        let helpers = rayon::current_num_threads().clamp(1, MAX_MEMBERS) - 1;
        if helpers == 0 {
            return body(&Team::solo_timed(work));
        }
        let team = Team::new(helpers, work);
        rayon::scope(|s| {
            for _ in 0..helpers {
                s.spawn(|_| team.help());
            }
            let out = catch_unwind(AssertUnwindSafe(|| body(&team)));
            team.stop.store(true, Ordering::Release);
            match out {
                Ok(r) => r,
                Err(e) => resume_unwind(e),
            }
        })
    }

    /// Runs `f(0)`, ..., `f(n - 1)`, each exactly once, on the team's threads; returns when all
    /// have finished (a panic in any of them is raised here once all have finished).
    pub fn for_each(&self, n: usize, f: &(dyn Fn(usize) + Sync)) {
        if self.helpers == 0 {
            match self.work {
                None => (0..n).for_each(f),
                Some(work) => (0..n).for_each(|k| {
                    let t0 = Instant::now();
                    f(k);
                    work.add(0, t0);
                }),
            }
            return;
        }
        if n == 0 {
            return;
        }
        assert!(n < 1 << 32, "too many chunks");
        let members = self.helpers + 1;
        let stage = Stage {
            f,
            members,
            ranges: std::array::from_fn(|r| {
                let (front, back) = (r * n / members, (r + 1) * n / members);
                Range(AtomicU64::new(if r < members {
                    (back as u64) << 32 | front as u64
                } else {
                    0
                }))
            }),
            done: std::array::from_fn(|_| Range(AtomicU64::new(0))),
            panicked: AtomicBool::new(false),
            work: self.work,
        };
        // The pointer is valid until the stage is withdrawn below, after which no helper
        // dereferences it (`busy`); its lifetime is erased only for the atomic's type.
        let p = &stage as *const Stage<'_> as *mut Stage<'static>;
        self.current.store(p, Ordering::SeqCst);
        self.generation.fetch_add(1, Ordering::Release);
        stage.run_chunks(0);
        wait_until(|| {
            let done = stage.done[..members].iter();
            done.map(|d| d.0.load(Ordering::Acquire)).sum::<u64>() == n as u64
        });
        self.current.store(ptr::null_mut(), Ordering::SeqCst);
        wait_until(|| self.busy.load(Ordering::SeqCst) == 0);
        if stage.panicked.load(Ordering::Relaxed) {
            panic!("a chunk of a parallel stage panicked (its message is printed above)");
        }
    }

    /// Runs `f(c, part c of parts)` for c in `0..n`, as [`Team::for_each`]: each chunk
    /// writes its own parts of the arrays in `parts` (see `shared`), which nothing else
    /// reaches while the stage runs (they are moved in).
    #[inline]
    pub fn for_each_mut<P: Split>(&self, n: usize, parts: P, f: impl Fn(usize, P::Part) + Sync) {
        self.for_each(n, &|c| {
            // SAFETY: `for_each` runs each c once (a chunk that panics is not run again), and
            // `parts` is this call's own: part c is taken once.
            f(c, unsafe { parts.part(c) })
        });
    }

    /// A helper's loop: join every new stage until the leader stops.
    fn help(&self) {
        let me = self.joined.fetch_add(1, Ordering::Relaxed) + 1;
        let mut seen = 0;
        loop {
            let mut generation = seen;
            wait_until(|| {
                generation = self.generation.load(Ordering::Acquire);
                generation != seen || self.stop.load(Ordering::Acquire)
            });
            if generation == seen {
                return;
            }
            seen = generation;
            // Announce before looking, so that the leader, once it has withdrawn the stage,
            // waits for this helper to be done with it (both orders are sequentially
            // consistent: either the load sees null, or the leader sees `busy` raised).
            self.busy.fetch_add(1, Ordering::SeqCst);
            let p = self.current.load(Ordering::SeqCst);
            if !p.is_null() {
                // SAFETY: a non-null `current` points at the leader's live stage, and the
                // leader does not return from `for_each` while `busy` is raised.
                unsafe { &*p }.run_chunks(me);
            }
            self.busy.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// The largest of non-negative values put in from several threads (as bits: non-negative
/// doubles order like their bit patterns, so the result does not depend on the order).
pub struct MaxF64(AtomicU64);

impl MaxF64 {
    /// Starts at 0.
    pub fn new() -> MaxF64 {
        MaxF64(AtomicU64::new(0))
    }

    /// Puts in `x` (>= 0, or NaN, which is ignored as `f64::max` does).
    #[inline]
    pub fn put(&self, x: f64) {
        // A read first: once the maximum is up, most puts leave it as it is, and a read-modify-
        // write would take the cache line from the other threads every time.
        if x > 0.0 && x.to_bits() > self.0.load(Ordering::Relaxed) {
            self.0.fetch_max(x.to_bits(), Ordering::Relaxed);
        }
    }

    /// The largest value put in.
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
}

impl Default for MaxF64 {
    fn default() -> Self {
        MaxF64::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
    }

    #[test]
    fn the_work_clock_counts_every_chunk_once_for_the_member_that_ran_it() {
        for threads in [1, 2, 3] {
            let clock = WorkClock::default();
            pool(threads).install(|| {
                Team::with_timed(Some(&clock), |team| {
                    for _ in 0..200 {
                        team.for_each(37, &|k| {
                            std::hint::black_box((0..50 * k).sum::<usize>());
                        });
                    }
                })
            });
            let members = clock.by_member();
            assert!(
                !members.is_empty() && members.len() <= threads,
                "{threads} threads: {members:?}"
            );
            assert_eq!(members.iter().map(|m| m.1).sum::<u64>(), 200 * 37);
            let summed: f64 = members.iter().map(|m| m.0).sum();
            assert!((summed - clock.seconds()).abs() < 1e-9, "{members:?}");
        }
    }

    #[test]
    fn every_chunk_runs_exactly_once_in_every_stage() {
        for threads in [1, 2, 3] {
            let counts: Vec<AtomicUsize> = (0..97).map(|_| AtomicUsize::new(0)).collect();
            pool(threads).install(|| {
                Team::with(|team| {
                    for stage in 0..500 {
                        team.for_each(counts.len() - stage % 3, &|k| {
                            counts[k].fetch_add(1, Ordering::Relaxed);
                        });
                    }
                })
            });
            for (k, c) in counts.iter().enumerate() {
                let expect = (0..500).filter(|s| k < 97 - s % 3).count();
                assert_eq!(
                    c.load(Ordering::Relaxed),
                    expect,
                    "{threads} threads, chunk {k}"
                );
            }
        }
    }

    #[test]
    fn a_stage_sees_the_writes_of_the_stage_before() {
        // Stage A writes a[k] = round; stage B reads the whole of a (other chunks' writes).
        let a: Vec<AtomicU64> = (0..64).map(|_| AtomicU64::new(0)).collect();
        let bad = AtomicUsize::new(0);
        pool(2).install(|| {
            Team::with(|team| {
                for round in 1..=300u64 {
                    team.for_each(a.len(), &|k| a[k].store(round, Ordering::Relaxed));
                    team.for_each(a.len(), &|_| {
                        if a.iter().any(|x| x.load(Ordering::Relaxed) != round) {
                            bad.fetch_add(1, Ordering::Relaxed);
                        }
                    });
                }
            })
        });
        assert_eq!(bad.load(Ordering::Relaxed), 0);
    }

    #[test]
    fn a_panic_in_a_chunk_reaches_the_caller_after_the_stage() {
        let ran = AtomicUsize::new(0);
        let out = catch_unwind(AssertUnwindSafe(|| {
            pool(2).install(|| {
                Team::with(|team| {
                    team.for_each(40, &|k| {
                        ran.fetch_add(1, Ordering::Relaxed);
                        assert!(k != 17, "chunk 17 fails");
                    })
                })
            })
        }));
        assert!(out.is_err());
        assert_eq!(
            ran.load(Ordering::Relaxed),
            40,
            "the other chunks still ran"
        );
    }

    #[test]
    fn teams_nested_in_parallel_work_finish() {
        // Several leaders in one pool (as calibration points run): none waits for a helper
        // that is busy leading its own team.
        let total = AtomicUsize::new(0);
        pool(2).install(|| {
            use rayon::prelude::*;
            (0..6).into_par_iter().for_each(|_| {
                Team::with(|team| {
                    for _ in 0..200 {
                        team.for_each(16, &|_| {
                            total.fetch_add(1, Ordering::Relaxed);
                        });
                    }
                })
            })
        });
        assert_eq!(total.load(Ordering::Relaxed), 6 * 200 * 16);
    }

    #[test]
    fn the_largest_value_does_not_depend_on_the_order() {
        let m = MaxF64::new();
        for x in [0.5, 2.0, f64::NAN, 1.0, 0.0] {
            m.put(x);
        }
        assert_eq!(m.get(), 2.0);
        assert_eq!(MaxF64::new().get(), 0.0);
    }
}
