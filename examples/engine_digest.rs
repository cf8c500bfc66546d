//! Runs the `bench --case plain` drum (0L+0I, dry beech, F 10 %, 5 rpm, from the settled bed)
//! for a fixed number of steps and prints a digest of the bits of every position, velocity and
//! angular velocity. An optimisation of the engine that must not change results (reordering
//! memory, splitting loops) must leave the digest unchanged.
//!
//! `cargo run --release --example engine_digest -- [STEPS] [--threads N] [--batch B]` (default
//! 2000 steps, in one `World::run` call or in calls of B steps as `bench` makes them; `--warm W`
//! runs W untimed steps first;
//! the settled bed comes from results/cache like `bench`).

use std::path::Path;
use std::time::Instant;

use drumcal::config::scenario::{Overrides, Scenario};
use drumcal::drum::drum_world;

type Error = Box<dyn std::error::Error + Send + Sync>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps: u64 = args
        .iter()
        .enumerate()
        .find(|(k, a)| {
            !a.starts_with("--")
                && a.parse::<u64>().is_ok()
                && (*k == 0 || !["--threads", "--batch", "--warm"].contains(&args[k - 1].as_str()))
        })
        .map(|(_, a)| a)
        .map_or(Ok(2000), |a| a.parse())?;
    let threads: usize = match args.iter().position(|a| a == "--threads") {
        Some(k) => args.get(k + 1).ok_or("--threads needs a value")?.parse()?,
        None => 0,
    };
    // Steps per `World::run` call (default all at once; `bench` runs calls of 50).
    let batch: u64 = match args.iter().position(|a| a == "--batch") {
        Some(k) => args.get(k + 1).ok_or("--batch needs a value")?.parse()?,
        None => steps.max(1),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| -> Result<(), Error> {
        let flags = Overrides {
            drum: Some("0L+0I".into()),
            material: Some("dry".into()),
            fill: Some(0.10),
            rpm: Some(5.0),
            revolutions: Some(1.0),
            ..Default::default()
        };
        let s = Scenario::load(None, &flags)?;
        let cache = Path::new("results/cache");
        let bed = s.settled_bed(Some(cache), |_| {})?;
        let mut world = drum_world(&s.geometry, &s.material, &bed, s.rpm, s.dt)?;
        // Untimed steps first (`--warm W`), e.g. to time a rolling bed as `bench` does.
        if let Some(k) = args.iter().position(|a| a == "--warm") {
            let w: u64 = args.get(k + 1).ok_or("--warm needs a value")?.parse()?;
            world.run(w)?;
        }
        let t0 = Instant::now();
        let mut done = 0;
        while done < steps {
            let n = batch.min(steps - done);
            world.run(n)?;
            done += n;
        }
        let wall = t0.elapsed().as_secs_f64();
        // FNV-1a over the bits, particle by particle.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let p = &world.particles;
        for i in 0..p.len() {
            for v in [p.position[i], p.velocity[i], p.angular_velocity[i]] {
                for x in v.iter() {
                    for b in x.to_bits().to_le_bytes() {
                        h = (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
                    }
                }
            }
        }
        println!(
            "{} particles, {} threads, {steps} steps in {wall:.2} s ({:.3e} particle-steps/s): digest {h:016x}",
            p.len(),
            rayon::current_num_threads(),
            p.len() as f64 * steps as f64 / wall
        );
        Ok(())
    })
}
