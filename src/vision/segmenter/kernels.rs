//! The segmenter's hot loop: per-pixel table lookup fused with the block vote.
//!
//! Kept apart from the region logic (the kornia way) so it can be read, tuned and
//! benchmarked on its own. No per-pixel mask is ever materialised: each pixel row's
//! lookups are summed straight into per-block counts, and after the last pixel row of a
//! block row the counts are compared with the majority threshold, giving one row of
//! the block grid.
//!
//! The 32-bin path splits a pixel row into two loops, as the tuned C floor does: a
//! branch-free pass that turns RGB triples into 15-bit table indices (which the
//! compiler vectorises, with AVX2 or AVX-512 when the CPU has them: selected at run time,
//! since CI builds must run on any x86-64), then a scalar gather from the 32 KiB table,
//! which stays in L1. A vector gather is slower than scalar loads for byte tables.

/// Cells of a 32-bins-a-channel decision table: the fast path's table size.
pub(super) const FAST_TABLE_CELLS: usize = 1 << 15;

/// A 32-bin decision table as a fixed-size array, so lookups need no bounds check.
pub(super) type FastTable = [u8; FAST_TABLE_CELLS];

/// Masks a 15-bit index: a no-op on values the index pass makes, and the proof the
/// compiler needs to drop the bounds check on `FastTable` lookups.
const FAST_INDEX_MASK: u16 = (FAST_TABLE_CELLS - 1) as u16;

/// Bits dropped from each 8-bit channel to get its 32-bin cell coordinate.
const FAST_CHANNEL_SHIFT: u32 = 3;

/// Bytes of one RGB8 pixel.
pub(super) const RGB_BYTES: usize = 3;

/// Where the block vote reads its frame and writes its block grid.
pub(super) struct VoteFrame<'a> {
    /// Row-major RGB8 pixels.
    pub rgb: &'a [u8],
    /// Bytes from one pixel row to the next (`width * 3`).
    pub row_stride: usize,
    /// Blocks across; the pixels right of `grid_width * block` are not read.
    pub grid_width: usize,
    /// Minimum foreground pixels for a foreground block.
    pub threshold: u8,
    /// Scratch: one count per block of the current block row (`grid_width` long).
    pub counts: &'a mut [u8],
    /// Output: 0/1 per block, row-major, `grid_width * grid_height` long; the number of
    /// rows written is its length over `grid_width`.
    pub foreground: &'a mut [u8],
}

/// The 15-bit table index of every pixel of `rgb_row`, as far as `indices` reaches.
#[inline(always)]
fn index_row(rgb_row: &[u8], indices: &mut [u16]) {
    for (pixel, index) in rgb_row.chunks_exact(RGB_BYTES).zip(indices.iter_mut()) {
        *index = (u16::from(pixel[0] >> FAST_CHANNEL_SHIFT) << 10)
            | (u16::from(pixel[1] >> FAST_CHANNEL_SHIFT) << 5)
            | u16::from(pixel[2] >> FAST_CHANNEL_SHIFT);
    }
}

/// Adds, for each block of `B` consecutive indices, how many are foreground in `table`.
#[inline(always)]
fn add_block_counts<const B: usize>(table: &FastTable, indices: &[u16], counts: &mut [u8]) {
    for (block, count) in indices.chunks_exact(B).zip(counts.iter_mut()) {
        let mut foreground = 0u8;
        for &index in block {
            // A block row sums at most 15 × 15 = 225 ones: u8 cannot overflow, and
            // wrapping adds keep overflow checks out of the loop in debug builds.
            foreground = foreground.wrapping_add(table[usize::from(index & FAST_INDEX_MASK)]);
        }
        *count = count.wrapping_add(foreground);
    }
}

/// The block vote over a whole frame, with `count_pixel_row(rgb_row, counts)` adding one
/// pixel row's foreground pixels to each block's count.
#[inline(always)]
fn vote<const B: usize>(frame: VoteFrame<'_>, mut count_pixel_row: impl FnMut(&[u8], &mut [u8])) {
    let VoteFrame {
        rgb,
        row_stride,
        grid_width,
        threshold,
        counts,
        foreground,
    } = frame;
    if grid_width == 0 || row_stride == 0 {
        return;
    }
    for (block_rows, foreground_row) in rgb
        .chunks_exact(row_stride * B)
        .zip(foreground.chunks_exact_mut(grid_width))
    {
        counts.fill(0);
        for pixel_row in block_rows.chunks_exact(row_stride) {
            count_pixel_row(pixel_row, counts);
        }
        for (is_foreground, &count) in foreground_row.iter_mut().zip(counts.iter()) {
            *is_foreground = u8::from(count >= threshold);
        }
    }
}

/// The 32-bin fast path for block edge `B`; `indices` is scratch of `grid_width * B`.
#[inline(always)]
fn vote_fast_generic<const B: usize>(
    table: &FastTable,
    frame: VoteFrame<'_>,
    indices: &mut [u16],
    index_row: impl Fn(&[u8], &mut [u16]),
) {
    vote::<B>(frame, |pixel_row, counts| {
        index_row(pixel_row, indices);
        add_block_counts::<B>(table, indices, counts);
    });
}

/// The general path for any table (`is_foreground(r, g, b)` per pixel), block edge `B`.
#[inline(always)]
fn vote_direct_generic<const B: usize>(
    is_foreground: &impl Fn(u8, u8, u8) -> bool,
    frame: VoteFrame<'_>,
) {
    vote::<B>(frame, |pixel_row, counts| {
        for (block, count) in pixel_row.chunks_exact(B * RGB_BYTES).zip(counts.iter_mut()) {
            let foreground = block
                .chunks_exact(RGB_BYTES)
                .filter(|pixel| is_foreground(pixel[0], pixel[1], pixel[2]))
                .count();
            // At most B ≤ 15 pixels: the narrowing cannot truncate.
            *count = count.wrapping_add(foreground as u8);
        }
    });
}

/// Runs `$call` with the const block edge `$b` bound to the runtime value `$block`.
/// One monomorphised loop per edge lets the compiler unroll the inner block loop.
macro_rules! with_const_block {
    ($block:expr, $b:ident => $call:expr) => {
        match $block {
            1 => {
                const $b: usize = 1;
                $call
            }
            2 => {
                const $b: usize = 2;
                $call
            }
            3 => {
                const $b: usize = 3;
                $call
            }
            4 => {
                const $b: usize = 4;
                $call
            }
            5 => {
                const $b: usize = 5;
                $call
            }
            6 => {
                const $b: usize = 6;
                $call
            }
            7 => {
                const $b: usize = 7;
                $call
            }
            8 => {
                const $b: usize = 8;
                $call
            }
            9 => {
                const $b: usize = 9;
                $call
            }
            10 => {
                const $b: usize = 10;
                $call
            }
            11 => {
                const $b: usize = 11;
                $call
            }
            12 => {
                const $b: usize = 12;
                $call
            }
            13 => {
                const $b: usize = 13;
                $call
            }
            14 => {
                const $b: usize = 14;
                $call
            }
            15 => {
                const $b: usize = 15;
                $call
            }
            // `Segmenter::new` admits only 1..=15; any other edge votes nothing.
            _ => {}
        }
    };
}

/// Which instruction set the index pass is compiled for, chosen once at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum IndexKernel {
    /// The x86-64 baseline (SSE2), or the portable scalar code elsewhere.
    Baseline,
    /// AVX2 (x86-64 only, when the CPU has it).
    Avx2,
    /// AVX-512 BW (x86-64 only, when the CPU has it).
    Avx512,
}

impl IndexKernel {
    /// The widest kernel this CPU runs.
    pub(super) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512bw") {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Baseline
    }
}

/// The block vote with a 32-bin table; `indices` is scratch of at least
/// `grid_width * block` entries.
pub(super) fn vote_fast(
    kernel: IndexKernel,
    block: usize,
    table: &FastTable,
    frame: VoteFrame<'_>,
    indices: &mut [u16],
) {
    // Only the index pass runs with the wider instruction sets: given AVX2 or AVX-512,
    // the compiler also "vectorises" the gather with lane inserts and extracts, which is
    // slower than the scalar loads it makes for the x86-64 baseline (measured: see
    // docs/BENCHMARKS.md). The C floor keeps its gather scalar for the same reason.
    with_const_block!(block, B => match kernel {
        #[cfg(target_arch = "x86_64")]
        IndexKernel::Avx512 => vote_fast_generic::<B>(table, frame, indices, |row, out| {
            // SAFETY: `IndexKernel::detect` returns Avx512 only when the CPU has avx512bw.
            unsafe { index_row_avx512(row, out) }
        }),
        #[cfg(target_arch = "x86_64")]
        IndexKernel::Avx2 => vote_fast_generic::<B>(table, frame, indices, |row, out| {
            // SAFETY: `IndexKernel::detect` returns Avx2 only when the CPU has avx2.
            unsafe { index_row_avx2(row, out) }
        }),
        _ => vote_fast_generic::<B>(table, frame, indices, index_row),
    })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn index_row_avx2(rgb_row: &[u8], indices: &mut [u16]) {
    index_row(rgb_row, indices);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx2")]
fn index_row_avx512(rgb_row: &[u8], indices: &mut [u16]) {
    index_row(rgb_row, indices);
}

/// The block vote with any per-pixel decision (tables finer than 32 bins).
pub(super) fn vote_direct(
    block: usize,
    is_foreground: &impl Fn(u8, u8, u8) -> bool,
    frame: VoteFrame<'_>,
) {
    with_const_block!(block, B => vote_direct_generic::<B>(is_foreground, frame));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(len: usize) -> Vec<u8> {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 32) as u8
            })
            .collect()
    }

    fn vote_with(
        kernel: Option<IndexKernel>,
        table: &FastTable,
        w: usize,
        h: usize,
        block: usize,
        rgb: &[u8],
    ) -> Vec<u8> {
        let (gw, gh) = (w / block, h / block);
        let mut counts = vec![0; gw];
        let mut foreground = vec![0xAA; gw * gh];
        let mut indices = vec![0; gw * block];
        let frame = VoteFrame {
            rgb,
            row_stride: w * RGB_BYTES,
            grid_width: gw,
            threshold: (block * block).div_ceil(2) as u8,
            counts: &mut counts,
            foreground: &mut foreground,
        };
        match kernel {
            Some(kernel) => vote_fast(kernel, block, table, frame, &mut indices),
            None => vote_direct(
                block,
                &|r, g, b| {
                    let i = (usize::from(r >> 3) << 10)
                        | (usize::from(g >> 3) << 5)
                        | usize::from(b >> 3);
                    table[i] != 0
                },
                frame,
            ),
        }
        foreground
    }

    #[test]
    fn every_kernel_and_block_edge_agrees_with_the_direct_lookup() {
        let table_bytes = noise(FAST_TABLE_CELLS);
        let mut table = [0u8; FAST_TABLE_CELLS];
        for (cell, byte) in table.iter_mut().zip(&table_bytes) {
            // About half the cells foreground, so blocks sit near the threshold.
            *cell = u8::from(*byte < 128);
        }
        let (w, h) = (131, 67);
        let rgb = noise(w * h * RGB_BYTES);
        let detected = IndexKernel::detect();
        for block in 1..=15 {
            let want = vote_with(None, &table, w, h, block, &rgb);
            assert!(
                want.iter().all(|&f| f <= 1),
                "block {block}: every cell written"
            );
            assert!(
                want.contains(&1) && want.contains(&0),
                "block {block}: a real test"
            );
            for kernel in [IndexKernel::Baseline, detected] {
                assert_eq!(
                    vote_with(Some(kernel), &table, w, h, block, &rgb),
                    want,
                    "{kernel:?}, block {block}"
                );
            }
        }
    }
}
