//! The surrogate model of a calibration (guide 4.3.5): one Gaussian process per operating point
//! of its simulated angle over the unit cube, each with a noise term estimated from the data
//! (the bed-to-bed and frame noise of one evaluation), and from them the posterior of the score.
//!
//! The Gaussian processes are egobox-gp's (Matérn 5/2 correlation, constant mean, its
//! maximum-likelihood fit of the length scales). Ours: the noise term chosen by the profile
//! likelihood over a grid of nuggets, the closed-form expected absolute error of each point,
//! the Monte Carlo expected improvement of the score and the batch of proposals.

use egobox_gp::correlation_models::Matern52Corr;
use egobox_gp::mean_models::ConstantMean;
use egobox_gp::{GaussianProcess, ThetaTuning};
use linfa::DatasetBase;
use linfa::traits::Fit;
use ndarray::{Array1, Array2};
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};

use super::objective::Evaluation;
use crate::config::calibration::Calibration;

type Gp = GaussianProcess<f64, ConstantMean, Matern52Corr>;

/// Nuggets tried (noise variance over process variance, 1e-6 to 10 in steps of 10^0.25); the
/// one of highest likelihood wins.
const NUGGETS: [f64; 29] = {
    let mut n = [0.0; 29];
    let mut k = 0;
    // 10^(k/4 - 6), written without powf (not const).
    let quarter = [
        1.0,
        1.778_279_410_038_923,
        3.162_277_660_168_379_5,
        5.623_413_251_903_491,
    ];
    let mut decade = 1e-6;
    while k < 29 {
        n[k] = decade * quarter[k % 4];
        if k % 4 == 3 {
            decade *= 10.0;
        }
        k += 1;
    }
    n
};
/// Starts of egobox's length-scale optimization (besides its own initial guess).
const STARTS: usize = 4;
/// Log-normal width of the noise prior below the frames' standard error (a factor 2).
const NOISE_PRIOR_LN: f64 = std::f64::consts::LN_2;
/// Draws of the Monte Carlo expected improvement.
const DRAWS: usize = 256;

/// The model of one operating point's simulated angle.
pub struct PointModel {
    gp: Gp,
    nugget: f64,
    x: Array2<f64>,
    y: Array1<f64>,
    /// Standard deviation of one evaluation's angle about the model (its noise), degrees.
    pub noise_deg: f64,
}

impl PointModel {
    /// Fits the angles `y` at unit-cube points `x` (rows), the noise held softly at or above
    /// `floor_deg`; `None` with fewer than 3.
    fn fit(x: Array2<f64>, y: Array1<f64>, floor_deg: f64) -> Option<PointModel> {
        if x.nrows() < 3 {
            return None;
        }
        let data = DatasetBase::new(x.clone(), y.clone());
        let fit = |nugget: f64| {
            GaussianProcess::<f64, ConstantMean, Matern52Corr>::params(
                ConstantMean::default(),
                Matern52Corr::default(),
            )
            .nugget(nugget)
            .n_start(STARTS)
            .fit(&data)
            .ok()
            .filter(|gp| gp.likelihood().is_finite())
        };
        let noise = |gp: &Gp, nugget: f64| (nugget * gp.variance()).max(0.0).sqrt();
        // The profile log-likelihood (egobox's reduced likelihood is -2 / ln 10 times it, up to
        // a constant) plus a one-sided log-normal prior on the noise: none above the floor, a
        // factor 2 below it costs half a unit, so a few evaluations cannot read the frames'
        // scatter as signal while many may still find less noise.
        let posterior = |gp: &Gp, nugget: f64| {
            let l = gp.likelihood() * std::f64::consts::LN_10 / 2.0;
            let below = (floor_deg / noise(gp, nugget).max(1e-12)).ln().max(0.0);
            l - 0.5 * (below / NOISE_PRIOR_LN).powi(2)
        };
        let mut best: Option<(f64, Gp, f64)> = None;
        for nugget in NUGGETS {
            let Some(gp) = fit(nugget) else { continue };
            let l = posterior(&gp, nugget);
            if best.as_ref().is_none_or(|b| l > b.0) {
                best = Some((l, gp, nugget));
            }
        }
        let (_, gp, nugget) = best?;
        let noise_deg = (nugget * gp.variance()).max(0.0).sqrt();
        Some(PointModel {
            gp,
            nugget,
            x,
            y,
            noise_deg,
        })
    }

    /// The same model (length scales and nugget kept) with the pseudo-observations `(x, y)`
    /// added: the kriging believer of a batch.
    fn believing(&self, x: &[f64], y: f64) -> Option<PointModel> {
        let mut xs = self.x.clone();
        xs.push_row(ndarray::ArrayView1::from(x)).ok()?;
        let mut ys = self.y.to_vec();
        ys.push(y);
        let ys = Array1::from(ys);
        let gp = GaussianProcess::<f64, ConstantMean, Matern52Corr>::params(
            ConstantMean::default(),
            Matern52Corr::default(),
        )
        .nugget(self.nugget)
        .theta_tuning(ThetaTuning::Fixed(self.gp.theta().clone()))
        .fit(&DatasetBase::new(xs.clone(), ys.clone()))
        .ok()?;
        Some(PointModel {
            gp,
            nugget: self.nugget,
            x: xs,
            y: ys,
            noise_deg: self.noise_deg,
        })
    }

    /// Posterior mean and standard deviation of the noise-free angle at each row of `x`.
    fn predict(&self, x: &Array2<f64>) -> (Array1<f64>, Array1<f64>) {
        match self.gp.predict_valvar(x) {
            Ok((m, v)) => (m, v.mapv(|v| v.max(0.0).sqrt())),
            Err(_) => (
                Array1::from_elem(x.nrows(), f64::NAN),
                Array1::from_elem(x.nrows(), f64::NAN),
            ),
        }
    }
}

/// Posterior of every point's angle at a set of candidates.
pub struct Prediction {
    /// `mean[i][j]`: point `i` at candidate `j`, degrees (`None`: the point has no model).
    pub mean: Vec<Option<Array1<f64>>>,
    /// Standard deviations alike.
    pub sd: Vec<Option<Array1<f64>>>,
}

/// The models of all operating points and what scores them.
pub struct Model {
    points: Vec<Option<PointModel>>,
    measured: Vec<f64>,
    weights: Vec<f64>,
    penalty: f64,
    dim: usize,
    /// Evaluations of which some point failed: the search keeps away from them.
    failed: Vec<Vec<f64>>,
    draws: Array2<f64>,
}

/// The unit-cube point of an evaluation (clamped: the simulated values are).
fn clamped(u: &[f64]) -> Vec<f64> {
    u.iter().map(|x| x.clamp(0.0, 1.0)).collect()
}

/// Standard normal draws, seeded (Box–Muller on the xoshiro stream).
fn normals(rows: usize, cols: usize, seed: u64) -> Array2<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut unit = || ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    Array2::from_shape_fn((rows, cols), |_| {
        let (a, b) = (unit(), unit());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    })
}

/// Uniform points of the unit cube, seeded.
pub fn uniform_points(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (0..dim)
                .map(|_| ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64)
                .collect()
        })
        .collect()
}

/// Points scattered about `centre` with standard deviation `sd` per coordinate, clamped.
pub fn cloud(centre: &[f64], sd: f64, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let z = normals(n, centre.len(), seed);
    z.rows()
        .into_iter()
        .map(|r| {
            centre
                .iter()
                .zip(r)
                .map(|(c, z)| (c + sd * z).clamp(0.0, 1.0))
                .collect()
        })
        .collect()
}

fn rows(points: &[Vec<f64>], dim: usize) -> Array2<f64> {
    Array2::from_shape_fn((points.len(), dim), |(i, k)| points[i][k])
}

/// The complementary error function (Numerical Recipes' Chebyshev fit, relative error below
/// 1.2e-7: far below the noise of any angle).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398
                                    + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// The standard normal distribution function.
pub fn phi_cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// E|X - m| for X ~ N(mu, sd^2).
pub fn expected_abs(mu: f64, sd: f64, m: f64) -> f64 {
    let d = mu - m;
    if sd <= 1e-12 {
        return d.abs();
    }
    let z = d / sd;
    sd * (2.0 / std::f64::consts::PI).sqrt() * (-0.5 * z * z).exp() + d * (1.0 - 2.0 * phi_cdf(-z))
}

/// The least noise of point `i`'s angle: the median over the evaluations of the standard
/// error of its mean over the frames or passes (the recorded one, which allows for correlated
/// frames, else std / sqrt(n); bed-to-bed differences add to it); 0 when none is known.
pub fn noise_floor(evals: &[Evaluation], i: usize) -> f64 {
    let mut se: Vec<f64> = evals
        .iter()
        .filter_map(|e| {
            if let Some(se) = e.stderrs.get(i).copied().flatten() {
                return Some(se);
            }
            let sd = e.stds.get(i).copied().flatten()?;
            let n = *e.samples.get(i)?;
            (n > 1).then(|| sd / (n as f64).sqrt())
        })
        .collect();
    if se.is_empty() {
        return 0.0;
    }
    se.sort_by(f64::total_cmp);
    se[se.len() / 2]
}

impl Model {
    /// Fits every point's model to the evaluations of `evals` that simulated it (every phase:
    /// the confirmation's beds are data too), with the score of `cal`.
    pub fn fit(cal: &Calibration, evals: &[Evaluation]) -> Model {
        let dim = cal.parameters.len();
        let points = (0..cal.points.len())
            .map(|i| {
                let (x, y): (Vec<Vec<f64>>, Vec<f64>) = evals
                    .iter()
                    .filter_map(|e| Some((clamped(&e.unit), e.angles.get(i).copied().flatten()?)))
                    .unzip();
                PointModel::fit(rows(&x, dim), Array1::from(y), noise_floor(evals, i))
            })
            .collect();
        let weights = cal
            .points
            .iter()
            .map(|p| {
                if cal.solver.weight_by_std {
                    1.0 / p.measured_std_deg.unwrap_or(1.0).max(0.1)
                } else {
                    1.0
                }
            })
            .collect();
        Model {
            points,
            measured: cal.points.iter().map(|p| p.measured_mean_deg).collect(),
            weights,
            penalty: cal.solver.penalty_deg,
            dim,
            failed: evals
                .iter()
                .filter(|e| !e.errors.is_empty())
                .map(|e| clamped(&e.unit))
                .collect(),
            draws: normals(DRAWS, cal.points.len(), cal.solver.seed ^ 0xB4E5),
        }
    }

    /// Dimension of the unit cube.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Each point's noise (one evaluation's standard deviation about its model), degrees
    /// (`None`: no model).
    pub fn noise_deg(&self) -> Vec<Option<f64>> {
        self.points
            .iter()
            .map(|p| p.as_ref().map(|p| p.noise_deg))
            .collect()
    }

    /// Posterior of every point's angle at `candidates`.
    pub fn predict(&self, candidates: &[Vec<f64>]) -> Prediction {
        let x = rows(candidates, self.dim);
        let (mean, sd) = self
            .points
            .iter()
            .map(|p| match p {
                Some(p) => {
                    let (m, s) = p.predict(&x);
                    (Some(m), Some(s))
                }
                None => (None, None),
            })
            .unzip();
        Prediction { mean, sd }
    }

    /// The posterior expected score (weighted mean absolute error of the noise-free angles) at
    /// every candidate of `p`, degrees.
    pub fn expected_score(&self, p: &Prediction, n: usize) -> Vec<f64> {
        let total: f64 = self.weights.iter().sum();
        (0..n)
            .map(|j| {
                let mut s = 0.0;
                for (i, w) in self.weights.iter().enumerate() {
                    s += w * match (&p.mean[i], &p.sd[i]) {
                        (Some(m), Some(sd)) if m[j].is_finite() => {
                            expected_abs(m[j], sd[j], self.measured[i])
                        }
                        _ => self.penalty,
                    };
                }
                s / total
            })
            .collect()
    }

    /// The misfit of every candidate of `p` to the measured angles: the chi-squared sum over
    /// points of r^2 / v, with r the measured angle minus the posterior mean and v the
    /// posterior variance of the noise-free angle plus the point's noise (the measured angle is
    /// one filling's draw, as noisy as one evaluation). Where the model is unsure v is large:
    /// unexplored parameters are not ruled out. A point without a model adds the penalty
    /// squared over unit variance.
    pub fn misfit(&self, p: &Prediction, n: usize) -> Vec<f64> {
        (0..n)
            .map(|j| {
                let mut d = 0.0;
                for i in 0..self.measured.len() {
                    d += match (&p.mean[i], &p.sd[i], &self.points[i]) {
                        (Some(m), Some(sd), Some(pm)) if m[j].is_finite() => {
                            let v = (sd[j] * sd[j] + pm.noise_deg * pm.noise_deg).max(1e-6);
                            let r = self.measured[i] - m[j];
                            r * r / v
                        }
                        _ => self.penalty * self.penalty,
                    };
                }
                d
            })
            .collect()
    }

    /// The expected improvement of the noise-free score over `target` at every candidate:
    /// E[max(0, target - S)], with S drawn from the points' posteriors (common draws, so the
    /// value is a smooth, deterministic function of the candidate).
    pub fn expected_improvement(&self, p: &Prediction, n: usize, target: f64) -> Vec<f64> {
        let total: f64 = self.weights.iter().sum();
        (0..n)
            .map(|j| {
                let mut gain = 0.0;
                for z in self.draws.rows() {
                    let mut s = 0.0;
                    for (i, w) in self.weights.iter().enumerate() {
                        s += w * match (&p.mean[i], &p.sd[i]) {
                            (Some(m), Some(sd)) if m[j].is_finite() => {
                                (m[j] + sd[j] * z[i] - self.measured[i]).abs()
                            }
                            _ => self.penalty,
                        };
                    }
                    gain += (target - s / total).max(0.0);
                }
                gain / DRAWS as f64
            })
            .collect()
    }

    /// The model with the pseudo-observations of its own mean at `u` (kriging believer).
    fn believing(&self, u: &[f64]) -> Model {
        let p = self.predict(&[u.to_vec()]);
        let points = self
            .points
            .iter()
            .zip(&p.mean)
            .map(|(pm, m)| match (pm, m) {
                (Some(pm), Some(m)) if m[0].is_finite() => pm.believing(u, m[0]),
                _ => None,
            })
            .collect();
        Model {
            points,
            measured: self.measured.clone(),
            weights: self.weights.clone(),
            penalty: self.penalty,
            dim: self.dim,
            failed: self.failed.clone(),
            draws: self.draws.clone(),
        }
    }
}

/// Whether `u` lies within `tol` of any of `others` in every coordinate.
pub fn near(u: &[f64], others: &[Vec<f64>], tol: f64) -> bool {
    others
        .iter()
        .any(|o| o.iter().zip(u).all(|(a, b)| (a - b).abs() <= tol))
}

/// The next points to evaluate and the gain the model expects of the first.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// Unit-cube points, in the order to evaluate.
    pub points: Vec<Vec<f64>>,
    /// The expected improvement of the first point, degrees.
    pub gain_deg: f64,
    /// The best posterior expected score of the evaluated points (the improvement's target).
    pub target_deg: f64,
}

/// Spacing below which a proposal repeats an evaluated point (the same bed and nearly the same
/// parameters give no new information).
pub const MIN_SPACING: f64 = 0.005;

/// Compass search for the maximum of `f` (evaluated on a batch of points at a time) from `x`
/// of value `fx`, over the points `allowed`: steps halve from 0.05 to below 0.002.
fn compass(
    mut x: Vec<f64>,
    mut fx: f64,
    f: &dyn Fn(&[Vec<f64>]) -> Vec<f64>,
    allowed: &dyn Fn(&[f64]) -> bool,
) -> (f64, Vec<f64>) {
    let dim = x.len();
    let mut step = 0.05;
    while step > 0.002 {
        let trials: Vec<Vec<f64>> = (0..dim)
            .flat_map(|d| {
                [-1.0, 1.0].map(|sgn| {
                    let mut t = x.clone();
                    t[d] = (t[d] + sgn * step).clamp(0.0, 1.0);
                    t
                })
            })
            .filter(|t| allowed(t))
            .collect();
        let v = if trials.is_empty() {
            Vec::new()
        } else {
            f(&trials)
        };
        match v
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
        {
            Some((i, &y)) if y > fx => {
                x = trials[i].clone();
                fx = y;
            }
            _ => step *= 0.5,
        }
    }
    (fx, x)
}

/// The highest of `f` from `cands` (not empty) of values `v`: a compass search over the
/// points `allowed` from each of the 3 best candidates, the best of them (the first candidate
/// on ties).
fn climb(
    cands: Vec<Vec<f64>>,
    v: Vec<f64>,
    f: &dyn Fn(&[Vec<f64>]) -> Vec<f64>,
    allowed: &dyn Fn(&[f64]) -> bool,
) -> (f64, Vec<f64>) {
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| v[b].total_cmp(&v[a]).then(a.cmp(&b)));
    let mut best = (v[order[0]], cands[order[0]].clone());
    for &start in order.iter().take(3) {
        let (fx, x) = compass(cands[start].clone(), v[start], f, allowed);
        if fx > best.0 {
            best = (fx, x);
        }
    }
    best
}

/// `q` points of highest expected improvement (the first on the model, each next on the model
/// believing its own mean at the points already chosen), over a seeded candidate set and a
/// compass search from its best candidates. `evaluated` are the search's points so far.
pub fn propose(model: &Model, evaluated: &[Vec<f64>], q: usize, seed: u64) -> Proposal {
    let dim = model.dim;
    let at: Vec<Vec<f64>> = evaluated.iter().map(|u| clamped(u)).collect();
    let p = model.predict(&at);
    let s = model.expected_score(&p, at.len());
    let (ib, target) = s
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, s)| (i, *s))
        .unwrap_or((0, f64::INFINITY));
    let mut avoid: Vec<Vec<f64>> = at.clone();
    avoid.extend(model.failed.iter().cloned());
    let mut chosen: Vec<Vec<f64>> = Vec::new();
    let mut gain_first = 0.0;
    let mut m = None::<Model>;
    for k in 0..q.max(1) {
        let cur = m.as_ref().unwrap_or(model);
        let mut cands = uniform_points(1024, dim, seed ^ (k as u64).wrapping_mul(0x9E37));
        if let Some(b) = at.get(ib) {
            cands.extend(cloud(b, 0.05, 256, seed ^ 0xC1 ^ k as u64));
            cands.extend(cloud(b, 0.15, 256, seed ^ 0xC2 ^ k as u64));
        }
        cands.retain(|c| !near(c, &avoid, MIN_SPACING) && !near(c, &chosen, MIN_SPACING));
        if cands.is_empty() {
            break;
        }
        let ei_of = |c: &[Vec<f64>]| {
            let p = cur.predict(c);
            cur.expected_improvement(&p, c.len(), target)
        };
        let allowed = |t: &[f64]| !near(t, &avoid, MIN_SPACING) && !near(t, &chosen, MIN_SPACING);
        let ei = ei_of(&cands);
        let best = climb(cands, ei, &ei_of, &allowed);
        if k == 0 {
            gain_first = best.0;
        }
        m = Some(cur.believing(&best.1));
        chosen.push(best.1);
    }
    Proposal {
        points: chosen,
        gain_deg: gain_first,
        target_deg: target,
    }
}

/// The point of least posterior expected score ([`Model::expected_score`]: the weighted MAE of
/// the noise-free angles, in which the model's doubt costs up to 0.8 of its standard deviation)
/// over a seeded candidate set, clouds about the evaluated point of least misfit, and a compass
/// search from the 3 best: the parameters the model expects to fit best, evaluated or not
/// (`evaluated`: the search's points). `None` when no point has a model.
pub fn recommend(model: &Model, evaluated: &[Vec<f64>], seed: u64) -> Option<Vec<f64>> {
    if model.points.iter().all(Option::is_none) {
        return None;
    }
    let at: Vec<Vec<f64>> = evaluated.iter().map(|u| clamped(u)).collect();
    let mut cands = uniform_points(1024, model.dim, seed ^ 0x5EC0);
    let p = model.predict(&at);
    let fit = model.misfit(&p, at.len());
    if let Some((ib, _)) = fit.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)) {
        cands.extend(cloud(&at[ib], 0.05, 256, seed ^ 0x5EC1));
        cands.extend(cloud(&at[ib], 0.15, 256, seed ^ 0x5EC2));
    }
    cands.extend(at.iter().cloned());
    let neg = |c: &[Vec<f64>]| -> Vec<f64> {
        let p = model.predict(c);
        model
            .expected_score(&p, c.len())
            .into_iter()
            .map(|v| -v)
            .collect()
    };
    let v = neg(&cands);
    let (finite, v): (Vec<Vec<f64>>, Vec<f64>) = cands
        .into_iter()
        .zip(v)
        .filter(|(_, v)| v.is_finite())
        .unzip();
    (!finite.is_empty()).then(|| climb(finite, v, &neg, &|_| true).1)
}

/// The index in `evals` of the evaluation of least misfit ([`Model::misfit`]): the search's
/// answer under noise (not the lowest draw of it).
pub fn best_predicted(model: &Model, evals: &[&Evaluation]) -> Option<usize> {
    let at: Vec<Vec<f64>> = evals.iter().map(|e| clamped(&e.unit)).collect();
    let p = model.predict(&at);
    let s = model.misfit(&p, at.len());
    s.iter()
        .enumerate()
        .filter(|(i, v)| v.is_finite() && evals[*i].errors.is_empty())
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expected_absolute_error_matches_its_limits_and_a_quadrature() {
        assert!((expected_abs(3.0, 0.0, 1.0) - 2.0).abs() < 1e-12);
        // Centred: sd sqrt(2/pi).
        let c = expected_abs(1.0, 2.0, 1.0);
        assert!(
            (c - 2.0 * (2.0 / std::f64::consts::PI).sqrt()).abs() < 1e-9,
            "{c}"
        );
        // Far from the target the error is the distance.
        assert!((expected_abs(10.0, 0.5, 0.0) - 10.0).abs() < 1e-9);
        // A midpoint quadrature of the density.
        let (mu, sd, m) = (0.7, 1.3, 0.2);
        let n = 200_000;
        let (lo, hi) = (mu - 12.0 * sd, mu + 12.0 * sd);
        let h = (hi - lo) / n as f64;
        let q: f64 = (0..n)
            .map(|k| {
                let x = lo + (k as f64 + 0.5) * h;
                let z = (x - mu) / sd;
                (x - m).abs() * (-0.5 * z * z).exp() / (sd * std::f64::consts::TAU.sqrt()) * h
            })
            .sum();
        assert!((expected_abs(mu, sd, m) - q).abs() < 1e-6, "{q}");
        assert!((phi_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((phi_cdf(1.959964) - 0.975).abs() < 1e-6);
    }

    /// A calibration of `dim` parameters and one point measured at `measured` degrees.
    fn cal(points: usize) -> Calibration {
        let mut text = String::from("material = \"dry\"\n");
        for i in 0..points {
            text += &format!(
                "[[experiment]]\nname = \"p{i}\"\ndrum = {{ configuration = \"0L+0I\", \
                 diameter_m = 0.2, length_m = 0.05 }}\nfill = 0.15\nrpm = {}\nmeasured = \
                 {{ mean_deg = 30.0 }}\n",
                5 + 5 * i
            );
        }
        text += "[parameters]\nsliding_friction_pp = { min = 0.1, max = 0.8 }\n\
                 rolling_friction_pp = { min = 1e-6, max = 1e-4 }\n";
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(std::path::Path::new("t.toml")).unwrap()
    }

    fn eval(u: &[f64], angles: Vec<Option<f64>>) -> Evaluation {
        Evaluation {
            index: 0,
            phase: super::super::objective::Phase::Design,
            unit: u.to_vec(),
            parameters: Default::default(),
            stderrs: Vec::new(),
            stds: vec![None; angles.len()],
            samples: vec![1; angles.len()],
            angles,
            score_deg: 0.0,
            mae_deg: None,
            reused: false,
            wall_s: 0.0,
            errors: vec![],
            bed_seed: None,
        }
    }

    /// Angle 20 + 20 u0 + 5 u1 plus seeded noise of `sd` degrees.
    fn noisy(points: &[Vec<f64>], sd: f64) -> Vec<Evaluation> {
        let z = normals(points.len(), 1, 7);
        points
            .iter()
            .enumerate()
            .map(|(k, u)| {
                eval(
                    u,
                    vec![Some(20.0 + 20.0 * u[0] + 5.0 * u[1] + sd * z[[k, 0]])],
                )
            })
            .collect()
    }

    #[test]
    fn the_noise_term_is_estimated_from_the_data() {
        let c = cal(1);
        let x = uniform_points(40, 2, 3);
        for sd in [0.0, 1.0] {
            let m = Model::fit(&c, &noisy(&x, sd));
            let n = m.noise_deg()[0].unwrap();
            if sd == 0.0 {
                assert!(n < 0.1, "a smooth response reads as noise-free: {n}");
            } else {
                assert!((0.6..1.5).contains(&n), "noise 1 deg read as {n}");
            }
        }
    }

    #[test]
    fn the_proposal_heads_for_the_measured_angle_and_is_deterministic() {
        let c = cal(1);
        // 30 deg is met on the line 20 u0 + 5 u1 = 10, e.g. u0 = 0.5 - u1/4.
        let x = uniform_points(12, 2, 5);
        let evals = noisy(&x, 0.3);
        let m = Model::fit(&c, &evals);
        let a = propose(&m, &x, 3, 11);
        let b = propose(&Model::fit(&c, &evals), &x, 3, 11);
        assert_eq!(a, b);
        assert_eq!(a.points.len(), 3);
        let first = &a.points[0];
        let angle = 20.0 + 20.0 * first[0] + 5.0 * first[1];
        assert!((angle - 30.0).abs() < 2.0, "{first:?} gives {angle}");
        // The batch spreads: no two proposals coincide.
        assert!(!near(&a.points[1], &a.points[..1], MIN_SPACING));
        assert!(a.gain_deg >= 0.0 && a.target_deg.is_finite());
    }

    #[test]
    fn the_recommendation_finds_the_fit_between_the_evaluated_points() {
        // Two points, both measured at 30 deg: 20 + 20 u0 + 5 u1 and 20 + 5 u0 + 20 u1 meet it
        // only at (0.4, 0.4).
        let c = cal(2);
        let x = uniform_points(12, 2, 5);
        let z = normals(x.len(), 2, 7);
        let evals: Vec<Evaluation> = x
            .iter()
            .enumerate()
            .map(|(k, u)| {
                let a = 20.0 + 20.0 * u[0] + 5.0 * u[1] + 0.3 * z[[k, 0]];
                let b = 20.0 + 5.0 * u[0] + 20.0 * u[1] + 0.3 * z[[k, 1]];
                eval(u, vec![Some(a), Some(b)])
            })
            .collect();
        let m = Model::fit(&c, &evals);
        let r = recommend(&m, &x, 3).expect("a model");
        assert_eq!(Some(&r), recommend(&Model::fit(&c, &evals), &x, 3).as_ref());
        let off = |u: &[f64]| (u[0] - 0.4).abs().max((u[1] - 0.4).abs());
        assert!(off(&r) < 0.05, "{r:?}");
        // Closer than any evaluated point, the answer among them included.
        let nearest = x.iter().map(|u| off(u)).fold(f64::INFINITY, f64::min);
        assert!(off(&r) < nearest, "{r:?} against {nearest}");
    }
}
