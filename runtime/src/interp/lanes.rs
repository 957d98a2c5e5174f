//! The lane loops of the fast forms: runs of instructions decoded into
//! [`Fast`] forms go through one loop per instruction, compiled portably and
//! for AVX2 (chosen at run time). Both builds give the same bits, and the
//! same bits as the general path.

use super::compile::{Fast, Inst};
use super::machine::Regs;
use super::semantics::{b, f, rem_mask, sdiv_lane, udiv_lane};
use super::LANES;
use patina_compiler::consteval::float_to_uint;

static SIMD: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Whether fast instructions may use the CPU's vector extensions (AVX2) when
/// it has them; on by default. Both ways give the same bits: this switch is for
/// tests and measurements.
pub fn set_simd(enabled: bool) {
    SIMD.store(enabled, std::sync::atomic::Ordering::Relaxed);
}

/// Whether [`set_simd`] leaves the vector extensions on.
pub(super) fn simd_enabled() -> bool {
    SIMD.load(std::sync::atomic::Ordering::Relaxed)
}

static AVX512: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Whether kernels may use AVX-512 where the CPU has it (on by default); off,
/// they use AVX2. Both give the same bits: this switch is for tests.
pub fn set_avx512(enabled: bool) {
    AVX512.store(enabled, std::sync::atomic::Ordering::Relaxed);
}

/// Whether a kernel's AVX-512 loops run: the CPU has AVX-512F and [`set_simd`]
/// and [`set_avx512`] leave them on.
#[cfg(target_arch = "x86_64")]
pub(super) fn avx512() -> bool {
    simd_enabled()
        && AVX512.load(std::sync::atomic::Ordering::Relaxed)
        && std::arch::is_x86_feature_detected!("avx512f")
}

/// Whether the interpreter's AVX2 loops run: the CPU has AVX2 and [`set_simd`] leaves it on.
#[cfg(target_arch = "x86_64")]
pub(super) fn avx2() -> bool {
    simd_enabled() && std::arch::is_x86_feature_detected!("avx2")
}

/// Runs instructions that all have fast forms, on the widest vectors the CPU has.
pub(super) fn run_fast(consts: &[Vec<u32>], words: &mut [u32], code: &[Inst]) {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: the CPU supports AVX2, as just checked.
        #[allow(unsafe_code)]
        unsafe {
            run_fast_avx2(consts, words, code);
        }
        return;
    }
    run_fast_portable(consts, words, code);
}

/// [`run_fast`] compiled for AVX2: the lane loops become 8-wide. Rust never
/// contracts `a * b + c` into a fused multiply-add, so results are
/// bit-identical to the portable build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_fast_avx2(consts: &[Vec<u32>], words: &mut [u32], code: &[Inst]) {
    for inst in code {
        fast::<true>(consts, words, inst);
    }
}

fn run_fast_portable(consts: &[Vec<u32>], words: &mut [u32], code: &[Inst]) {
    for inst in code {
        fast::<false>(consts, words, inst);
    }
}

/// Table lookups with AVX2 gathers, eight lanes at a time. `table` is not empty.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_avx2(out: &mut [u32], idx: &[u32], table: &[u32], signed: bool) {
    use std::arch::x86_64::{
        __m256i, _mm256_i32gather_epi32, _mm256_loadu_si256, _mm256_max_epi32, _mm256_min_epi32, _mm256_min_epu32,
        _mm256_set1_epi32, _mm256_setzero_si256, _mm256_storeu_si256,
    };
    let hi = _mm256_set1_epi32((table.len() - 1) as i32);
    for (o, i) in out.chunks_exact_mut(8).zip(idx.chunks_exact(8)) {
        // SAFETY: `i` and `o` hold eight words each, and the clamped indices lie within `table`.
        #[allow(unsafe_code)]
        unsafe {
            let v = _mm256_loadu_si256(i.as_ptr().cast::<__m256i>());
            let k = if signed {
                _mm256_min_epi32(_mm256_max_epi32(v, _mm256_setzero_si256()), hi)
            } else {
                _mm256_min_epu32(v, hi)
            };
            let g = _mm256_i32gather_epi32::<4>(table.as_ptr().cast::<i32>(), k);
            _mm256_storeu_si256(o.as_mut_ptr().cast::<__m256i>(), g);
        }
    }
}

/// Runs an instruction with a fast form; `AVX2` when called from code compiled for it.
#[inline(always)]
pub(super) fn fast<const AVX2: bool>(consts: &[Vec<u32>], words: &mut [u32], inst: &Inst) {
    let n = inst.words as usize * LANES;
    let (out, regs) = Regs::split(words, inst.dst, inst.words);
    let g = |off: u32| regs.get(off, n);
    let g1 = |off: u32| regs.get(off, LANES);
    match inst.fast {
        Fast::General => {}
        Fast::FAdd(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) + f(y))),
        Fast::FSub(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) - f(y))),
        Fast::FMul(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) * f(y))),
        Fast::FDiv(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) / f(y))),
        Fast::FLt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) < f(y))),
        Fast::FLe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) <= f(y))),
        Fast::FGt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) > f(y))),
        Fast::FGe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) >= f(y))),
        Fast::IAdd(l, r) => map2(out, g(l), g(r), u32::wrapping_add),
        Fast::ISub(l, r) => map2(out, g(l), g(r), u32::wrapping_sub),
        Fast::IMul(l, r) => map2(out, g(l), g(r), u32::wrapping_mul),
        Fast::And(l, r) => map2(out, g(l), g(r), |x, y| x & y),
        Fast::Or(l, r) => map2(out, g(l), g(r), |x, y| x | y),
        Fast::Xor(l, r) => map2(out, g(l), g(r), |x, y| x ^ y),
        Fast::SDiv(l, r) => map2(out, g(l), g(r), sdiv_lane),
        Fast::SRem(l, r) => {
            map2(out, g(l), g(r), |a, d| a.wrapping_sub(sdiv_lane(a, d).wrapping_mul(d)) & rem_mask(a, d))
        }
        Fast::UDiv(l, r) => map2(out, g(l), g(r), udiv_lane),
        Fast::URem(l, r) => map2(out, g(l), g(r), |a, d| {
            let keep = 0u32.wrapping_sub(u32::from(d != 0));
            a.wrapping_sub(udiv_lane(a, d).wrapping_mul(d)) & keep
        }),
        Fast::Shl(l, r) => map2(out, g(l), g(r), |x, y| x << (y & 31)),
        Fast::Shr(l, r) => map2(out, g(l), g(r), |x, y| x >> (y & 31)),
        Fast::Sar(l, r) => map2(out, g(l), g(r), |x, y| ((x as i32) >> (y & 31)) as u32),
        Fast::Eq(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x == y)),
        Fast::Ne(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x != y)),
        Fast::SLt(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) < (y as i32))),
        Fast::SLe(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) <= (y as i32))),
        Fast::SGt(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) > (y as i32))),
        Fast::SGe(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) >= (y as i32))),
        Fast::ULt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x < y)),
        Fast::ULe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x <= y)),
        Fast::UGt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x > y)),
        Fast::UGe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x >= y)),
        Fast::Mix(x, y, t) => map3(out, g(x), g(y), g(t), |x, y, t| b(f(x) * (1.0 - f(t)) + f(y) * f(t))),
        Fast::Select(fl, tr, c) => map3(out, g(fl), g(tr), g(c), |fl, tr, c| {
            let m = 0u32.wrapping_sub(u32::from(c != 0));
            (tr & m) | (fl & !m)
        }),
        Fast::SelectAll(fl, tr, c) => {
            let c = g1(c);
            for ((o, fl), tr) in
                out.chunks_exact_mut(LANES).zip(g(fl).chunks_exact(LANES)).zip(g(tr).chunks_exact(LANES))
            {
                map3(o, fl, tr, c, |fl, tr, c| {
                    let m = 0u32.wrapping_sub(u32::from(c != 0));
                    (tr & m) | (fl & !m)
                });
            }
        }
        // `floor` is exact, so the standard library's (a single instruction where the CPU has one) matches `libm`.
        Fast::Floor(x) => map1(out, g(x), |x| b(f(x).floor())),
        Fast::Fract(x) => map1(out, g(x), |x| b(f(x) - f(x).floor())),
        Fast::Sqrt(x) => map1(out, g(x), |x| b(f(x).sqrt())),
        Fast::FMin(l, r) => map2(out, g(l), g(r), |x, y| b(f(x).min(f(y)))),
        Fast::FMax(l, r) => map2(out, g(l), g(r), |x, y| b(f(x).max(f(y)))),
        Fast::FClamp(x, lo, hi) => map3(out, g(x), g(lo), g(hi), |x, lo, hi| {
            let t = if f(x) < f(lo) { lo } else { x };
            if f(t) < f(hi) {
                t
            } else {
                hi
            }
        }),
        Fast::SMin(l, r) => map2(out, g(l), g(r), |x, y| (x as i32).min(y as i32) as u32),
        Fast::SMax(l, r) => map2(out, g(l), g(r), |x, y| (x as i32).max(y as i32) as u32),
        Fast::UMin(l, r) => map2(out, g(l), g(r), u32::min),
        Fast::UMax(l, r) => map2(out, g(l), g(r), u32::max),
        Fast::Dot(x, y, n) => {
            let (x, y) = (regs.get(x, usize::from(n) * LANES), regs.get(y, usize::from(n) * LANES));
            dot_lanes(out, x, y, usize::from(n));
        }
        Fast::Length(x, n) => {
            let x = regs.get(x, usize::from(n) * LANES);
            dot_lanes(out, x, x, usize::from(n));
            out.iter_mut().for_each(|o| *o = b(f(*o).sqrt()));
        }
        Fast::Neg(x) => map1(out, g(x), |x| x ^ 0x8000_0000),
        Fast::Abs(x) => map1(out, g(x), |x| x & 0x7fff_ffff),
        Fast::IntToFloat(x) => map1(out, g(x), |x| b(x as i32 as f32)),
        Fast::UintToFloat(x) => map1(out, g(x), |x| b(x as f32)),
        // Rust's float-to-integer casts saturate and send NaN to 0, as the language defines.
        Fast::FloatToInt(x) => map1(out, g(x), |x| float_to_int_lanes(f(x)) as u32),
        Fast::FloatToUint(x) => map1(out, g(x), |x| float_to_uint(f(x))),
        Fast::Copy(x) => out.copy_from_slice(g(x)),
        Fast::Broadcast(w) => out.fill(w),
        Fast::Swizzle(src, pattern, len) => {
            for (k, &c) in pattern[..len as usize].iter().enumerate() {
                out[k * LANES..(k + 1) * LANES].copy_from_slice(g1(src + u32::from(c)));
            }
        }
        Fast::Splat(src) => {
            let s = g1(src);
            for chunk in out.chunks_exact_mut(LANES) {
                chunk.copy_from_slice(s);
            }
        }
        Fast::Table(c, idx, len, signed) => {
            // Slicing the table to the clamp's range lets the compiler drop the
            // per-lane bounds checks and vectorize the loop into gathers.
            let hi = len.saturating_sub(1);
            let table = &consts[c as usize][..=hi as usize];
            #[cfg(target_arch = "x86_64")]
            if AVX2 {
                // SAFETY: `AVX2` is set only in `run_fast_avx2`, which runs where the CPU has AVX2.
                #[allow(unsafe_code)]
                unsafe {
                    gather_avx2(out, g1(idx), table, signed);
                }
                return;
            }
            if signed {
                map1(out, g1(idx), |i| table[(i as i32).clamp(0, hi as i32) as usize]);
            } else {
                map1(out, g1(idx), |i| table[i.min(hi) as usize]);
            }
        }
        Fast::Compose2(a, c) => {
            out[..LANES].copy_from_slice(g1(a));
            out[LANES..].copy_from_slice(g1(c));
        }
        Fast::Compose3(a, c, d) => {
            out[..LANES].copy_from_slice(g1(a));
            out[LANES..2 * LANES].copy_from_slice(g1(c));
            out[2 * LANES..].copy_from_slice(g1(d));
        }
        Fast::Compose4(a, c, d, e) => {
            out[..LANES].copy_from_slice(g1(a));
            out[LANES..2 * LANES].copy_from_slice(g1(c));
            out[2 * LANES..3 * LANES].copy_from_slice(g1(d));
            out[3 * LANES..].copy_from_slice(g1(e));
        }
    }
}

#[inline(always)]
fn map1(out: &mut [u32], x: &[u32], op: impl Fn(u32) -> u32) {
    for (o, x) in out.iter_mut().zip(x) {
        *o = op(*x);
    }
}

#[inline(always)]
fn map2(out: &mut [u32], x: &[u32], y: &[u32], op: impl Fn(u32, u32) -> u32) {
    for ((o, x), y) in out.iter_mut().zip(x).zip(y) {
        *o = op(*x, *y);
    }
}

#[inline(always)]
fn map3(out: &mut [u32], x: &[u32], y: &[u32], z: &[u32], op: impl Fn(u32, u32, u32) -> u32) {
    for (((o, x), y), z) in out.iter_mut().zip(x).zip(y).zip(z) {
        *o = op(*x, *y, *z);
    }
}

/// Dot products of the `n`-component float vectors in `x` and `y`, lane by
/// lane, summed in component order from the first product (one definition for
/// the fast and general paths, so they agree to the bit).
#[inline(always)]
fn dot_lanes(out: &mut [u32], x: &[u32], y: &[u32], n: usize) {
    let mut acc = [0f32; LANES];
    for (a, (x, y)) in acc.iter_mut().zip(x[..LANES].iter().zip(&y[..LANES])) {
        *a = f(*x) * f(*y);
    }
    for k in 1..n {
        let (xs, ys) = (&x[k * LANES..(k + 1) * LANES], &y[k * LANES..(k + 1) * LANES]);
        for (a, (x, y)) in acc.iter_mut().zip(xs.iter().zip(ys)) {
            *a += f(*x) * f(*y);
        }
    }
    for (o, a) in out[..LANES].iter_mut().zip(acc) {
        *o = b(a);
    }
}

/// [`patina_compiler::consteval::float_to_int`] in steps that compile to
/// vector code: NaN to 0, then a clamp into i32's range, so that the cast
/// needs no saturation.
#[inline(always)]
pub(super) fn float_to_int_lanes(x: f32) -> i32 {
    #[allow(clippy::manual_clamp)]
    let clamped = if x.is_nan() { 0.0 } else { x.max(-2_147_483_648.0).min(2_147_483_520.0) };
    // SAFETY: `clamped` is finite and within i32's range.
    #[allow(unsafe_code)]
    unsafe {
        clamped.to_int_unchecked()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use patina_compiler::consteval::float_to_int;

    #[test]
    fn float_to_int_lanes_is_float_to_int() {
        let mut xs = vec![f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 0.0, 2_147_483_520.0];
        xs.extend([2_147_483_648.0f32, -2_147_483_648.0, -2_147_483_904.0, 1.0e30, -1.0e30]);
        xs.extend((0..u32::MAX).step_by(65_537).map(f32::from_bits));
        for x in xs {
            assert_eq!(float_to_int_lanes(x), float_to_int(x), "{x:e}");
        }
    }
}
