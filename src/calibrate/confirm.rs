//! The confirmation after the search: the objective is noisy (a chaotic drum answers nearly the
//! same coefficients with angles a degree apart), so the search's best is partly the luckiest
//! draw on its one bed. The best few distinct candidates are simulated again on more settled
//! beds (other fill seeds); each candidate's angles are averaged over all its beds, and the
//! candidate whose averaged angles score best is reported. The averaged MAE is the estimate of
//! the error a user gets at those coefficients, not the lowest draw.

use std::collections::BTreeMap;

use serde::Serialize;

use super::objective::{Evaluation, score};
use crate::config::calibration::Calibration;

/// One candidate: its search evaluation combined with its evaluations on the other beds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Candidate {
    /// Index of its search evaluation.
    pub evaluation: usize,
    /// Parameter values.
    pub parameters: BTreeMap<String, f64>,
    /// MAE on each bed, the search's first (`None`: no point could be measured on it).
    pub mae_deg_by_bed: Vec<Option<f64>>,
    /// Per operating point, the simulated angle averaged over the beds (`None`: it failed on
    /// some bed).
    pub angles_deg: Vec<Option<f64>>,
    /// Per operating point, the sample standard deviation of the angle over the beds.
    pub bed_std_deg: Vec<Option<f64>>,
    /// Score of the averaged angles (with penalties), degrees: what the choice minimises.
    pub score_deg: f64,
    /// Plain MAE of the averaged angles, degrees.
    pub mae_deg: Option<f64>,
}

/// The confirmation of a calibration.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Confirmation {
    /// Fill seeds of the bed sets, the search's first.
    pub seeds: Vec<u64>,
    /// The candidates in the order of their search scores.
    pub candidates: Vec<Candidate>,
    /// Index into `candidates` of the one reported.
    pub chosen: usize,
}

/// The `n` best evaluations of the search (design and solver), best first; evaluations with
/// the same parameter values count once.
pub fn candidates(evals: &[Evaluation], n: usize) -> Vec<Evaluation> {
    let mut search: Vec<&Evaluation> = evals.iter().filter(|e| e.phase.in_search()).collect();
    search.sort_by(|a, b| {
        a.score_deg
            .total_cmp(&b.score_deg)
            .then(a.index.cmp(&b.index))
    });
    let mut out: Vec<Evaluation> = Vec::new();
    for e in search {
        if out.len() == n {
            break;
        }
        if !out.iter().any(|o| o.parameters == e.parameters) {
            out.push(e.clone());
        }
    }
    out
}

/// Combines the search evaluation of a candidate with its evaluations on the other beds.
pub fn combine(cal: &Calibration, search: &Evaluation, others: &[Evaluation]) -> Candidate {
    let all: Vec<&Evaluation> = std::iter::once(search).chain(others).collect();
    let mut angles = Vec::new();
    let mut stds = Vec::new();
    for i in 0..cal.points.len() {
        let a: Option<Vec<f64>> = all.iter().map(|e| e.angles[i]).collect();
        match a {
            Some(a) => {
                let n = a.len() as f64;
                let mean = a.iter().sum::<f64>() / n;
                angles.push(Some(mean));
                stds.push((a.len() > 1).then(|| {
                    (a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
                }));
            }
            None => {
                angles.push(None);
                stds.push(None);
            }
        }
    }
    let (score_deg, mae_deg) = score(cal, &angles);
    Candidate {
        evaluation: search.index,
        parameters: search.parameters.clone(),
        mae_deg_by_bed: all.iter().map(|e| e.mae_deg).collect(),
        angles_deg: angles,
        bed_std_deg: stds,
        score_deg,
        mae_deg,
    }
}

/// The confirmation of `candidates` (search order): the lowest averaged score wins, the better
/// search score on a tie.
pub fn choose(seeds: Vec<u64>, candidates: Vec<Candidate>) -> Confirmation {
    let chosen = candidates
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.score_deg.total_cmp(&b.1.score_deg).then(a.0.cmp(&b.0)))
        .map_or(0, |(i, _)| i);
    Confirmation {
        seeds,
        candidates,
        chosen,
    }
}

impl Confirmation {
    /// The chosen candidate.
    pub fn chosen(&self) -> &Candidate {
        &self.candidates[self.chosen]
    }

    /// The evaluation the tables and plots report: the chosen candidate's search evaluation
    /// with its angles averaged over the beds, their standard deviation over the beds, and the
    /// averaged score and MAE.
    pub fn reported(&self, search: &Evaluation) -> Evaluation {
        let c = self.chosen();
        debug_assert_eq!(search.index, c.evaluation);
        // The beds are independent: the averaged angle's standard error is the spread over
        // the beds over the square root of their number.
        let beds = (c.mae_deg_by_bed.len() as f64).sqrt();
        Evaluation {
            angles: c.angles_deg.clone(),
            stds: c.bed_std_deg.clone(),
            stderrs: c.bed_std_deg.iter().map(|s| s.map(|s| s / beds)).collect(),
            score_deg: c.score_deg,
            mae_deg: c.mae_deg,
            ..search.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::objective::Phase;
    use crate::config::calibration::CalibrationFile;

    fn cal() -> Calibration {
        let text = "material = \"dry\"\n\
            [[experiment]]\nname = \"a\"\ndrum = { configuration = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }\n\
            fill = 0.15\nrpm = 5\nmeasured = { mean_deg = 30.0 }\n\
            [[experiment]]\nname = \"b\"\ndrum = { configuration = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }\n\
            fill = 0.15\nrpm = 15\nmeasured = { mean_deg = 40.0 }\n\
            [parameters]\nsliding_friction_pp = { min = 0.1, max = 0.8 }\n";
        let f: CalibrationFile = crate::config::parse_toml(text, "<test>").unwrap();
        f.resolve(std::path::Path::new("calibration/test.toml"))
            .unwrap()
    }

    fn eval(index: usize, phase: Phase, mu: f64, angles: [Option<f64>; 2]) -> Evaluation {
        let cal = cal();
        let (score_deg, mae_deg) = score(&cal, &angles);
        Evaluation {
            index,
            phase,
            unit: vec![mu],
            parameters: [("sliding_friction_pp".to_string(), mu)].into(),
            angles: angles.to_vec(),
            stds: vec![Some(1.0); 2],
            stderrs: vec![],
            samples: vec![10; 2],
            score_deg,
            mae_deg,
            reused: false,
            wall_s: 1.0,
            errors: Vec::new(),
            bed_seed: None,
        }
    }

    #[test]
    fn candidates_are_the_best_distinct_search_points() {
        let evals = vec![
            eval(1, Phase::Design, 0.2, [Some(25.0), Some(35.0)]), // 5.0
            eval(2, Phase::Solver, 0.4, [Some(30.5), Some(40.5)]), // 0.5
            eval(3, Phase::Solver, 0.4, [Some(30.5), Some(40.5)]), // same parameters
            eval(4, Phase::Sensitivity, 0.41, [Some(30.0), Some(40.0)]), // not search
            eval(5, Phase::Solver, 0.5, [Some(31.0), Some(41.0)]), // 1.0
            eval(6, Phase::Confirm, 0.6, [Some(30.0), Some(40.0)]), // not search
        ];
        let c = candidates(&evals, 2);
        assert_eq!(c.iter().map(|e| e.index).collect::<Vec<_>>(), [2, 5]);
        assert_eq!(candidates(&evals, 9).len(), 3);
    }

    #[test]
    fn the_candidate_best_on_average_wins_over_the_luckiest_draw() {
        let cal = cal();
        // Candidate A scored 0.2 on the search bed but 2.2 and 1.8 elsewhere: lucky.
        let a = eval(7, Phase::Solver, 0.40, [Some(30.2), Some(40.2)]);
        let a_more = [
            eval(20, Phase::Confirm, 0.40, [Some(32.2), Some(42.2)]),
            eval(21, Phase::Confirm, 0.40, [Some(28.2), Some(38.2)]),
        ];
        // Candidate B scored 0.6 but is steady.
        let b = eval(9, Phase::Solver, 0.45, [Some(30.6), Some(39.4)]);
        let b_more = [
            eval(22, Phase::Confirm, 0.45, [Some(29.7), Some(40.5)]),
            eval(23, Phase::Confirm, 0.45, [Some(30.3), Some(40.4)]),
        ];
        let ca = combine(&cal, &a, &a_more);
        let cb = combine(&cal, &b, &b_more);
        // A's angles average to 30.2 / 40.2: its error is 0.2 with a spread of 2 over the beds.
        assert!((ca.angles_deg[0].unwrap() - 30.2).abs() < 1e-12);
        assert!((ca.bed_std_deg[0].unwrap() - 2.0).abs() < 1e-12);
        assert!((ca.mae_deg.unwrap() - 0.2).abs() < 1e-12);
        let by_bed: Vec<f64> = ca.mae_deg_by_bed.iter().map(|m| m.unwrap()).collect();
        assert!((by_bed[0] - 0.2).abs() < 1e-12 && (by_bed[1] - 2.2).abs() < 1e-12);
        // B averages to 30.2 / 40.1: closer than A on average.
        assert!((cb.mae_deg.unwrap() - 0.15).abs() < 1e-12, "{cb:?}");
        let conf = choose(vec![1, 2, 3], vec![ca, cb]);
        assert_eq!(conf.chosen, 1);
        let r = conf.reported(&b);
        assert_eq!(r.index, 9);
        assert_eq!(r.parameters, b.parameters);
        assert_eq!(r.angles, conf.chosen().angles_deg);
        assert!((r.mae_deg.unwrap() - 0.15).abs() < 1e-12);
    }

    #[test]
    fn a_failure_on_any_bed_is_penalized_in_the_average() {
        let cal = cal();
        let a = eval(1, Phase::Solver, 0.4, [Some(30.0), Some(40.0)]);
        let a_more = [eval(2, Phase::Confirm, 0.4, [None, Some(40.0)])];
        let c = combine(&cal, &a, &a_more);
        assert_eq!(c.angles_deg[0], None);
        assert_eq!(c.score_deg, 0.5 * cal.solver.penalty_deg);
        let b = eval(3, Phase::Solver, 0.5, [Some(33.0), Some(43.0)]);
        let cb = combine(
            &cal,
            &b,
            &[eval(4, Phase::Confirm, 0.5, [Some(33.0), Some(43.0)])],
        );
        assert_eq!(choose(vec![1, 2], vec![c, cb]).chosen, 1);
    }
}
