//! Agreement metrics of d = model − experiment over aligned means (RIG.md,
//! "Agreement metrics"): RMSE, nRMSE, ME (mean of d) and STD (the
//! population SD of d, so that RMSE² = ME² + STD² holds exactly in exact
//! arithmetic). nRMSE is RMSE over the normaliser, in %; the normaliser is
//! the range (max − min) of the experiment's aligned means.

use serde::Serialize;

/// What the tables say about the metrics.
pub const TEXT: &str = "d = model − experiment on the aligned means; RMSE = √mean(d²); ME = mean(d); STD = population SD of d (divisor n), so RMSE² = ME² + STD²; nRMSE = RMSE / normaliser × 100 %, normaliser = range (max − min) of the experiment's aligned means.";

/// The metrics of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Points compared.
    pub n: usize,
    /// Root mean square of d.
    pub rmse: f64,
    /// RMSE / normaliser (%).
    pub nrmse_pct: f64,
    /// Mean of d.
    pub me: f64,
    /// Population SD of d.
    pub std: f64,
    /// Range of the experimental means.
    pub normaliser: f64,
}

/// The metrics of `model` against `experiment` (same length, paired).
pub fn metrics(experiment: &[f64], model: &[f64]) -> Metrics {
    assert_eq!(experiment.len(), model.len(), "paired values");
    let n = experiment.len();
    let d: Vec<f64> = model.iter().zip(experiment).map(|(m, e)| m - e).collect();
    let nf = n as f64;
    let me = d.iter().sum::<f64>() / nf;
    let rmse = (d.iter().map(|x| x * x).sum::<f64>() / nf).sqrt();
    let std = (d.iter().map(|x| (x - me) * (x - me)).sum::<f64>() / nf).sqrt();
    let lo = experiment.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = experiment.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let normaliser = hi - lo;
    Metrics {
        n,
        rmse,
        nrmse_pct: 100.0 * rmse / normaliser,
        me,
        std,
        normaliser,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_sides_give_zeros_and_an_offset_gives_me_c() {
        let e = [1.0, 4.0, -2.0, 3.5];
        let z = metrics(&e, &e);
        assert_eq!((z.rmse, z.me, z.std, z.nrmse_pct), (0.0, 0.0, 0.0, 0.0));
        let c = -0.75;
        let m: Vec<f64> = e.iter().map(|x| x + c).collect();
        let o = metrics(&e, &m);
        assert!(
            (o.me - c).abs() < 1e-12 && o.std < 1e-12 && (o.rmse - c.abs()).abs() < 1e-12,
            "{o:?}"
        );
        assert_eq!(o.normaliser, 6.0);
    }

    #[test]
    fn rmse_squared_is_me_squared_plus_std_squared() {
        let e = [0.0, 1.0, 2.0, 3.0, 4.0];
        let m = [0.5, 0.7, 2.9, 3.1, 3.0];
        let k = metrics(&e, &m);
        assert!((k.rmse * k.rmse - (k.me * k.me + k.std * k.std)).abs() < 1e-12, "{k:?}");
    }
}
