//! The bounded mode's lane loops: bounds of the fast forms (see
//! [`super::bounds`] for the rules) computed straight from their registers,
//! compiled portably and for AVX2 like [`super::lanes`].
//!
//! Each loop applies the same element formula as the general path
//! ([`super::bounds::binary`], [`super::bounds::intrinsic`]), so the bits agree.
//! A loop does not take lanes out of the bounded state: where a live lane
//! would be marked (a jump it straddles, a value that is not finite, a domain
//! edge), it reports that and the caller runs the general path instead, which
//! names the cause. Such lanes are rare, so the check costs little.

use super::bounds::{self as rules, straddles_integer};
use super::compile::{Fast, Inst};
use super::machine::Regs;
use super::semantics::f;
use super::LANES;
use crate::Profile;

static ENABLED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Whether the bounded mode uses these loops (on by default); off, every bound
/// goes through the general rules, with the same results.
pub fn set_bound_lanes(enabled: bool) {
    ENABLED.store(enabled, std::sync::atomic::Ordering::Relaxed);
}

/// Whether [`fast_bounds`] wrote the bounds, or the general path must.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Outcome {
    Done,
    General,
}

/// How the bounded mode runs lane loops, decided once per batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Lanes {
    /// Not at all: every bound goes through the general rules.
    Off,
    Portable,
    /// Compiled for AVX2 and FMA (which tests products' exactness in one instruction).
    Avx2Fma,
}

impl Lanes {
    /// What this CPU and the switches allow.
    pub(super) fn detect() -> Lanes {
        if !ENABLED.load(std::sync::atomic::Ordering::Relaxed) {
            return Lanes::Off;
        }
        #[cfg(target_arch = "x86_64")]
        if super::lanes::simd_enabled()
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Lanes::Avx2Fma;
        }
        Lanes::Portable
    }
}

/// Evaluates fast instruction `inst` into `words`, and writes the bounds of
/// its result from its operands' bounds where its fast form has a lane loop
/// and no live lane in `live` leaves the bounded state (else the caller runs
/// the general rules). `finite` asks for the result's finiteness to be checked.
#[allow(clippy::too_many_arguments)]
pub(super) fn fast_bounded(
    lanes: Lanes,
    consts: &[Vec<u32>],
    words: &mut [u32],
    bounds: &mut [f32],
    inst: &Inst,
    live: u64,
    finite: bool,
    profile: Profile,
) -> Outcome {
    match lanes {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Lanes::detect` gives `Avx2Fma` only where the CPU has AVX2 and FMA.
        #[allow(unsafe_code)]
        Lanes::Avx2Fma => unsafe { fast_bounded_avx2(consts, words, bounds, inst, live, finite, profile) },
        Lanes::Off => {
            super::lanes::fast::<false>(consts, words, inst);
            Outcome::General
        }
        _ => {
            super::lanes::fast::<false>(consts, words, inst);
            kernel::<false>(words, bounds, inst, live, finite, profile)
        }
    }
}

/// [`fast_bounded`] compiled for AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn fast_bounded_avx2(
    consts: &[Vec<u32>],
    words: &mut [u32],
    bounds: &mut [f32],
    inst: &Inst,
    live: u64,
    finite: bool,
    profile: Profile,
) -> Outcome {
    super::lanes::fast::<true>(consts, words, inst);
    if let Fast::FAdd(l, r) | Fast::FSub(l, r) | Fast::FMul(l, r) = inst.fast {
        // The commonest operations, in explicit vector code.
        let n = inst.words as usize * LANES;
        let at = inst.dst as usize * LANES;
        let (ob, regs) = Regs::split(bounds, inst.dst, inst.words);
        let v = |off: u32| &words[off as usize * LANES..off as usize * LANES + n];
        let (x, y, ex, ey) = (v(l), v(r), regs.get(l, n), regs.get(r, n));
        let out = &words[at..at + n];
        // SAFETY: this function runs only where the CPU has AVX2 and FMA.
        #[allow(unsafe_code)]
        let not_finite = unsafe {
            match inst.fast {
                Fast::FAdd(..) => avx2::arith_bounds::<{ Arith::Add as u8 }>(x, y, out, ex, ey, ob),
                Fast::FSub(..) => avx2::arith_bounds::<{ Arith::Sub as u8 }>(x, y, out, ex, ey, ob),
                _ => avx2::arith_bounds::<{ Arith::Mul as u8 }>(x, y, out, ex, ey, ob),
            }
        };
        let (value, bound) = not_finite;
        return if (finite && value & live != 0) || bound & live != 0 { Outcome::General } else { Outcome::Done };
    }
    kernel::<true>(words, bounds, inst, live, finite, profile)
}

/// The operation of [`avx2::arith_bounds`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Arith {
    Add,
    Sub,
    Mul,
}

/// [`rules::add_bound`] and [`rules::mul_bound`] (with FMA) in AVX2
/// instructions, eight lanes at a time, operation for operation.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    use super::{Arith, LANES};
    use std::arch::x86_64::*;

    /// Writes the bounds of `x OP y` (`OP` an [`Arith`] as a number; value `p`) into `ob`; returns the lanes
    /// (bit `l` for lane `l`) whose value is not finite, and those whose bound is not. All slices have the
    /// same length, a multiple of the lanes.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn arith_bounds<const OP: u8>(
        x: &[u32],
        y: &[u32],
        p: &[u32],
        ex: &[f32],
        ey: &[f32],
        ob: &mut [f32],
    ) -> (u64, u64) {
        let op = [Arith::Add, Arith::Sub, Arith::Mul][OP as usize];
        let n = ob.len();
        assert!(
            x.len() == n && y.len() == n && p.len() == n && ex.len() == n && ey.len() == n && n.is_multiple_of(LANES)
        );
        let zero = _mm256_setzero_ps();
        let sign = _mm256_set1_ps(-0.0);
        let exponent = _mm256_castsi256_ps(_mm256_set1_epi32(0x7f80_0000));
        let epsilon = _mm256_set1_ps(f32::EPSILON);
        let smallest = _mm256_castsi256_ps(_mm256_set1_epi32(1));
        let tiny = _mm256_set1_ps(super::rules::TINY_PRODUCT);
        let (mut value_not_finite, mut bound_not_finite) = (0u64, 0u64);
        let mut i = 0;
        while i < n {
            // SAFETY: `i + 8 <= n`, the length of every slice.
            let ld = |s: &[u32]| unsafe { _mm256_loadu_ps(s.as_ptr().add(i).cast::<f32>()) };
            let (xv, yv, pv) = (ld(x), ld(y), ld(p));
            let (exv, eyv) = unsafe { (_mm256_loadu_ps(ex.as_ptr().add(i)), _mm256_loadu_ps(ey.as_ptr().add(i))) };
            // ulp(p).
            let spacing = _mm256_max_ps(_mm256_mul_ps(_mm256_and_ps(pv, exponent), epsilon), smallest);
            let ulp = _mm256_andnot_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(pv, zero), spacing);
            let bounded = _mm256_or_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(exv, zero), _mm256_cmp_ps::<_CMP_GT_OQ>(eyv, zero));
            let (prop, exact) = match op {
                Arith::Add | Arith::Sub => {
                    let yv = if op == Arith::Sub { _mm256_xor_ps(yv, sign) } else { yv };
                    // sum_is_exact: TwoSum's error is zero.
                    let bb = _mm256_sub_ps(pv, xv);
                    let err = _mm256_add_ps(_mm256_sub_ps(xv, _mm256_sub_ps(pv, bb)), _mm256_sub_ps(yv, bb));
                    (_mm256_add_ps(exv, eyv), _mm256_cmp_ps::<_CMP_EQ_OQ>(err, zero))
                }
                Arith::Mul => {
                    let (ax, ay) = (_mm256_andnot_ps(sign, xv), _mm256_andnot_ps(sign, yv));
                    let prop = _mm256_add_ps(
                        _mm256_add_ps(_mm256_mul_ps(ay, exv), _mm256_mul_ps(ax, eyv)),
                        _mm256_mul_ps(exv, eyv),
                    );
                    // product_is_exact::<true>.
                    let resid = _mm256_fmsub_ps(xv, yv, pv);
                    let fits = _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_EQ_OQ>(resid, zero),
                        _mm256_cmp_ps::<_CMP_GE_OQ>(_mm256_andnot_ps(sign, pv), tiny),
                    );
                    let by_zero =
                        _mm256_or_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(xv, zero), _mm256_cmp_ps::<_CMP_EQ_OQ>(yv, zero));
                    (prop, _mm256_or_ps(by_zero, fits))
                }
            };
            // inexact = !exact | bounded: the rounding counts.
            let own = _mm256_and_ps(
                ulp,
                _mm256_or_ps(_mm256_andnot_ps(exact, _mm256_castsi256_ps(_mm256_set1_epi32(-1))), bounded),
            );
            // SAFETY: as the loads.
            let bound = _mm256_add_ps(prop, own);
            unsafe { _mm256_storeu_ps(ob.as_mut_ptr().add(i), bound) };
            let inf = |v: __m256| {
                _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                    _mm256_castps_si256(_mm256_and_ps(v, exponent)),
                    _mm256_castps_si256(exponent),
                ))
            };
            let shift = i % LANES;
            value_not_finite |= u64::from(_mm256_movemask_ps(inf(pv)) as u32) << shift;
            bound_not_finite |= u64::from(_mm256_movemask_ps(inf(bound)) as u32) << shift;
            i += 8;
        }
        (value_not_finite, bound_not_finite)
    }
}

/// Whether `pred` holds at a live lane (bit `l` of `live` for lane `l`) of
/// any word of a register `n` words times lanes long. With every lane live (the
/// common case) it is one reduction, which vectorizes.
#[inline(always)]
fn any_live(n: usize, live: u64, pred: impl Fn(usize) -> bool) -> bool {
    if live == u64::MAX {
        let mut any = 0u32;
        for i in 0..n {
            any |= u32::from(pred(i));
        }
        return any != 0;
    }
    let mut m = 0u64;
    for w in (0..n).step_by(LANES) {
        for l in 0..LANES {
            m |= u64::from(pred(w + l)) << l;
        }
    }
    m & live != 0
}

/// Whether every element has an operand with a nonzero bound.
#[inline(always)]
fn all_bounded(ex: &[f32], ey: &[f32]) -> bool {
    let mut none = 0u32;
    for (a, b) in ex.iter().zip(ey) {
        none |= u32::from(*a == 0.0 && *b == 0.0);
    }
    none == 0
}

#[inline(always)]
fn kernel<const FMA: bool>(
    words: &[u32],
    bounds: &mut [f32],
    inst: &Inst,
    live: u64,
    finite: bool,
    profile: Profile,
) -> Outcome {
    let n = inst.words as usize * LANES;
    let at = inst.dst as usize * LANES;
    let out = &words[at..at + n];
    let (ob, regs) = Regs::split(bounds, inst.dst, inst.words);
    let v = |off: u32| &words[off as usize * LANES..off as usize * LANES + n];
    let e = |off: u32| regs.get(off, n);
    // Results that are not finite leave the bounded state (the general path says so).
    if finite && any_live(n, live, |i| !f(out[i]).is_finite()) {
        return Outcome::General;
    }
    match inst.fast {
        Fast::FAdd(l, r) | Fast::FSub(l, r) => {
            let sub = matches!(inst.fast, Fast::FSub(..));
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            // Where every lane has a bounded operand, exactness needs no test.
            if all_bounded(ex, ey) {
                for i in 0..n {
                    ob[i] = rules::add_bound_inexact(f(out[i]), ex[i], ey[i]);
                }
            } else {
                for i in 0..n {
                    ob[i] = rules::add_bound(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i], sub);
                }
            }
        }
        Fast::FMul(l, r) => {
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            if all_bounded(ex, ey) {
                for i in 0..n {
                    ob[i] = rules::mul_bound_inexact(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i]);
                }
            } else {
                for i in 0..n {
                    ob[i] = rules::mul_bound::<FMA>(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i]);
                }
            }
        }
        Fast::FDiv(l, r) => {
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            if any_live(n, live, |i| f(y[i]) == 0.0 || (ex[i] > 0.0 || ey[i] > 0.0) && f(y[i]).abs() <= ey[i]) {
                return Outcome::General;
            }
            for i in 0..n {
                ob[i] = rules::div_bound(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i], profile);
            }
        }
        Fast::FLt(l, r) | Fast::FLe(l, r) | Fast::FGt(l, r) | Fast::FGe(l, r) => {
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            if any_live(n, live, |i| rules::comparison_near(f(x[i]), f(y[i]), ex[i], ey[i])) {
                return Outcome::General;
            }
            ob.fill(0.0);
        }
        Fast::Mix(x, y, t) => {
            let (xs, ys, ts, ex, ey, et) = (v(x), v(y), v(t), e(x), e(y), e(t));
            for i in 0..n {
                ob[i] = rules::mix_bound(f(xs[i]), f(ys[i]), f(ts[i]), ex[i], ey[i], et[i]);
            }
        }
        Fast::Select(fl, tr, c) => {
            let (c, ef, et) = (v(c), e(fl), e(tr));
            for i in 0..n {
                ob[i] = if c[i] != 0 { et[i] } else { ef[i] };
            }
        }
        Fast::SelectAll(fl, tr, c) => {
            let (c, ef, et) = (&words[c as usize * LANES..c as usize * LANES + LANES], e(fl), e(tr));
            for i in 0..n {
                ob[i] = if c[i % LANES] != 0 { et[i] } else { ef[i] };
            }
        }
        Fast::Floor(x) => {
            let (xs, ex) = (v(x), e(x));
            // From 2^23 on every f32 is an integer, and floor the identity.
            let big = |i: usize| f(xs[i]).abs() >= 8_388_608.0 && f(xs[i]).abs() - ex[i] >= 8_388_608.0;
            if any_live(n, live, |i| !big(i) && straddles_integer(f(xs[i]), ex[i])) {
                return Outcome::General;
            }
            for i in 0..n {
                ob[i] = if big(i) { ex[i] } else { 0.0 };
            }
        }
        Fast::Fract(x) => {
            let (xs, ex) = (v(x), e(x));
            if any_live(n, live, |i| straddles_integer(f(xs[i]), ex[i])) {
                return Outcome::General;
            }
            for i in 0..n {
                ob[i] = rules::fract_bound(f(xs[i]), f(out[i]), ex[i]);
            }
        }
        Fast::FMin(l, r) | Fast::FMax(l, r) => {
            let pick = if matches!(inst.fast, Fast::FMin(..)) { f32::min } else { f32::max };
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            for i in 0..n {
                ob[i] = rules::min_max_bound(pick, f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i]);
            }
        }
        Fast::FClamp(x, lo, hi) => {
            let (xs, los, his, ex, elo, ehi) = (v(x), v(lo), v(hi), e(x), e(lo), e(hi));
            for i in 0..n {
                ob[i] = rules::clamp_bound(f(xs[i]), ex[i], (f(los[i]), elo[i]), (f(his[i]), ehi[i]), f(out[i]));
            }
        }
        Fast::Neg(x) | Fast::Abs(x) => ob.copy_from_slice(e(x)),
        Fast::IntToFloat(_) | Fast::UintToFloat(_) => ob.fill(0.0),
        Fast::FloatToInt(x) | Fast::FloatToUint(x) => {
            let (xs, ex) = (v(x), e(x));
            if any_live(n, live, |i| rules::conversion_jumps(f(xs[i]), ex[i])) {
                return Outcome::General;
            }
            ob.fill(0.0);
        }
        Fast::Swizzle(src, pattern, len) => {
            for (k, &c) in pattern[..len as usize].iter().enumerate() {
                ob[k * LANES..(k + 1) * LANES].copy_from_slice(regs.get(src + u32::from(c), LANES));
            }
        }
        Fast::Splat(src) => {
            let s = regs.get(src, LANES);
            for chunk in ob.chunks_exact_mut(LANES) {
                chunk.copy_from_slice(s);
            }
        }
        Fast::Compose2(a, b) => {
            ob[..LANES].copy_from_slice(regs.get(a, LANES));
            ob[LANES..].copy_from_slice(regs.get(b, LANES));
        }
        Fast::Compose3(a, b, c) => {
            ob[..LANES].copy_from_slice(regs.get(a, LANES));
            ob[LANES..2 * LANES].copy_from_slice(regs.get(b, LANES));
            ob[2 * LANES..].copy_from_slice(regs.get(c, LANES));
        }
        Fast::Compose4(a, b, c, d) => {
            ob[..LANES].copy_from_slice(regs.get(a, LANES));
            ob[LANES..2 * LANES].copy_from_slice(regs.get(b, LANES));
            ob[2 * LANES..3 * LANES].copy_from_slice(regs.get(c, LANES));
            ob[3 * LANES..].copy_from_slice(regs.get(d, LANES));
        }
        _ => return Outcome::General,
    }
    // A new bound that is not finite takes the lane out (the general rules name it).
    // Moves, selections and exact results keep or zero their operands' bounds, which were checked.
    let formula = matches!(
        inst.fast,
        Fast::FAdd(..)
            | Fast::FSub(..)
            | Fast::FMul(..)
            | Fast::FDiv(..)
            | Fast::Mix(..)
            | Fast::Fract(..)
            | Fast::FMin(..)
            | Fast::FMax(..)
            | Fast::FClamp(..)
    );
    if formula && any_live(n, live, |i| !ob[i].is_finite()) {
        return Outcome::General;
    }
    Outcome::Done
}
