//! Intervals for the claims the tables make: a mean with its 95 % Student-t interval, and a
//! ratio of means (lastK over e2e) with a 95 % bootstrap interval over seeds and the starts
//! flown within each seed.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The paper's claim for last4: at least 97 % of e2e's MSF.
pub const PAPER_RATIO: f64 = 0.97;

/// A point estimate with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
}

/// Two-sided 95 % critical values of Student's t for 1..=30 degrees of freedom.
const T95: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

fn t95(df: usize) -> f64 {
    match df {
        0 => f64::INFINITY,
        1..=30 => T95[df - 1],
        // Beyond the table the normal quantile with the first correction term is within 0.1 %.
        _ => 1.959_964 * (1.0 + 0.6 / df as f64),
    }
}

pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

/// The mean and its 95 % t interval (sample standard deviation); one value gives no interval
/// (infinite bounds), which a table prints as such.
pub fn mean_ci95(xs: &[f64]) -> Interval {
    let m = mean(xs);
    let n = xs.len();
    if n < 2 {
        return Interval {
            value: m,
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
        };
    }
    let var = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
    let half = t95(n - 1) * (var / n as f64).sqrt();
    Interval {
        value: m,
        lo: m - half,
        hi: m + half,
    }
}

/// Paired per-start distances of one seed: the same starts flown by two policies.
pub struct Paired<'a> {
    pub num: &'a [f64],
    pub den: &'a [f64],
}

/// The mean over rows (the matrix's cells) of each row's mean(num) / mean(den), pooled over
/// its seeds, with a 95 % percentile bootstrap interval: each resample draws, in every row,
/// seeds with replacement, then starts with replacement within each drawn seed (the same
/// starts for both policies, which flew the same poses). `seed` fixes the resamples.
pub fn ratio_ci95(rows: &[Vec<Paired>], resamples: usize, seed: u64) -> Interval {
    let pooled = |(n, d): (f64, f64)| n / d.max(1e-12);
    let value = mean(
        &rows
            .iter()
            .map(|seeds| {
                pooled(seeds.iter().fold((0.0, 0.0), |(n, d), s| {
                    (n + s.num.iter().sum::<f64>(), d + s.den.iter().sum::<f64>())
                }))
            })
            .collect::<Vec<_>>(),
    );
    let mut rng = StdRng::seed_from_u64(seed);
    let mut draws: Vec<f64> = (0..resamples.max(1))
        .map(|_| {
            let per_row: Vec<f64> = rows
                .iter()
                .map(|seeds| {
                    let (mut n, mut d) = (0.0, 0.0);
                    for _ in 0..seeds.len() {
                        let s = &seeds[rng.random_range(0..seeds.len())];
                        for _ in 0..s.num.len() {
                            let i = rng.random_range(0..s.num.len());
                            n += s.num[i];
                            d += s.den[i];
                        }
                    }
                    pooled((n, d))
                })
                .collect();
            mean(&per_row)
        })
        .collect();
    draws.sort_by(f64::total_cmp);
    let at = |q: f64| draws[((q * draws.len() as f64) as usize).min(draws.len() - 1)];
    Interval {
        value,
        lo: at(0.025),
        hi: at(0.975),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_interval_matches_a_hand_computed_one() {
        // mean 3, s = sqrt(2.5) = 1.5811, se = 0.70711, t(4) = 2.776: 3 -+ 1.96294.
        let i = mean_ci95(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!((i.value - 3.0).abs() < 1e-12);
        assert!(
            (i.lo - 1.037_06).abs() < 1e-4 && (i.hi - 4.962_94).abs() < 1e-4,
            "{i:?}"
        );
        // Two values 10 and 14: mean 12, s = 2.8284, se = 2, t(1) = 12.706.
        let j = mean_ci95(&[10.0, 14.0]);
        assert!(
            (j.lo - (12.0 - 25.412)).abs() < 1e-9 && (j.hi - 37.412).abs() < 1e-9,
            "{j:?}"
        );
        assert!(mean_ci95(&[7.0]).lo.is_infinite());
        assert!((t95(1000) - 1.9612).abs() < 2e-3);
    }

    #[test]
    fn ratio_interval_is_the_pooled_ratio_and_shrinks_with_data() {
        // Policy A flies exactly 0.9x of B from every start: every resample gives 0.9.
        let b1 = [10.0, 20.0, 5.0];
        let a1: Vec<f64> = b1.iter().map(|x| x * 0.9).collect();
        let r = ratio_ci95(&[vec![Paired { num: &a1, den: &b1 }]], 500, 1);
        assert!(
            (r.value - 0.9).abs() < 1e-12 && (r.lo - 0.9).abs() < 1e-9 && (r.hi - 0.9).abs() < 1e-9
        );
        // Pooled over seeds: (9 + 3) / (10 + 2) = 1, not the mean of the ratios (0.95).
        let (n1, d1, n2, d2) = ([9.0], [10.0], [3.0], [2.0]);
        let two_seeds = vec![Paired { num: &n1, den: &d1 }, Paired { num: &n2, den: &d2 }];
        let pooled = ratio_ci95(&[two_seeds], 200, 2);
        assert!((pooled.value - 1.0).abs() < 1e-12);
        // Over rows: the mean of each row's ratio, here (0.9 + 1.5) / 2.
        let (n3, d3) = ([3.0], [2.0]);
        let rows = [
            vec![Paired { num: &n1, den: &d1 }],
            vec![Paired { num: &n3, den: &d3 }],
        ];
        let over_rows = ratio_ci95(&rows, 200, 2);
        assert!((over_rows.value - 1.2).abs() < 1e-12 && over_rows.lo == over_rows.hi);
        // Noisy pairs: the interval holds the estimate, is not degenerate, and narrows with
        // four times the starts.
        let mut rng = StdRng::seed_from_u64(3);
        let mut noisy = |n: usize| -> (Vec<f64>, Vec<f64>) {
            let den: Vec<f64> = (0..n).map(|_| rng.random_range(1.0..30.0)).collect();
            let num = den.iter().map(|d| d * rng.random_range(0.5..1.3)).collect();
            (num, den)
        };
        let (n10, d10) = noisy(10);
        let (n40, d40) = noisy(40);
        let small = ratio_ci95(
            &[vec![Paired {
                num: &n10,
                den: &d10,
            }]],
            2000,
            4,
        );
        let big = ratio_ci95(
            &[vec![Paired {
                num: &n40,
                den: &d40,
            }]],
            2000,
            4,
        );
        assert!(
            small.contains(small.value) && small.hi - small.lo > 0.02,
            "{small:?}"
        );
        assert!(big.hi - big.lo < small.hi - small.lo, "{small:?} {big:?}");
        // A seed fixes the resamples.
        assert_eq!(
            ratio_ci95(
                &[vec![Paired {
                    num: &n10,
                    den: &d10
                }]],
                2000,
                4
            ),
            small
        );
    }
}
