//! Replication statistics: mean, standard deviation and the Student t 95 % confidence
//! half-width of independent replications.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// One KPI over the runs of a scenario. With fewer than two runs there is no spread to
/// estimate: `sd` and `ci95` are absent (`null` in JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub mean: f64,
    pub sd: Option<f64>,
    pub ci95: Option<f64>,
    pub n: usize,
}

/// The two-sided 95 % quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    StudentsT::new(0.0, 1.0, df as f64)
        .expect("df >= 1")
        .inverse_cdf(0.975)
}

/// Summary of `xs` (in a fixed order, so the sums and the result never depend on how the
/// runs were scheduled).
pub fn summary(xs: &[f64]) -> Summary {
    let n = xs.len();
    let mean = xs.iter().sum::<f64>() / n.max(1) as f64;
    if n < 2 {
        return Summary {
            mean,
            sd: None,
            ci95: None,
            n,
        };
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let sd = var.sqrt();
    Summary {
        mean,
        sd: Some(sd),
        ci95: Some(t975(n - 1) * sd / (n as f64).sqrt()),
        n,
    }
}
