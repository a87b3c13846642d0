//! Exploration and importance-sampling schedules.

use crate::rl::EpsilonKind;

/// Probability of taking the greedy action at step `t`: `start` before `wait`; then from
/// `start` towards 1 by the original's 1 - exp(-2 (t - wait) / (saturation - wait)), or a
/// linear ramp; capped at `max`. The original has `start` = 0.
pub fn greedy_probability(
    kind: EpsilonKind,
    t: u64,
    (wait, saturation): (u64, u64),
    start: f32,
    max: f32,
) -> f32 {
    if t < wait {
        return start.min(max);
    }
    let span = saturation.saturating_sub(wait).max(1) as f32;
    let x = (t - wait) as f32 / span;
    let p = match kind {
        EpsilonKind::Exponential => 1.0 - (-2.0 * x).exp(),
        EpsilonKind::Linear => x.min(1.0),
    };
    (start + (1.0 - start) * p).min(max)
}

/// PER's beta, annealed linearly from `beta0` to 1 over `steps`.
pub fn per_beta(t: u64, beta0: f32, steps: u64) -> f32 {
    beta0 + (1.0 - beta0) * (t as f32 / steps.max(1) as f32).min(1.0)
}

/// The greedy action: the first of a row's highest Q-values. Beside the schedules, which say
/// how often it is taken.
pub fn argmax(row: &[f32]) -> usize {
    row.iter()
        .enumerate()
        .fold(0, |best, (i, &v)| if v > row[best] { i } else { best })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_follow_their_formulas() {
        use EpsilonKind::*;
        let span = (100, 1000);
        assert_eq!(greedy_probability(Exponential, 10, span, 0.0, 0.95), 0.0);
        let p = greedy_probability(Exponential, 550, span, 0.0, 0.95);
        assert!((p - (1.0 - (-1.0f32).exp())).abs() < 1e-6);
        assert_eq!(
            greedy_probability(Exponential, 100_000, span, 0.0, 0.95),
            0.95
        );
        assert!((greedy_probability(Linear, 550, span, 0.0, 0.95) - 0.5).abs() < 1e-6);
        // A schedule that starts from a trained policy: greedy at `start` from the first step.
        assert_eq!(greedy_probability(Linear, 10, span, 0.6, 0.95), 0.6);
        assert!((greedy_probability(Linear, 550, span, 0.6, 0.95) - 0.8).abs() < 1e-6);
        assert_eq!(greedy_probability(Linear, 10, span, 0.99, 0.95), 0.95);
        assert!((per_beta(50, 0.4, 100) - 0.7).abs() < 1e-6);
        assert_eq!(per_beta(500, 0.4, 100), 1.0);
    }
}
