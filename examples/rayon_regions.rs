//! How well a parallel region of a given size scales from 1 to 2 threads on this machine (the
//! engine runs three regions per step: opening kick ~40 us, pairs ~460 us, gather ~220 us on one
//! thread for the plain drum). Each element takes four dependent square roots.
//!
//! Two ways to run the same regions on 2 threads: rayon (`par_chunks_mut`, a fork-join per
//! region, as the engine does now) and two persistent threads that each own half the elements
//! and meet at a spinning barrier after every region (what a persistent worker loop would do).
//!
//! `cargo run --release --example rayon_regions`

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

fn work(c: &mut [f64]) {
    for x in c.iter_mut() {
        for _ in 0..4 {
            *x = (*x + 1.0).sqrt();
        }
    }
}

/// A sense-reversing spin barrier for `n` threads.
struct Barrier {
    count: AtomicUsize,
    generation: AtomicUsize,
    n: usize,
}

impl Barrier {
    fn wait(&self) {
        let g = self.generation.load(Ordering::Acquire);
        if self.count.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.count.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
        } else {
            while self.generation.load(Ordering::Acquire) == g {
                std::hint::spin_loop();
            }
        }
    }
}

fn rayon_regions(v: &mut [f64], threads: usize, regions: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        let t0 = Instant::now();
        for _ in 0..regions {
            let ch = (v.len() / (8 * threads)).max(256);
            v.par_chunks_mut(ch).for_each(work);
        }
        t0.elapsed().as_secs_f64() / regions as f64 * 1e6
    })
}

fn spin_regions(v: &mut [f64], regions: usize) -> f64 {
    let barrier = Barrier {
        count: AtomicUsize::new(0),
        generation: AtomicUsize::new(0),
        n: 2,
    };
    let half = v.len() / 2;
    let (a, b) = v.split_at_mut(half);
    let t0 = Instant::now();
    std::thread::scope(|s| {
        s.spawn(|| {
            for _ in 0..regions {
                work(b);
                barrier.wait();
            }
        });
        for _ in 0..regions {
            work(a);
            barrier.wait();
        }
    });
    t0.elapsed().as_secs_f64() / regions as f64 * 1e6
}

fn main() {
    for len in [2048usize, 8192, 32768, 131072] {
        let mut v = vec![0.0f64; len];
        let regions = (8_000_000 / len).max(40);
        let one = rayon_regions(&mut v, 1, regions);
        let two = rayon_regions(&mut v, 2, regions);
        let spin = spin_regions(&mut v, regions);
        println!(
            "{len:>6} elements: 1 thread {one:.1} us; 2 threads: rayon {two:.1} us ({:.2}x), \
             persistent + spin barrier {spin:.1} us ({:.2}x) per region",
            one / two,
            one / spin
        );
    }
}
