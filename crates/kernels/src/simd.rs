//! Which vector instructions navrl's own kernels use (the column renderer, the fc rows of
//! acting, the fused Adam): the widest the CPU has, capped by `NAVRL_SIMD` for the process or
//! by [`capped`] for one thread and the work it forks. Every path does the same float operations in the same order,
//! so a cap changes speed, never a result; the cap exists so tests and users on an AVX-512
//! machine can run (and compare) the AVX2 and scalar fallbacks. The `gemm` crate dispatches
//! on its own and is not capped.

use std::cell::Cell;
use std::sync::OnceLock;

/// A set of vector instructions, ordered: each includes the ones below it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Plain Rust, no target features.
    Scalar,
    /// AVX2 and FMA.
    Avx2,
    /// AVX-512F, with AVX2 and FMA.
    Avx512,
}

impl Level {
    /// Every level, narrowest first.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// The name `NAVRL_SIMD` takes.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    fn parse(s: &str) -> Option<Level> {
        Level::ALL.into_iter().find(|l| l.name() == s.trim())
    }
}

/// What this CPU has.
pub fn detected() -> Level {
    static DETECTED: OnceLock<Level> = OnceLock::new();
    *DETECTED.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 =
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
            if avx2 && std::is_x86_feature_detected!("avx512f") {
                return Level::Avx512;
            }
            if avx2 {
                return Level::Avx2;
            }
        }
        Level::Scalar
    })
}

/// What this CPU has, capped by `NAVRL_SIMD` (`scalar`, `avx2` or `avx512`), decided once; an
/// unknown value is warned about and ignored.
fn process_level() -> Level {
    static LEVEL: OnceLock<Level> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        let cap = match std::env::var("NAVRL_SIMD") {
            Ok(v) => Level::parse(&v).unwrap_or_else(|| {
                tracing::warn!("NAVRL_SIMD={v:?} is not scalar, avx2 or avx512: ignored");
                Level::Avx512
            }),
            Err(_) => Level::Avx512,
        };
        detected().min(cap)
    })
}

thread_local! {
    static THREAD_CAP: Cell<Level> = const { Cell::new(Level::Avx512) };
}

/// The level the kernels use on this thread: never above what the CPU has, so a kernel that
/// checks `level() >= Level::Avx2` may call its AVX2 and FMA code.
pub fn level() -> Level {
    process_level().min(THREAD_CAP.get())
}

/// This thread's cap, for work it hands to other threads: each runs its share under
/// [`capped`] with it, so a cap holds for the whole of a forked kernel.
pub fn thread_cap() -> Level {
    THREAD_CAP.get()
}

/// Runs `f` with this thread's kernels capped at `cap` (other threads are untouched, except
/// those that run work this thread forks). The cap ends with the call, on a panic too: a
/// worker that caught an item's panic must not keep the item's cap.
pub fn capped<R>(cap: Level, f: impl FnOnce() -> R) -> R {
    crate::local::with_local(&THREAD_CAP, cap, f)
}

/// `$name(args)`: `$inner` compiled for the widest vectors the CPU has (the crate is built
/// for any x86-64, so plain loops would otherwise stay at SSE2's four lanes).
#[macro_export]
macro_rules! widest {
    ($(#[$doc:meta])* $vis:vis $name:ident => $inner:ident($($arg:ident: $ty:ty),*)) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512($($arg: $ty),*) {
                    $inner($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) {
                    $inner($($arg),*)
                }
                let level = $crate::simd::level();
                if level >= $crate::simd::Level::Avx512 {
                    // SAFETY: `simd::level` is never above what the CPU has.
                    #[allow(unsafe_code)]
                    return unsafe { avx512($($arg),*) };
                }
                if level >= $crate::simd::Level::Avx2 {
                    // SAFETY: as above, AVX2.
                    #[allow(unsafe_code)]
                    return unsafe { avx2($($arg),*) };
                }
            }
            $inner($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cap_lowers_the_level_on_its_thread_only_and_never_raises_it() {
        let full = level();
        assert!(full <= detected());
        for cap in Level::ALL {
            let inside = capped(cap, || {
                let other = std::thread::spawn(level).join().expect("a thread");
                assert_eq!(other, full, "another thread keeps the process's level");
                level()
            });
            assert_eq!(inside, cap.min(full));
        }
        assert_eq!(level(), full, "the cap ends with the call");
        let unwound = std::panic::catch_unwind(|| capped(Level::Scalar, || panic!("inside")));
        assert!(unwound.is_err());
        assert_eq!(level(), full, "the cap ends with a panic too");
        assert_eq!(Level::parse(" avx2 "), Some(Level::Avx2));
        assert_eq!(Level::parse("sse"), None);
    }

    #[test]
    fn navrl_simd_caps_the_process() {
        // The test command reruns the kernel tests under NAVRL_SIMD=scalar and avx2: this
        // fails there if the variable stopped reaching the kernels.
        match std::env::var("NAVRL_SIMD") {
            Ok(v) => {
                let cap = Level::parse(&v).expect("NAVRL_SIMD names a level");
                assert_eq!(level(), cap.min(detected()), "NAVRL_SIMD={v}");
            }
            Err(_) => assert_eq!(level(), detected()),
        }
    }
}
