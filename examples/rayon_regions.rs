//! How well a rayon parallel region of a given size scales from 1 to 2 threads on this machine
//! (the engine runs three regions per step: opening kick ~45 us, pairs ~650 us, gather ~350 us
//! on one thread for the plain drum). Each element takes four dependent square roots.
//!
//! `cargo run --release --example rayon_regions`

use std::time::Instant;

use rayon::prelude::*;

fn main() {
    for len in [2048usize, 8192, 32768, 131072] {
        let mut v = vec![0.0f64; len];
        let mut per_region = Vec::new();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool");
            pool.install(|| {
                let n = (8_000_000 / len).max(40);
                let t0 = Instant::now();
                for _ in 0..n {
                    let ch = (len / (8 * threads)).max(256);
                    v.par_chunks_mut(ch).for_each(|c| {
                        for x in c.iter_mut() {
                            for _ in 0..4 {
                                *x = (*x + 1.0).sqrt();
                            }
                        }
                    });
                }
                per_region.push(t0.elapsed().as_secs_f64() / n as f64 * 1e6);
            });
        }
        println!(
            "{len:>6} elements: 1 thread {:.1} us, 2 threads {:.1} us per region, speed-up {:.2}",
            per_region[0],
            per_region[1],
            per_region[0] / per_region[1]
        );
    }
}
