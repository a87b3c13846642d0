//! Every parser of input from outside navrl, as a function of bytes, for the fuzzers: the
//! coverage-guided targets in `fuzz/` (cargo fuzz), the mutation runner `examples/fuzz.rs`
//! and the short budget `tests/fuzz.rs` runs in `cargo test`. A target may return an error
//! (that is a parser doing its job); it must not panic, hang or allocate without bound. Each
//! has seeds: valid inputs the mutations start from.

// `CountingAlloc` implements `GlobalAlloc`, an unsafe trait, to count the fuzz targets' bytes.
#![allow(unsafe_code)]

use std::path::Path;

use anyhow::{ensure, Context, Result};

use crate::config::Config;
use crate::fly::dataset::RecordedFlight;
use crate::model::{self, AlexNetDuel, TrainType};
use crate::pipeline::manifest;
use crate::sim::{mesh, parse_env, TextureSet, World};
use crate::store::{self, EpisodeLine, ProbeMark, StepLine};
use crate::tello::fake::encoded_stream;
use crate::tello::video::{Reassembler, PACKET_BYTES};
use crate::tello::{parse_reply, parse_state, ProtocolError};

/// A parser of outside input and where its seeds come from.
pub struct Target {
    pub name: &'static str,
    /// What it parses, for the runner's table.
    pub what: &'static str,
    pub run: fn(&[u8]) -> Result<()>,
    pub seeds: fn() -> Result<Vec<Vec<u8>>>,
}

pub const TARGETS: &[Target] = &[
    Target {
        name: "sdk_reply",
        what: "Tello SDK replies (UDP 8889)",
        run: sdk_reply,
        seeds: sdk_reply_seeds,
    },
    Target {
        name: "state_line",
        what: "Tello state lines, SDK 1.3 and 2.0 (UDP 8890)",
        run: state_line,
        seeds: state_line_seeds,
    },
    Target {
        name: "video",
        what: "H.264 datagrams through NAL reassembly and the decoder (UDP 11111)",
        run: video,
        seeds: video_seeds,
    },
    Target {
        name: "env_file",
        what: "environment files, parsed and built into a world",
        run: env_file,
        seeds: env_file_seeds,
    },
    Target {
        name: "mesh_gltf",
        what: "glTF 2.0 meshes (.gltf and .glb)",
        run: mesh_gltf,
        seeds: mesh_seeds_gltf,
    },
    Target {
        name: "mesh_obj",
        what: "Wavefront OBJ meshes",
        run: mesh_obj,
        seeds: mesh_seeds_obj,
    },
    Target {
        name: "config",
        what: "config TOML and --set overrides",
        run: config,
        seeds: config_seeds,
    },
    Target {
        name: "checkpoint",
        what: "safetensors checkpoints with a navrl header",
        run: checkpoint,
        seeds: checkpoint_seeds,
    },
    Target {
        name: "dataset",
        what: "flight datasets (dataset.json, steps.jsonl, frames.bin)",
        run: dataset,
        seeds: dataset_seeds,
    },
    Target {
        name: "run_state",
        what: "state.json",
        run: run_state,
        seeds: run_state_seeds,
    },
    Target {
        name: "metrics",
        what: "episodes.jsonl, steps.jsonl, probes.jsonl",
        run: metrics,
        seeds: metrics_seeds,
    },
    Target {
        name: "experiment",
        what: "experiment.toml",
        run: experiment,
        seeds: experiment_seeds,
    },
    Target {
        name: "flights_csv",
        what: "flights.csv",
        run: flights_csv,
        seeds: flights_csv_seeds,
    },
    Target {
        name: "claim",
        what: "claim file names",
        run: claim,
        seeds: claim_seeds,
    },
];

/// The target called `name`.
pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// Splits `data` at a separator line (`\n--8<--\n`), for the targets that read several files.
fn parts(data: &[u8], n: usize) -> Vec<&[u8]> {
    const SEP: &[u8] = b"\n--8<--\n";
    let mut out = vec![];
    let mut rest = data;
    while out.len() + 1 < n {
        match rest.windows(SEP.len()).position(|w| w == SEP) {
            Some(i) => {
                out.push(&rest[..i]);
                rest = &rest[i + SEP.len()..];
            }
            None => break,
        }
    }
    out.push(rest);
    out.resize(n, &[]);
    out
}

fn joined(parts: &[&[u8]]) -> Vec<u8> {
    parts.join(&b"\n--8<--\n"[..])
}

fn text(data: &[u8]) -> String {
    String::from_utf8_lossy(data).into_owned()
}

/// An `error` reply is a reply (the drone's answer); a reply that is no reply is rejected.
fn sdk_reply(data: &[u8]) -> Result<()> {
    match parse_reply(data) {
        Ok(_) | Err(ProtocolError::Drone(_)) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

fn sdk_reply_seeds() -> Result<Vec<Vec<u8>>> {
    Ok([
        "ok",
        "error",
        "error Motor stop",
        "87\r\n",
        "10cm",
        "0.5m",
        "2~3C",
        "12s",
        "73%",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect())
}

fn state_line(data: &[u8]) -> Result<()> {
    parse_state(data).context("not a state line")?;
    Ok(())
}

fn state_line_seeds() -> Result<Vec<Vec<u8>>> {
    Ok(vec![
        b"pitch:0;roll:0;yaw:-12;vgx:0;vgy:0;vgz:0;templ:60;temph:63;tof:80;h:80;bat:87;baro:12.50;time:20;agx:0.00;agy:0.00;agz:-1000.00;\r\n".to_vec(),
        b"mid:-1;x:0;y:0;z:0;mpry:0,0,0;pitch:1;roll:-2;yaw:90;vgx:5;vgy:0;vgz:-1;templ:70;temph:72;tof:10;h:0;bat:55;baro:-3.21;time:0;agx:-8.00;agy:3.00;agz:-998.00;\r\n".to_vec(),
    ])
}

/// The data cut into datagrams: the first two bytes give their length (1 to 1460), and each
/// group of four is one wake-up of the receiver.
fn video(data: &[u8]) -> Result<()> {
    let (len, body) = match data {
        [a, b, rest @ ..] => (u16::from_le_bytes([*a, *b]) as usize, rest),
        _ => return Ok(()),
    };
    let len = len.clamp(1, PACKET_BYTES);
    let mut r = Reassembler::new()?;
    let packets: Vec<&[u8]> = body.chunks(len).collect();
    let mut pictures = 0;
    for group in packets.chunks(4) {
        r.feed(group.iter().copied(), |f| {
            assert_eq!(f.rgb.len(), f.width as usize * f.height as usize * 3);
            pictures += 1;
        });
    }
    ensure!(pictures > 0, "no picture decoded");
    Ok(())
}

fn video_seeds() -> Result<Vec<Vec<u8>>> {
    let mut seeds = vec![];
    for (w, h, n) in [(32, 24, 3), (64, 48, 2)] {
        let mut s = (PACKET_BYTES as u16).to_le_bytes().to_vec();
        s.extend(encoded_stream(w, h, n)?);
        seeds.push(s);
    }
    Ok(seeds)
}

fn env_file(data: &[u8]) -> Result<()> {
    let spec = parse_env("fuzz.toml", &text(data))?;
    // The textures are the same for every case: built once.
    static TEXTURES: std::sync::OnceLock<TextureSet> = std::sync::OnceLock::new();
    let textures = match TEXTURES.get() {
        Some(t) => t,
        None => TEXTURES.get_or_init(|| TextureSet::builtin().expect("the built-in textures")),
    };
    let w = World::build(&spec, textures);
    let _ = w.wall_count();
    Ok(())
}

fn env_file_seeds() -> Result<Vec<Vec<u8>>> {
    Ok(crate::sim::BUILTIN_ENVS
        .iter()
        .take(3)
        .map(|(_, t)| t.as_bytes().to_vec())
        .collect())
}

/// A mesh file's bytes through the loader; the files it names are looked for in a folder that
/// does not exist, so a case reads nothing from the disk.
fn mesh(kind: mesh::Format, file: &str, data: &[u8]) -> Result<()> {
    let root = Path::new("/nonexistent/navrl-fuzz");
    let parts = mesh::parse(kind, root, &root.join(file), data, true)?;
    let _ = parts.iter().map(|p| p.triangles.len()).sum::<usize>();
    Ok(())
}

fn mesh_gltf(data: &[u8]) -> Result<()> {
    mesh(mesh::Format::Gltf, "fuzz.glb", data)
}

fn mesh_obj(data: &[u8]) -> Result<()> {
    mesh(mesh::Format::Obj, "fuzz.obj", data)
}

/// A room with a pillar, as each format writes it.
fn mesh_parts() -> Vec<Vec<[crate::sim::Vec3; 3]>> {
    use crate::sim::mesh::shapes::{cuboid, cylinder};
    use crate::sim::Vec3;
    let (mut room, mut pillar) = (vec![], vec![]);
    cuboid(&mut room, Vec3::ZERO, Vec3::new(4.0, 4.0, 3.0), true);
    cylinder(&mut pillar, (2.0, 2.0), 0.4, 0.0, 3.0, 8, false);
    vec![room, pillar]
}

fn named(parts: &[Vec<[crate::sim::Vec3; 3]>]) -> Vec<mesh::write::NamedPart<'_>> {
    parts
        .iter()
        .map(|t| mesh::write::NamedPart::new("part", t, [0.5; 3]))
        .collect()
}

fn mesh_seeds_gltf() -> Result<Vec<Vec<u8>>> {
    let parts = mesh_parts();
    let mut named = named(&parts);
    let mut seeds = vec![
        mesh::write::gltf(&named, true),
        mesh::write::gltf(&named, false),
    ];
    // The pillar with a base-colour image (a PNG in the buffer) at texture coordinates, and
    // vertex normals (round, about its axis at (2, 2)).
    let img = image::RgbaImage::from_fn(8, 8, |x, y| {
        image::Rgba([x as u8 * 30, y as u8 * 30, 9, 255])
    });
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)?;
    let png = png.into_inner();
    let uvs: Vec<[f32; 2]> = parts[1].iter().flatten().map(|p| [p.x, p.z]).collect();
    let normals: Vec<crate::sim::Vec3> = parts[1]
        .iter()
        .flatten()
        .map(|p| crate::sim::Vec3::new(p.x - 2.0, p.y - 2.0, 0.0))
        .collect();
    named[1].texture = Some((&png, &uvs));
    named[1].normals = Some(&normals);
    seeds.push(mesh::write::gltf(&named, true));
    Ok(seeds)
}

fn mesh_seeds_obj() -> Result<Vec<Vec<u8>>> {
    let parts = mesh_parts();
    Ok(vec![mesh::write::obj(&named(&parts)).into_bytes()])
}

/// TOML, then `--set` overrides one per line after the separator.
fn config(data: &[u8]) -> Result<()> {
    let p = parts(data, 2);
    let overrides: Vec<String> = text(p[1]).lines().map(str::to_string).collect();
    let cfg = Config::from_toml(&text(p[0]), &overrides)?;
    let _ = cfg.net_spec()?;
    Ok(())
}

fn config_seeds() -> Result<Vec<Vec<u8>>> {
    let tiny = Config::load("tiny", &[])?.to_toml()?;
    Ok(vec![
        joined(&[tiny.as_bytes(), b"meta.steps=10\ncamera.width=40"]),
        joined(&[b"base = \"cpu\"\nseed = 3\n", b"actions.kind=tello"]),
    ])
}

fn tiny() -> Result<(Config, crate::model::NetSpec)> {
    let cfg = Config::load("tiny", &[])?;
    let spec = cfg.net_spec()?;
    Ok((cfg, spec))
}

fn checkpoint(data: &[u8]) -> Result<()> {
    let (cfg, spec) = tiny()?;
    let device = model::device_of(&cfg.model)?;
    let path = Path::new("fuzz.safetensors");
    let _ = model::header_of_bytes(data, path);
    model::load_bytes(data.to_vec(), path, &spec, &device)?;
    Ok(())
}

fn checkpoint_seeds() -> Result<Vec<Vec<u8>>> {
    let (cfg, spec) = tiny()?;
    let device = model::device_of(&cfg.model)?;
    let m = AlexNetDuel::init(&spec, 1, &device);
    Ok(vec![model::to_bytes(
        &m,
        &store::header(&cfg, &spec, TrainType::E2e, 7),
    )?])
}

/// dataset.json, steps.jsonl and frames.bin, in three parts.
fn dataset(data: &[u8]) -> Result<()> {
    let p = parts(data, 3);
    RecordedFlight::parse(Path::new("fuzz"), p[0], p[1], p[2].to_vec())?;
    Ok(())
}

fn dataset_seeds() -> Result<Vec<Vec<u8>>> {
    let info = br#"{"format":1,"width":4,"height":3,"actions":3}"#;
    let steps = b"{\"step\":0,\"action\":1,\"expert\":false,\"reward\":1.0,\"done\":false,\"crash\":null,\"distance_m\":0.5,\"episode_m\":0.5,\"t_s\":0.8,\"state\":{\"h_cm\":80,\"yaw_deg\":3,\"pitch_deg\":0,\"roll_deg\":0,\"tof_cm\":80,\"battery\":80,\"speed_dm_s\":[0,0,0]}}\n{\"step\":1,\"action\":0,\"expert\":true,\"reward\":-1.0,\"done\":true,\"crash\":\"hit\",\"distance_m\":0.0,\"episode_m\":0.5,\"t_s\":1.9,\"state\":null}\n";
    let frames = vec![128u8; 4 * 3 * 3 * 3];
    Ok(vec![joined(&[info, steps, &frames])])
}

fn run_state(data: &[u8]) -> Result<()> {
    store::parse_state(&text(data))?;
    Ok(())
}

fn run_state_seeds() -> Result<Vec<Vec<u8>>> {
    let mut s = store::RunState::start(
        store::PhaseKind::Finetune,
        TrainType::Last(2),
        &["condo".into()],
    );
    s.best = Some(ProbeMark {
        step: 400,
        msf_m: 3.5,
    });
    s.candidates = vec![s.best.unwrap_or(ProbeMark {
        step: 0,
        msf_m: 0.0,
    })];
    Ok(vec![serde_json::to_vec_pretty(&s)?])
}

/// Lines of each kind of metrics file, in three parts.
fn metrics(data: &[u8]) -> Result<()> {
    let p = parts(data, 3);
    let path = Path::new("fuzz.jsonl");
    let episodes = store::parse_lines::<EpisodeLine>(&text(p[0]), path);
    let steps = store::parse_lines::<StepLine>(&text(p[1]), path);
    let probes = store::parse_lines::<ProbeMark>(&text(p[2]), path);
    episodes?;
    steps?;
    probes?;
    Ok(())
}

fn metrics_seeds() -> Result<Vec<Vec<u8>>> {
    Ok(vec![joined(&[
        b"{\"episode\":1,\"step\":30,\"return\":4.5,\"distance_m\":2.0,\"steps\":30,\"env\":\"condo\"}\n",
        b"{\"step\":100,\"loss\":0.25,\"greedy\":0.5,\"steps_per_s\":800.0,\"return_ma\":null}\n",
        b"{\"step\":400,\"msf_m\":3.5}\n",
    ])])
}

fn experiment(data: &[u8]) -> Result<()> {
    manifest::parse(&text(data))?;
    Ok(())
}

fn experiment_seeds() -> Result<Vec<Vec<u8>>> {
    let cfg = Config::load("tiny", &[])?;
    let rows = [("condo".to_string(), crate::env::ActionVariant::Rotated)];
    Ok(vec![manifest::to_text(&cfg, &rows, &[1, 2])?.into_bytes()])
}

fn flights_csv(data: &[u8]) -> Result<()> {
    crate::fly::parse_flights(data, Path::new("fuzz.csv"))?;
    Ok(())
}

fn flights_csv_seeds() -> Result<Vec<Vec<u8>>> {
    Ok(vec![
        b"episode,safe_flight_m,ended_by\n1,2.4,crash\n2,0.8,landing\n".to_vec(),
    ])
}

fn claim(data: &[u8]) -> Result<()> {
    store::parse_generation(&text(data)).context("not a claim's generation")?;
    Ok(())
}

fn claim_seeds() -> Result<Vec<Vec<u8>>> {
    Ok(vec![b"1".to_vec(), b"18446744073709551615".to_vec()])
}

/// Inputs made from seeds by random edits, without coverage feedback: what `cargo test` and
/// `examples/fuzz.rs` run on stable. Seeded, so a failing case can be made again.
pub struct Mutator {
    state: u64,
}

/// Numbers at the edges of what parsers handle, as text and as bytes.
const EDGES: &[&str] = &[
    "0",
    "-1",
    "1e309",
    "NaN",
    "inf",
    "-0",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "99999999999999999999",
    "-2147483648",
    "1e-45",
    "\"\"",
    "[]",
    "{}",
];

impl Mutator {
    pub fn new(seed: u64) -> Mutator {
        Mutator {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
        }
    }

    /// splitmix64: a seeded stream, no dependency.
    fn next(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// One input: a seed with 1 to 8 edits, sometimes spliced with another seed.
    pub fn mutate(&mut self, seeds: &[Vec<u8>]) -> Vec<u8> {
        let mut d = seeds[self.below(seeds.len())].clone();
        for _ in 0..1 + self.below(8) {
            let at = self.below(d.len() + 1);
            match self.below(10) {
                0 if !d.is_empty() => {
                    let i = self.below(d.len());
                    d[i] ^= 1 << self.below(8);
                }
                1 if !d.is_empty() => {
                    let i = self.below(d.len());
                    d[i] = self.next() as u8;
                }
                2 => {
                    let n = 1 + self.below(16);
                    let bytes: Vec<u8> = (0..n).map(|_| self.next() as u8).collect();
                    d.splice(at..at, bytes);
                }
                3 if !d.is_empty() => {
                    let n = 1 + self.below(d.len() - at.min(d.len() - 1));
                    let from = at.min(d.len() - 1);
                    d.drain(from..(from + n).min(d.len()));
                }
                4 if !d.is_empty() => {
                    let from = self.below(d.len());
                    let n = 1 + self.below((d.len() - from).min(64));
                    let copy = d[from..from + n].to_vec();
                    d.splice(at..at, copy);
                }
                5 => {
                    // A number in the text replaced by an edge case.
                    let edge = EDGES[self.below(EDGES.len())].as_bytes();
                    let start = (at..d.len()).find(|&i| d[i].is_ascii_digit()).unwrap_or(at);
                    let end = (start..d.len())
                        .find(|&i| !d[i].is_ascii_digit() && d[i] != b'.')
                        .unwrap_or(d.len());
                    d.splice(start..end, edge.iter().copied());
                }
                6 if d.len() >= 8 => {
                    // A length or offset field replaced by a lying one.
                    let i = self.below(d.len() - 7);
                    let v: u64 = match self.below(4) {
                        0 => u64::MAX,
                        1 => u32::MAX as u64,
                        2 => d.len() as u64 + self.below(64) as u64,
                        _ => 1 << self.below(63),
                    };
                    d[i..i + 8].copy_from_slice(&v.to_le_bytes());
                }
                7 => d.truncate(at),
                8 => {
                    let other = &seeds[self.below(seeds.len())];
                    let from = self.below(other.len() + 1);
                    d.truncate(at);
                    d.extend_from_slice(&other[from..]);
                }
                _ => {
                    let n = self.below(4) + 1;
                    let b = self.next() as u8;
                    d.splice(at..at, std::iter::repeat_n(b, n));
                }
            }
        }
        d
    }
}

/// What a run of one target over mutated inputs found.
#[derive(Debug, Clone, Default)]
pub struct Report {
    pub cases: u64,
    /// Inputs the parser turned down with an error (the rest parsed).
    pub rejected: u64,
    pub seconds: f64,
    /// The slowest case, seconds.
    pub slowest_s: f64,
    /// The most memory one case held at once beyond what was held before it (bytes), where
    /// the caller counts allocations ([`CountingAlloc`]).
    pub peak_bytes: u64,
    /// The first input that panicked, and the panic's message.
    pub panic: Option<(Vec<u8>, String)>,
}

/// Runs `t` on its seeds and then on `cases` mutated inputs (the mutator seeded by `seed`),
/// stopping at the first panic.
pub fn run_budget(t: &Target, cases: u64, seed: u64) -> Result<Report> {
    let seeds = (t.seeds)()?;
    let mut m = Mutator::new(seed);
    let mut r = Report::default();
    let t0 = std::time::Instant::now();
    for k in 0..seeds.len() as u64 + cases {
        let input = match seeds.get(k as usize) {
            Some(s) => s.clone(),
            None => m.mutate(&seeds),
        };
        let before = CountingAlloc::reset_peak();
        let c0 = std::time::Instant::now();
        let out = std::panic::catch_unwind(|| (t.run)(&input));
        r.slowest_s = r.slowest_s.max(c0.elapsed().as_secs_f64());
        r.peak_bytes = r
            .peak_bytes
            .max(CountingAlloc::peak().saturating_sub(before));
        r.cases += 1;
        match out {
            Ok(Ok(())) => {}
            Ok(Err(_)) => r.rejected += 1,
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                r.panic = Some((input, msg));
                break;
            }
        }
    }
    r.seconds = t0.elapsed().as_secs_f64();
    Ok(r)
}

static LIVE: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
static PEAK: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The system allocator, counting the bytes live and their peak, for a fuzz runner to declare
/// as its `#[global_allocator]`: a length that lies shows up as a peak.
pub struct CountingAlloc;

impl CountingAlloc {
    /// Starts a new peak at what is live now; returns that.
    pub fn reset_peak() -> u64 {
        let live = LIVE.load(std::sync::atomic::Ordering::Relaxed);
        PEAK.store(live, std::sync::atomic::Ordering::Relaxed);
        live
    }

    pub fn peak() -> u64 {
        PEAK.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn grew(by: usize) {
        use std::sync::atomic::Ordering::Relaxed;
        let live = LIVE.fetch_add(by as u64, Relaxed) + by as u64;
        PEAK.fetch_max(live, Relaxed);
    }

    fn shrank(by: usize) {
        LIVE.fetch_sub(by as u64, std::sync::atomic::Ordering::Relaxed);
    }
}

// SAFETY: every call goes to the system allocator with the caller's own layout and pointer;
// the counters are only atomics beside it.
unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() {
            Self::grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        Self::shrank(layout.size());
    }

    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        let p = unsafe { std::alloc::System.alloc_zeroed(layout) };
        if !p.is_null() {
            Self::grew(layout.size());
        }
        p
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new: usize) -> *mut u8 {
        let p = unsafe { std::alloc::System.realloc(ptr, layout, new) };
        if !p.is_null() {
            Self::shrank(layout.size());
            Self::grew(new);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_seed_parses_as_valid_input() {
        for t in TARGETS {
            let seeds = (t.seeds)().unwrap();
            assert!(!seeds.is_empty(), "{}", t.name);
            for s in &seeds {
                (t.run)(s).unwrap_or_else(|e| panic!("{}: a seed fails: {e:#}", t.name));
            }
        }
    }

    #[test]
    fn parts_split_at_the_separator_and_pad() {
        let d = joined(&[b"a", b"b\nc"]);
        assert_eq!(parts(&d, 3), vec![&b"a"[..], b"b\nc", b""]);
        assert_eq!(parts(b"x", 2), vec![&b"x"[..], b""]);
    }

    #[test]
    fn the_mutator_is_seeded() {
        let seeds = vec![b"pitch:0;roll:0;".to_vec()];
        let a: Vec<_> = (0..20)
            .map({
                let mut m = Mutator::new(5);
                move |_| m.mutate(&seeds)
            })
            .collect();
        let seeds = vec![b"pitch:0;roll:0;".to_vec()];
        let mut m = Mutator::new(5);
        let b: Vec<_> = (0..20).map(|_| m.mutate(&seeds)).collect();
        assert_eq!(a, b);
        assert!(a.iter().any(|x| x != &seeds[0]));
    }
}
