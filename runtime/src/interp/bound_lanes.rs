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

/// Writes the bounds of `inst`'s result (already in `words`) from its
/// operands' bounds, where its fast form has a lane loop and no live lane in
/// `live` leaves the bounded state; `finite` asks for the result's finiteness
/// to be checked.
pub(super) fn fast_bounds(
    words: &[u32],
    bounds: &mut [f32],
    inst: &Inst,
    live: u64,
    finite: bool,
    profile: Profile,
) -> Outcome {
    if !ENABLED.load(std::sync::atomic::Ordering::Relaxed) {
        return Outcome::General;
    }
    #[cfg(target_arch = "x86_64")]
    if super::lanes::simd_enabled() && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, as just checked.
        #[allow(unsafe_code)]
        unsafe {
            return fast_bounds_avx2(words, bounds, inst, live, finite, profile);
        }
    }
    kernel(words, bounds, inst, live, finite, profile)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fast_bounds_avx2(words: &[u32], bounds: &mut [f32], inst: &Inst, live: u64, finite: bool, p: Profile) -> Outcome {
    kernel(words, bounds, inst, live, finite, p)
}

/// The lanes (bit `l` for lane `l`) of a register where `pred` holds, over all its words.
#[inline(always)]
fn lanes_where(n: usize, pred: impl Fn(usize) -> bool) -> u64 {
    let mut m = 0u64;
    for w in (0..n).step_by(LANES) {
        for l in 0..LANES {
            m |= u64::from(pred(w + l)) << l;
        }
    }
    m
}

#[inline(always)]
fn kernel(words: &[u32], bounds: &mut [f32], inst: &Inst, live: u64, finite: bool, profile: Profile) -> Outcome {
    let n = inst.words as usize * LANES;
    let at = inst.dst as usize * LANES;
    let out = &words[at..at + n];
    let (ob, regs) = Regs::split(bounds, inst.dst, inst.words);
    let v = |off: u32| &words[off as usize * LANES..off as usize * LANES + n];
    let e = |off: u32| regs.get(off, n);
    // Results that are not finite leave the bounded state (the general path says so).
    if finite && lanes_where(n, |i| !f(out[i]).is_finite()) & live != 0 {
        return Outcome::General;
    }
    match inst.fast {
        Fast::FAdd(l, r) | Fast::FSub(l, r) => {
            let sub = matches!(inst.fast, Fast::FSub(..));
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            for i in 0..n {
                ob[i] = rules::add_bound(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i], sub);
            }
        }
        Fast::FMul(l, r) => {
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            for i in 0..n {
                ob[i] = rules::mul_bound(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i]);
            }
        }
        Fast::FDiv(l, r) => {
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            if lanes_where(n, |i| f(y[i]) == 0.0 || (ex[i] > 0.0 || ey[i] > 0.0) && f(y[i]).abs() <= ey[i]) & live != 0
            {
                return Outcome::General;
            }
            for i in 0..n {
                ob[i] = rules::div_bound(f(x[i]), f(y[i]), f(out[i]), ex[i], ey[i], profile);
            }
        }
        Fast::FLt(l, r) | Fast::FLe(l, r) | Fast::FGt(l, r) | Fast::FGe(l, r) => {
            let (x, y, ex, ey) = (v(l), v(r), e(l), e(r));
            if lanes_where(n, |i| rules::comparison_near(f(x[i]), f(y[i]), ex[i], ey[i])) & live != 0 {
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
            if lanes_where(n, |i| !big(i) && straddles_integer(f(xs[i]), ex[i])) & live != 0 {
                return Outcome::General;
            }
            for i in 0..n {
                ob[i] = if big(i) { ex[i] } else { 0.0 };
            }
        }
        Fast::Fract(x) => {
            let (xs, ex) = (v(x), e(x));
            if lanes_where(n, |i| straddles_integer(f(xs[i]), ex[i])) & live != 0 {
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
            if lanes_where(n, |i| rules::conversion_jumps(f(xs[i]), ex[i])) & live != 0 {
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
    Outcome::Done
}
