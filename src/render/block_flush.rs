//! Writing a block of shaded columns into the frame's rows. The column renderer shades down
//! columns, the frame is row after row: one column at a time would touch a cache line per row
//! and per image, more than the L1 cache holds, so columns are shaded into a block (column
//! after column: `colour[k * h + py]`) and transposed into the rows here.

// AVX2 loads, stores and prefetches of the column blocks: intrinsics are unsafe.
#![allow(unsafe_code)]

use super::Frame;

/// Columns a block holds.
pub const BLOCK: usize = 16;

/// `count` columns of a block from `px0`, row by row.
pub fn flush(frame: &mut Frame, px0: usize, count: usize, colour: &[u32], depth: &[f32]) {
    for py in 0..frame.height as usize {
        flush_row(frame, px0, py, count, colour, depth);
    }
}

/// One row of `count` columns.
#[inline(always)]
fn flush_row(
    frame: &mut Frame,
    px0: usize,
    py: usize,
    count: usize,
    colour: &[u32],
    depth: &[f32],
) {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let i = py * w + px0;
    for (k, d) in frame.depth[i..i + count].iter_mut().enumerate() {
        *d = depth[k * h + py];
    }
    // Four bytes a pixel, each write's fourth byte overwritten by the next pixel's; the last
    // pixel of the run writes its three.
    let rgb = &mut frame.rgb[i * 3..(i + count) * 3];
    for k in 0..count - 1 {
        rgb[k * 3..k * 3 + 4].copy_from_slice(&colour[k * h + py].to_le_bytes());
    }
    let c = colour[(count - 1) * h + py].to_le_bytes();
    rgb[(count - 1) * 3..].copy_from_slice(&c[..3]);
}

/// Asks for the cache lines a block's flush will write while its columns are shaded: with
/// many drones a frame is long out of the cache when it is drawn again, and the flush's rows
/// (a stride apart) are a pattern the hardware's prefetchers do not follow in time.
#[inline(always)]
pub fn prefetch(frame: &Frame, px0: usize, count: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let w = frame.width as usize;
        let (rgb, depth) = (frame.rgb.as_ptr(), frame.depth.as_ptr());
        for py in 0..frame.height as usize {
            let i = py * w + px0;
            // The first and last byte of the row's run in each buffer: a run spans at most
            // two lines.
            for p in [
                rgb.wrapping_add(i * 3),
                rgb.wrapping_add((i + count) * 3 - 1),
                depth.wrapping_add(i).cast(),
                depth.wrapping_add(i + count).cast::<u8>().wrapping_sub(1),
            ] {
                // SAFETY: a prefetch reads nothing and cannot fault, whatever the address.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(p.cast()) };
            }
        }
    }
}

/// `flush` with AVX2: a full block eight rows at a time, each 8x8 tile of depths and colours
/// transposed in registers and a row's colours packed to three bytes a pixel by a byte
/// shuffle; the rows left over (and a partial block) row by row. The same bytes as `flush`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub fn flush_avx2(frame: &mut Frame, px0: usize, count: usize, colour: &[u32], depth: &[f32]) {
    use std::arch::x86_64::*;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let mut py = 0;
    if count == BLOCK {
        // Per 128-bit lane: the RGB bytes of its four pixels, then four zeros.
        let pack = _mm256_setr_epi8(
            0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12,
            13, 14, -1, -1, -1, -1,
        );
        while py + 8 <= h {
            // [half][row]: eight columns' depths and colours along a row.
            let d = [tile(depth, h, py, 0), tile(depth, h, py, 1)];
            let c = [tile(colour, h, py, 0), tile(colour, h, py, 1)];
            for j in 0..8 {
                let i = (py + j) * w + px0;
                let row = &mut frame.depth[i..i + BLOCK];
                let rgb = &mut frame.rgb[i * 3..(i + BLOCK) * 3];
                let mut last = [0u8; 16];
                for half in 0..2 {
                    // SAFETY: `row` holds the sixteen depths written.
                    unsafe { _mm256_storeu_ps(row[half * 8..].as_mut_ptr(), d[half][j]) };
                    let bytes = _mm256_shuffle_epi8(_mm256_castps_si256(c[half][j]), pack);
                    let (lo, hi) = (
                        _mm256_castsi256_si128(bytes),
                        _mm256_extracti128_si256::<1>(bytes),
                    );
                    // Each 16-byte store carries 12 bytes of pixels; the 4 after them are
                    // overwritten by the next store, and the row's last 12 go through `last`
                    // so nothing is written past the row.
                    let at = &mut rgb[half * 24..];
                    // SAFETY: `at` holds at least 24 bytes; the first store writes 16 of them,
                    // the second (first half only) 16 from byte 12, within the row's 48.
                    unsafe {
                        _mm_storeu_si128(at.as_mut_ptr().cast(), lo);
                        if half == 0 {
                            _mm_storeu_si128(at[12..].as_mut_ptr().cast(), hi);
                        } else {
                            _mm_storeu_si128(last.as_mut_ptr().cast(), hi);
                        }
                    }
                }
                rgb[36..48].copy_from_slice(&last[..12]);
            }
            py += 8;
        }
    }
    for py in py..h {
        flush_row(frame, px0, py, count, colour, depth);
    }
}

/// Rows `py..py + 8` of the block's columns `half * 8..` (32-bit values, moved as bits),
/// as eight rows of eight columns.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tile<T>(src: &[T], h: usize, py: usize, half: usize) -> [std::arch::x86_64::__m256; 8] {
    const { assert!(std::mem::size_of::<T>() == 4) };
    transpose(std::array::from_fn(|k| {
        let col = &src[(half * 8 + k) * h + py..][..8];
        // SAFETY: `col` holds the eight 4-byte values read.
        unsafe { std::arch::x86_64::_mm256_loadu_ps(col.as_ptr().cast()) }
    }))
}

/// Rows to columns of an 8x8 tile of 32-bit lanes: `out[j][k] = rows[k][j]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn transpose(r: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    let t0 = _mm256_unpacklo_ps(r[0], r[1]);
    let t1 = _mm256_unpackhi_ps(r[0], r[1]);
    let t2 = _mm256_unpacklo_ps(r[2], r[3]);
    let t3 = _mm256_unpackhi_ps(r[2], r[3]);
    let t4 = _mm256_unpacklo_ps(r[4], r[5]);
    let t5 = _mm256_unpackhi_ps(r[4], r[5]);
    let t6 = _mm256_unpacklo_ps(r[6], r[7]);
    let t7 = _mm256_unpackhi_ps(r[6], r[7]);
    let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    [
        _mm256_permute2f128_ps::<0x20>(s0, s4),
        _mm256_permute2f128_ps::<0x20>(s1, s5),
        _mm256_permute2f128_ps::<0x20>(s2, s6),
        _mm256_permute2f128_ps::<0x20>(s3, s7),
        _mm256_permute2f128_ps::<0x31>(s0, s4),
        _mm256_permute2f128_ps::<0x31>(s1, s5),
        _mm256_permute2f128_ps::<0x31>(s2, s6),
        _mm256_permute2f128_ps::<0x31>(s3, s7),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block of distinct colours and depths, `count` columns over `h` rows.
    fn block(h: usize) -> (Vec<u32>, Vec<f32>) {
        let colour = (0..BLOCK * h)
            .map(|i| (i as u32).wrapping_mul(0x9e37_79b9) >> 8)
            .collect();
        let depth = (0..BLOCK * h).map(|i| i as f32 * 0.25 + 0.125).collect();
        (colour, depth)
    }

    #[test]
    fn the_avx2_flush_writes_the_same_bytes_and_nothing_outside_the_block() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        // Width: the block ends a row (the last block of a frame); heights with and without
        // rows left over after the tiles; a partial block.
        for (w, h, px0, count) in [
            (32, 16, 16, 16),
            (37, 21, 21, 16),
            (40, 13, 32, 8),
            (16, 8, 0, 16),
            (48, 9, 16, 16),
        ] {
            let (colour, depth) = block(h);
            let fresh = || Frame {
                width: w,
                height: h as u32,
                rgb: vec![7; w as usize * h * 3],
                depth: vec![-1.0; w as usize * h],
            };
            let (mut want, mut got) = (fresh(), fresh());
            flush(&mut want, px0, count, &colour, &depth);
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { flush_avx2(&mut got, px0, count, &colour, &depth) };
            assert_eq!(got.rgb, want.rgb, "{w}x{h} from {px0}");
            assert_eq!(got.depth, want.depth, "{w}x{h} from {px0}");
            for (py, row) in got.rgb.chunks(w as usize * 3).enumerate() {
                let outside = row[..px0 * 3].iter().chain(&row[(px0 + count) * 3..]);
                assert!(
                    outside.into_iter().all(|&b| b == 7),
                    "row {py} outside the block"
                );
            }
        }
    }
}
