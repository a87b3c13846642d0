//! Exploration and importance-sampling schedules.

use crate::config::EpsilonKind;

/// Probability of taking the greedy action at step `t`: 0 before `wait`; then the original's
/// 1 - exp(-2 (t - wait) / (saturation - wait)), or a linear ramp; capped at `max`.
pub fn greedy_probability(kind: EpsilonKind, t: u64, wait: u64, saturation: u64, max: f32) -> f32 {
    if t < wait {
        return 0.0;
    }
    let span = saturation.saturating_sub(wait).max(1) as f32;
    let x = (t - wait) as f32 / span;
    let p = match kind {
        EpsilonKind::Exponential => 1.0 - (-2.0 * x).exp(),
        EpsilonKind::Linear => x.min(1.0),
    };
    p.min(max)
}

/// PER's beta, annealed linearly from `beta0` to 1 over `steps`.
pub fn per_beta(t: u64, beta0: f32, steps: u64) -> f32 {
    beta0 + (1.0 - beta0) * (t as f32 / steps.max(1) as f32).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_follow_their_formulas() {
        assert_eq!(
            greedy_probability(EpsilonKind::Exponential, 10, 100, 1000, 0.95),
            0.0
        );
        let p = greedy_probability(EpsilonKind::Exponential, 550, 100, 1000, 0.95);
        assert!((p - (1.0 - (-1.0f32).exp())).abs() < 1e-6);
        assert_eq!(
            greedy_probability(EpsilonKind::Exponential, 100_000, 100, 1000, 0.95),
            0.95
        );
        assert!((greedy_probability(EpsilonKind::Linear, 550, 100, 1000, 0.95) - 0.5).abs() < 1e-6);
        assert!((per_beta(50, 0.4, 100) - 0.7).abs() < 1e-6);
        assert_eq!(per_beta(500, 0.4, 100), 1.0);
    }
}
