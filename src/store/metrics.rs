//! A run's metrics as JSON lines (`episodes.jsonl`, `steps.jsonl`), and the moving averages
//! the phases and reports take over them.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::durable;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeLine {
    pub episode: u64,
    pub step: u64,
    #[serde(rename = "return")]
    pub ret: f32,
    pub distance_m: f32,
    pub steps: u32,
    pub env: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepLine {
    pub step: u64,
    pub loss: Option<f32>,
    /// The auxiliary depth loss, in runs that train one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aux_loss: Option<f32>,
    pub greedy: f32,
    pub steps_per_s: f32,
    pub return_ma: Option<f32>,
}

pub(super) fn read_lines<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    parse_lines(&text, path)
}

/// JSON lines, a last line cut short by a kill left out (see [`crate::durable`]).
pub fn parse_lines<T: for<'de> Deserialize<'de>>(text: &str, path: &Path) -> Result<Vec<T>> {
    durable::complete_lines(text)
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{}:{}: bad metrics line", path.display(), i + 1))
        })
        .collect()
}

/// Mean of the last `n` values.
pub fn moving_average(values: &[f32], n: usize) -> Option<f32> {
    if values.is_empty() || n == 0 {
        return None;
    }
    let tail = &values[values.len().saturating_sub(n)..];
    Some(tail.iter().sum::<f32>() / tail.len() as f32)
}

/// The highest mean of `n` consecutive values (the mean of all of them when there are fewer).
pub fn peak_moving_average(values: &[f32], n: usize) -> Option<f32> {
    if n == 0 || values.len() <= n {
        return moving_average(values, n);
    }
    let mut sum: f64 = values[..n].iter().map(|&v| v as f64).sum();
    let mut best = sum;
    for i in n..values.len() {
        sum += values[i] as f64 - values[i - n] as f64;
        best = best.max(sum);
    }
    Some((best / n as f64) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_moving_average_is_the_best_window() {
        let v = [1.0, 5.0, 5.0, 1.0, 1.0];
        assert_eq!(peak_moving_average(&v, 2), Some(5.0));
        assert_eq!(peak_moving_average(&v, 5), Some(2.6));
        assert_eq!(peak_moving_average(&v, 9), Some(2.6));
        assert_eq!(peak_moving_average(&v, 0), None);
        assert_eq!(peak_moving_average(&[], 3), None);
    }
}
