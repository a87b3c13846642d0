//! Train types: e2e trains everything; lastK trains the last K fc levels of both streams
//! (fc10_a and fc10_v count as one level) and freezes the rest.

use std::fmt;
use std::str::FromStr;

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

/// Number of fully-connected levels per stream: fc6, fc7, fc8, fc9 and the output fc10.
pub const FC_LEVELS: usize = 5;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum TrainType {
    E2e,
    Last(usize),
}

impl TrainType {
    /// Frozen fc levels before the trainable ones (the cut); None for e2e (nothing frozen).
    pub fn frozen_fc_levels(&self) -> Option<usize> {
        match *self {
            TrainType::E2e => None,
            TrainType::Last(k) => Some(FC_LEVELS - k),
        }
    }

    /// The paper's train types, in the order of its tables.
    pub const PAPER: [TrainType; 4] = [
        TrainType::E2e,
        TrainType::Last(4),
        TrainType::Last(3),
        TrainType::Last(2),
    ];
}

impl FromStr for TrainType {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        if s == "e2e" {
            return Ok(TrainType::E2e);
        }
        match s.strip_prefix("last").and_then(|k| k.parse::<usize>().ok()) {
            Some(k) if (1..=FC_LEVELS).contains(&k) => Ok(TrainType::Last(k)),
            _ => bail!("unknown train type {s:?}: use e2e or last1..last{FC_LEVELS}"),
        }
    }
}

impl TryFrom<String> for TrainType {
    type Error = anyhow::Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl From<TrainType> for String {
    fn from(t: TrainType) -> String {
        t.to_string()
    }
}

impl fmt::Display for TrainType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrainType::E2e => write!(f, "e2e"),
            TrainType::Last(k) => write!(f, "last{k}"),
        }
    }
}
