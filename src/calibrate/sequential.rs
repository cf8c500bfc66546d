//! The standard error of a point's mean angle over correlated frames, and the stop rule of
//! sequential measurement (`[simulation] target_stderr_deg`, guide 4.3).
//!
//! Successive frames of a rolling bed are correlated (an avalanche spans several frames), so
//! std / sqrt(n) claims too much. The estimate here treats the series as AR(1): with the lag-1
//! autocorrelation r of the series, the effective sample size is n (1 - r) / (1 + r) and the
//! standard error s / sqrt(n_eff), s the sample standard deviation. r is clamped to [0, 0.99]:
//! a negative estimate (noise, on a few samples) never makes the error smaller than that of
//! independent frames.

/// Fewest samples before sequential measurement may stop a point.
pub const MIN_SAMPLES: usize = 5;

/// Standard error of the mean of `values` (in time order), AR(1) effective sample size
/// (module documentation); `None` with fewer than 2 values.
pub fn stderr_of_mean(values: &[f64]) -> Option<f64> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    if ss == 0.0 {
        return Some(0.0);
    }
    let lag: f64 = values
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum();
    let r = (lag / ss).clamp(0.0, 0.99);
    let n_eff = n as f64 * (1.0 - r) / (1.0 + r);
    let var = ss / (n - 1) as f64;
    Some((var / n_eff).sqrt())
}

/// Whether a point measured `values` (in time order) may stop at `target` degrees: at least
/// [`MIN_SAMPLES`] and a standard error below the target.
pub fn may_stop(values: &[f64], target: Option<f64>) -> bool {
    let Some(target) = target else {
        return false;
    };
    values.len() >= MIN_SAMPLES && stderr_of_mean(values).is_some_and(|se| se < target)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_xoshiro::Xoshiro256PlusPlus;
    use rand_xoshiro::rand_core::{RngCore, SeedableRng};

    /// An AR(1) series x_t = phi x_(t-1) + e_t, e ~ N(0, 1), started from its stationary law.
    fn ar1(phi: f64, n: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        let mut normal = || {
            let u = |r: &mut Xoshiro256PlusPlus| {
                ((r.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(rng), u(rng));
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        };
        let mut x = normal() / (1.0 - phi * phi).sqrt();
        (0..n)
            .map(|_| {
                x = phi * x + normal();
                x
            })
            .collect()
    }

    #[test]
    fn the_stderr_of_an_ar1_series_is_that_of_its_effective_sample_size() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        // Long series: the asymptotic standard error of the mean is 1 / ((1 - phi) sqrt n).
        for phi in [0.0, 0.5, 0.8] {
            let n = 40_000;
            let se = stderr_of_mean(&ar1(phi, n, &mut rng)).unwrap();
            let exact = 1.0 / ((1.0 - phi) * (n as f64).sqrt());
            assert!(
                (se / exact - 1.0).abs() < 0.05,
                "phi {phi}: {se} vs {exact}"
            );
        }
        // Short series of 30, as a point measures: the mean estimate against the spread of
        // the means over many series, within 25 %; std / sqrt(n) would be 1.7 times too small.
        let (phi, n, reps) = (0.5, 30, 4000);
        let (mut means, mut ses) = (Vec::new(), Vec::new());
        for _ in 0..reps {
            let x = ar1(phi, n, &mut rng);
            means.push(x.iter().sum::<f64>() / n as f64);
            ses.push(stderr_of_mean(&x).unwrap());
        }
        let m = means.iter().sum::<f64>() / reps as f64;
        let spread = (means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / reps as f64).sqrt();
        let se = ses.iter().sum::<f64>() / reps as f64;
        assert!((se / spread - 1.0).abs() < 0.25, "{se} vs {spread}");
    }

    #[test]
    fn a_point_stops_only_with_enough_samples_below_the_target() {
        assert_eq!(stderr_of_mean(&[1.0]), None);
        assert_eq!(stderr_of_mean(&[2.0, 2.0, 2.0]), Some(0.0));
        let calm = [30.0, 30.1, 29.9, 30.0];
        assert!(!may_stop(&calm, Some(0.5)), "fewer than MIN_SAMPLES");
        let calm = [30.0, 30.1, 29.9, 30.0, 30.1];
        assert!(may_stop(&calm, Some(0.5)));
        assert!(!may_stop(&calm, None), "off");
        assert!(!may_stop(&[30.0, 34.0, 26.0, 31.0, 29.0], Some(0.5)));
        // Anticorrelated noise counts as independent, never better.
        let alt = [29.0, 31.0, 29.0, 31.0, 29.0, 31.0];
        let iid = (alt.iter().map(|v| (v - 30.0f64).powi(2)).sum::<f64>() / 5.0 / 6.0).sqrt();
        assert!((stderr_of_mean(&alt).unwrap() - iid).abs() < 1e-12);
    }
}
