//! `flights.csv`: one line per episode of a flight, its safe flight and what ended it.

use std::path::Path;

use crate::durable;
use anyhow::{bail, Context, Result};
use serde::Deserialize;

const FILE: &str = "flights.csv";
const HEADER: [&str; 3] = ["episode", "safe_flight_m", "ended_by"];

/// One line of `flights.csv`: an episode's safe flight and whether a crash ended it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightLine {
    pub safe_flight_m: f32,
    pub crashed: bool,
}

/// The columns read back (`episode` is only the line's number).
#[derive(Deserialize)]
struct Row {
    safe_flight_m: f32,
    ended_by: String,
}

/// The episodes of `dir/flights.csv`, as `navrl fly` writes them.
pub fn read_flights(dir: &Path) -> Result<Vec<FlightLine>> {
    let p = dir.join(FILE);
    let bytes = std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))?;
    parse_flights(&bytes, &p)
}

/// The episodes of a `flights.csv`'s bytes (`p` names it in errors).
pub fn parse_flights(bytes: &[u8], p: &Path) -> Result<Vec<FlightLine>> {
    let mut r = csv::Reader::from_reader(bytes);
    let header = r
        .headers()
        .with_context(|| format!("cannot read {}", p.display()))?;
    if header != HEADER.as_slice() {
        bail!("{}: the header is not {}", p.display(), HEADER.join(","));
    }
    r.deserialize::<Row>()
        .enumerate()
        .map(|(k, row)| {
            let row = row
                .with_context(|| format!("{}:{}: not {}", p.display(), k + 2, HEADER.join(",")))?;
            Ok(FlightLine {
                safe_flight_m: row.safe_flight_m,
                crashed: row.ended_by == "crash",
            })
        })
        .collect()
}

/// Writes every crashed episode's safe flight, then the one the landing cut short.
pub fn write_flights(out: &Path, crashed_m: &[f32], open_m: f32) -> Result<()> {
    let p = out.join(FILE);
    let text = || -> Result<Vec<u8>> {
        let mut w = csv::Writer::from_writer(vec![]);
        w.write_record(HEADER)?;
        for (i, d) in crashed_m.iter().enumerate() {
            w.write_record([(i + 1).to_string(), format!("{d:.2}"), "crash".into()])?;
        }
        let last = crashed_m.len() + 1;
        w.write_record([last.to_string(), format!("{open_m:.2}"), "landing".into()])?;
        Ok(w.into_inner()?)
    };
    let bytes = text().with_context(|| format!("cannot write {}", p.display()))?;
    durable::write_file(&p, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flights_read_back_as_written_and_a_bad_line_names_its_place() {
        let tmp = tempfile::tempdir().unwrap();
        write_flights(tmp.path(), &[1.5, 2.25], 0.5).unwrap();
        let text = std::fs::read_to_string(tmp.path().join(FILE)).unwrap();
        assert_eq!(
            text,
            "episode,safe_flight_m,ended_by\n1,1.50,crash\n2,2.25,crash\n3,0.50,landing\n"
        );
        let lines = read_flights(tmp.path()).unwrap();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[1],
            FlightLine {
                safe_flight_m: 2.25,
                crashed: true
            }
        );
        assert!(!lines[2].crashed);
        std::fs::write(
            tmp.path().join(FILE),
            "episode,safe_flight_m,ended_by\n1,far,crash\n",
        )
        .unwrap();
        let e = read_flights(tmp.path()).unwrap_err();
        assert!(format!("{e:#}").contains("flights.csv:2"), "{e:#}");
    }
}
