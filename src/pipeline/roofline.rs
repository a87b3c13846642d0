//! The machine's peak f32 rate for `navrl profile`'s roofline line: cores x clock x FLOP per
//! cycle, each detected or stated, and beside it a core's rate measured on a loop of fused
//! multiply-adds (which sees a boost clock the stated one does not); a measured pass is put
//! beside the larger of the two.

// The FMA loops that measure the peak are called behind `simd::level`'s check.
#![allow(unsafe_code)]

use std::fmt;

use navrl_kernels::simd::{self, Level};

/// A peak rate and where its factors came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    pub cores: usize,
    pub ghz: f64,
    /// f32 FLOP a core retires per cycle at best: FMA lanes x 2 x FMA pipes.
    pub flop_per_cycle: f64,
    /// Whether the clock was read from the machine (else stated by `NAVRL_PEAK_GHZ`, or the
    /// fallback when neither exists).
    pub clock_read: bool,
    /// One core's GFLOP/s on [`measured_core_gflops`]'s loop.
    pub measured: f64,
}

impl Peak {
    /// GFLOP/s of one core from the clock and the FLOP per cycle.
    pub fn per_core_gflops(&self) -> f64 {
        self.ghz * self.flop_per_cycle
    }

    /// The limit a pass is measured against: `cores` cores at the larger of the stated and
    /// the measured rate.
    pub fn gflops(&self, cores: usize) -> f64 {
        cores as f64 * self.per_core_gflops().max(self.measured)
    }
}

impl fmt::Display for Peak {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:.1} GFLOP/s a core = {:.2} GHz{} x {} f32 FLOP/cycle ({:?}); measured on a loop \
             of fused multiply-adds {:.1} GFLOP/s a core; shares below are of the larger, \
             {:.1} GFLOP/s on {} cores",
            self.per_core_gflops(),
            self.ghz,
            if self.clock_read { "" } else { " (stated)" },
            self.flop_per_cycle,
            simd::detected(),
            self.measured,
            self.gflops(self.cores),
            self.cores
        )
    }
}

/// f32 FLOP per cycle of a core at `level`: two FMA pipes of the vector width, except where
/// a vendor's AVX-512 runs on two 256-bit halves (AMD's Zen 4: AVX2's rate; `halves`).
/// `NAVRL_PEAK_FLOP_PER_CYCLE` states it instead.
pub fn flop_per_cycle(level: Level, halves: bool) -> f64 {
    let lanes = match level {
        Level::Scalar => 1.0,
        Level::Avx2 => 8.0,
        Level::Avx512 if halves => 8.0,
        Level::Avx512 => 16.0,
    };
    lanes * 2.0 * 2.0
}

/// Whether the CPU of `cpuinfo` runs AVX-512 on two 256-bit halves: AMD before Zen 5 (family
/// 26), whose desktop and server cores have 512-bit pipes (a Zen 5 EPYC measured over twice
/// the rate that halves would allow at its clock). Zen 5's mobile parts are halved again;
/// `NAVRL_PEAK_FLOP_PER_CYCLE` states theirs.
fn avx512_in_halves(cpuinfo: &str) -> bool {
    let family = cpuinfo_values::<u32>(cpuinfo, "cpu family").next();
    cpuinfo.contains("AuthenticAMD") && family.is_none_or(|f| f < 26)
}

fn env_f64(name: &str) -> Option<f64> {
    std::env::var(name)
        .ok()?
        .parse::<f64>()
        .ok()
        .filter(|v| *v > 0.0)
}

/// The values of every `key` line of `/proc/cpuinfo`'s text (one per core), parsed.
fn cpuinfo_values<'a, T: std::str::FromStr>(
    text: &'a str,
    key: &'a str,
) -> impl Iterator<Item = T> + 'a {
    text.lines()
        .filter(move |l| l.starts_with(key))
        .filter_map(|l| l.split(':').nth(1)?.trim().parse::<T>().ok())
}

/// The highest "cpu MHz" of `/proc/cpuinfo`, in GHz.
fn cpuinfo_ghz(text: &str) -> Option<f64> {
    cpuinfo_values::<f64>(text, "cpu MHz")
        .reduce(f64::max)
        .map(|mhz| mhz / 1e3)
}

/// This machine's peak: `NAVRL_PEAK_GHZ` and `NAVRL_PEAK_FLOP_PER_CYCLE` where set, else the
/// clock /proc/cpuinfo reports (a VM reports its host's nominal clock, not a boost) and the
/// widest vector level the CPU has; and one core measured for 200 ms.
pub fn detect(cores: usize) -> Peak {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let halves = avx512_in_halves(&cpuinfo);
    let (ghz, clock_read) = match env_f64("NAVRL_PEAK_GHZ") {
        Some(g) => (g, false),
        None => cpuinfo_ghz(&cpuinfo).map_or((2.0, false), |g| (g, true)),
    };
    Peak {
        cores,
        ghz,
        flop_per_cycle: env_f64("NAVRL_PEAK_FLOP_PER_CYCLE")
            .unwrap_or_else(|| flop_per_cycle(simd::detected(), halves)),
        clock_read,
        measured: measured_core_gflops(200),
    }
}

/// Independent multiply-add chains the measurement keeps in flight: more than the FMA pipes
/// times their latency (2 x 4 on the CPUs we know), so none waits for its own result.
const CHAINS: usize = 12;

/// Lanes of a chain: one AVX-512 register, two AVX2 ones.
const LANES: usize = 16;

/// One core's f32 rate as measured: `CHAINS` independent chains of fused multiply-adds for
/// about `millis`, at the widest vector level this CPU has. The clock a core really runs at
/// (a boost above the nominal one a VM reports) is in it; the stated peak is not.
pub fn measured_core_gflops(millis: u64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        let level = simd::level();
        if level >= Level::Avx512 {
            // SAFETY: `simd::level` is never above what the CPU has: here AVX-512F and FMA.
            return unsafe { measure_avx512(millis) };
        }
        if level >= Level::Avx2 {
            // SAFETY: as above, AVX2 and FMA.
            return unsafe { measure_avx2(millis) };
        }
    }
    measure_with(millis)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn measure_avx512(millis: u64) -> f64 {
    measure_with(millis)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn measure_avx2(millis: u64) -> f64 {
    measure_with(millis)
}

#[inline(always)]
fn measure_with(millis: u64) -> f64 {
    let (mul, add) = (
        std::hint::black_box(0.999_9f32),
        std::hint::black_box(1e-7f32),
    );
    // One flat run of CHAINS x LANES values: each vector of it one chain, nothing between them.
    let mut acc = [1.0f32; CHAINS * LANES];
    let rounds = 4096;
    let (mut flop, t) = (0u64, std::time::Instant::now());
    while t.elapsed().as_millis() < millis as u128 {
        for _ in 0..rounds {
            for v in acc.iter_mut() {
                *v = v.mul_add(mul, add);
            }
        }
        flop += (rounds * CHAINS * LANES * 2) as u64;
        acc = std::hint::black_box(acc);
    }
    flop as f64 / t.elapsed().as_secs_f64() / 1e9
}

/// GFLOP/s of a pass of `macs` multiply-adds that took `seconds`.
pub fn achieved_gflops(macs: u64, seconds: f64) -> f64 {
    2.0 * macs as f64 / seconds.max(1e-12) / 1e9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_is_the_fastest_core_and_the_rate_its_product() {
        let text = "processor: 0\ncpu MHz\t\t: 2596.134\nprocessor: 1\ncpu MHz : 3100.5\n";
        assert_eq!(cpuinfo_ghz(text), Some(3.1005));
        assert_eq!(cpuinfo_ghz("model name: x\n"), None);
        let p = Peak {
            cores: 2,
            ghz: 2.5,
            flop_per_cycle: flop_per_cycle(Level::Avx512, true),
            clock_read: true,
            measured: 70.0,
        };
        assert_eq!(p.per_core_gflops(), 80.0);
        assert_eq!(p.gflops(2), 160.0);
        assert_eq!(
            Peak {
                measured: 95.0,
                ..p
            }
            .gflops(2),
            190.0
        );
        assert_eq!(flop_per_cycle(Level::Avx512, false), 64.0);
        assert_eq!(flop_per_cycle(Level::Avx2, false), 32.0);
        let amd = |family: u32| format!("vendor_id\t: AuthenticAMD\ncpu family\t: {family}\n");
        assert!(avx512_in_halves(&amd(25)), "Zen 4");
        assert!(!avx512_in_halves(&amd(26)), "Zen 5");
        assert!(!avx512_in_halves(
            "vendor_id\t: GenuineIntel\ncpu family\t: 6\n"
        ));
        assert!((achieved_gflops(1_000_000_000, 0.5) - 4.0).abs() < 1e-9);
    }

    /// The loop measures a rate, and one no faster than the fastest the widest vectors allow
    /// at a clock no CPU reaches (10 GHz).
    #[test]
    fn the_measured_rate_is_positive_and_physical() {
        let g = measured_core_gflops(20);
        let bound = 10.0 * flop_per_cycle(Level::Avx512, false);
        assert!(g > 0.0 && g < bound, "{g} GFLOP/s");
    }
}
