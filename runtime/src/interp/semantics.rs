//! What every operation means, word by word over a batch: conversions,
//! integer division, binary operators, intrinsics and texture queries. The
//! fast forms in `lanes` must agree with these definitions to the bit.

use super::LANES;
use crate::texture::Texture;
use patina_compiler::consteval::{float_to_int, float_to_uint};
use patina_compiler::intrinsics::Intrinsic;
use patina_compiler::tir::{BinaryOp, Module, Scalar, Type, TypeId};

/// The float a word holds.
#[inline]
pub(super) fn f(x: u32) -> f32 {
    f32::from_bits(x)
}

/// The word that holds a float.
#[inline]
pub(super) fn b(x: f32) -> u32 {
    x.to_bits()
}

/// The scalar of a scalar or vector type (float for any other type).
#[inline]
pub(super) fn scalar_of(module: &Module, t: TypeId) -> Scalar {
    module.ty(t).scalar().unwrap_or(Scalar::Float)
}

/// The length of an indexable type and the type of its elements.
pub(super) fn index_info(module: &Module, ty: TypeId) -> (u32, TypeId) {
    let find = |t: Type| module.types.iter().find(|(_, x)| **x == t).map_or(ty, |(h, _)| h);
    match module.ty(ty) {
        Type::Array { base, len } => (len, base),
        Type::Vector { size, scalar } => (u32::from(size), find(Type::Scalar(scalar))),
        Type::Matrix { size } => (u32::from(size), find(Type::Vector { size, scalar: Scalar::Float })),
        _ => (1, ty),
    }
}

/// Clamps an index into `0..len`, as every backend does.
#[inline]
pub(super) fn clamp_index(raw: u32, signed: bool, len: u32) -> u32 {
    let hi = len.saturating_sub(1);
    if signed {
        (raw as i32).clamp(0, hi as i32) as u32
    } else {
        raw.min(hi)
    }
}

/// Converts one word between scalar types; float to integer saturates and NaN becomes 0.
#[inline]
pub fn convert(x: u32, from: Scalar, to: Scalar) -> u32 {
    match (from, to) {
        (a, b) if a == b => x,
        (Scalar::Bool, Scalar::Float) => b(if x != 0 { 1.0 } else { 0.0 }),
        (Scalar::Bool, _) => u32::from(x != 0),
        (_, Scalar::Bool) => u32::from(if from == Scalar::Float { f(x) != 0.0 } else { x != 0 }),
        (Scalar::Int, Scalar::Float) => b(x as i32 as f32),
        (Scalar::Uint, Scalar::Float) => b(x as f32),
        (Scalar::Float, Scalar::Int) => float_to_int(f(x)) as u32,
        (Scalar::Float, Scalar::Uint) => float_to_uint(f(x)),
        // int <-> uint keeps the bits.
        _ => x,
    }
}

#[inline]
pub(super) fn int_div(a: u32, d: u32, signed: bool) -> u32 {
    if signed {
        let (a, d) = (a as i32, d as i32);
        if d == 0 || (a == i32::MIN && d == -1) {
            a as u32
        } else {
            (a / d) as u32
        }
    } else {
        a.checked_div(d).unwrap_or(a)
    }
}

// Division of 32-bit integers through f64, which vectorizes where integer
// division does not. It is exact: the quotient of integers below 2^32 in
// magnitude lies at least 1/|d| from the next integer when it is not one
// itself, more than the f64 spacing there, so truncation gives the integer
// quotient. A test checks these against `int_div` and `int_rem`.

/// [`int_div`] for `int`, branch-free.
#[inline(always)]
pub(super) fn sdiv_lane(a: u32, d: u32) -> u32 {
    let (ai, di) = (a as i32, d as i32);
    let q = (f64::from(ai) / f64::from(di)) as i32 as u32;
    let special = di == 0 || (ai == i32::MIN && di == -1);
    if special {
        a
    } else {
        q
    }
}

/// All ones where [`int_rem`] for `int` is `a - (a / d) * d`, zero where it is 0.
#[inline(always)]
pub(super) fn rem_mask(a: u32, d: u32) -> u32 {
    let special = d == 0 || (a as i32 == i32::MIN && d as i32 == -1);
    0u32.wrapping_sub(u32::from(!special))
}

/// [`int_div`] for `uint`, branch-free.
#[inline(always)]
pub(super) fn udiv_lane(a: u32, d: u32) -> u32 {
    let q = (f64::from(a) / f64::from(d)) as u32;
    if d == 0 {
        a
    } else {
        q
    }
}

#[inline]
fn int_rem(a: u32, d: u32, signed: bool) -> u32 {
    if signed {
        let (a, d) = (a as i32, d as i32);
        if d == 0 || (a == i32::MIN && d == -1) {
            0
        } else {
            (a % d) as u32
        }
    } else if d == 0 {
        0
    } else {
        a % d
    }
}

pub(super) fn binary(module: &Module, op: BinaryOp, lt: TypeId, rt: TypeId, l: &[u32], r: &[u32], out: &mut [u32]) {
    let (ltype, rtype) = (module.ty(lt), module.ty(rt));
    // Matrix products.
    match (op, ltype, rtype) {
        (BinaryOp::Mul, Type::Matrix { size }, Type::Matrix { .. }) => {
            let n = size as usize;
            for c in 0..n {
                for row in 0..n {
                    for lane in 0..LANES {
                        let mut acc = 0.0f32;
                        for k in 0..n {
                            acc += f(l[(k * n + row) * LANES + lane]) * f(r[(c * n + k) * LANES + lane]);
                        }
                        out[(c * n + row) * LANES + lane] = b(acc);
                    }
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Matrix { size }, Type::Vector { .. }) => {
            let n = size as usize;
            for row in 0..n {
                for lane in 0..LANES {
                    let mut acc = 0.0f32;
                    for k in 0..n {
                        acc += f(l[(k * n + row) * LANES + lane]) * f(r[k * LANES + lane]);
                    }
                    out[row * LANES + lane] = b(acc);
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Vector { .. }, Type::Matrix { size }) => {
            let n = size as usize;
            for c in 0..n {
                for lane in 0..LANES {
                    let mut acc = 0.0f32;
                    for k in 0..n {
                        acc += f(l[k * LANES + lane]) * f(r[(c * n + k) * LANES + lane]);
                    }
                    out[c * LANES + lane] = b(acc);
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Matrix { .. }, Type::Scalar(_)) => {
            for (w, o) in out.chunks_mut(LANES).enumerate() {
                for lane in 0..LANES {
                    o[lane] = b(f(l[w * LANES + lane]) * f(r[lane]));
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Scalar(_), Type::Matrix { .. }) => {
            for (w, o) in out.chunks_mut(LANES).enumerate() {
                for lane in 0..LANES {
                    o[lane] = b(f(l[lane]) * f(r[w * LANES + lane]));
                }
            }
            return;
        }
        _ => {}
    }
    let s = ltype.scalar().unwrap_or(Scalar::Float);
    macro_rules! each {
        ($x:ident, $y:ident => $e:expr) => {
            for ((o, &$x), &$y) in out.iter_mut().zip(l).zip(r) {
                *o = $e;
            }
        };
    }
    use BinaryOp as B;
    match (op, s) {
        (B::Add, Scalar::Float) => each!(x, y => b(f(x) + f(y))),
        (B::Sub, Scalar::Float) => each!(x, y => b(f(x) - f(y))),
        (B::Mul, Scalar::Float) => each!(x, y => b(f(x) * f(y))),
        (B::Div, Scalar::Float) => each!(x, y => b(f(x) / f(y))),
        (B::Rem, Scalar::Float) => each!(x, y => b(patina_compiler::consteval::float_rem(f(x), f(y)))),
        (B::Add, _) => each!(x, y => x.wrapping_add(y)),
        (B::Sub, _) => each!(x, y => x.wrapping_sub(y)),
        (B::Mul, _) => each!(x, y => x.wrapping_mul(y)),
        (B::Div, Scalar::Int) => each!(x, y => int_div(x, y, true)),
        (B::Div, _) => each!(x, y => int_div(x, y, false)),
        (B::Rem, Scalar::Int) => each!(x, y => int_rem(x, y, true)),
        (B::Rem, _) => each!(x, y => int_rem(x, y, false)),
        (B::Eq, Scalar::Float) => each!(x, y => u32::from(f(x) == f(y))),
        (B::Ne, Scalar::Float) => each!(x, y => u32::from(f(x) != f(y))),
        (B::Lt, Scalar::Float) => each!(x, y => u32::from(f(x) < f(y))),
        (B::Le, Scalar::Float) => each!(x, y => u32::from(f(x) <= f(y))),
        (B::Gt, Scalar::Float) => each!(x, y => u32::from(f(x) > f(y))),
        (B::Ge, Scalar::Float) => each!(x, y => u32::from(f(x) >= f(y))),
        (B::Eq, _) => each!(x, y => u32::from(x == y)),
        (B::Ne, _) => each!(x, y => u32::from(x != y)),
        (B::Lt, Scalar::Int) => each!(x, y => u32::from((x as i32) < (y as i32))),
        (B::Le, Scalar::Int) => each!(x, y => u32::from((x as i32) <= (y as i32))),
        (B::Gt, Scalar::Int) => each!(x, y => u32::from((x as i32) > (y as i32))),
        (B::Ge, Scalar::Int) => each!(x, y => u32::from((x as i32) >= (y as i32))),
        (B::Lt, _) => each!(x, y => u32::from(x < y)),
        (B::Le, _) => each!(x, y => u32::from(x <= y)),
        (B::Gt, _) => each!(x, y => u32::from(x > y)),
        (B::Ge, _) => each!(x, y => u32::from(x >= y)),
        (B::And | B::BitAnd, _) => each!(x, y => x & y),
        (B::Or | B::BitOr, _) => each!(x, y => x | y),
        (B::BitXor, _) => each!(x, y => x ^ y),
        (B::Shl, _) => each!(x, y => x.wrapping_shl(y & 31)),
        (B::Shr, Scalar::Int) => each!(x, y => ((x as i32) >> (y & 31)) as u32),
        (B::Shr, _) => each!(x, y => x >> (y & 31)),
    }
}

pub(super) fn intrinsic(module: &Module, fun: Intrinsic, types: &[TypeId], a: &[&[u32]], ret: TypeId, out: &mut [u32]) {
    // Component-wise intrinsics see arguments of one shape: the checker has widened
    // scalars that apply to every component (`mix(v, w, t)`, `clamp(v, lo, hi)`) with splats.
    let s0 = types.first().map_or(Scalar::Float, |t| scalar_of(module, *t));
    let comps = |t: TypeId| module.ty(t).components().unwrap_or(1) as usize;
    macro_rules! map1 {
        ($x:ident => $e:expr) => {
            for (o, &w) in out.iter_mut().zip(a[0]) {
                let $x = f(w);
                *o = b($e);
            }
        };
    }
    macro_rules! map2 {
        ($x:ident, $y:ident => $e:expr) => {
            for ((o, &w), &v) in out.iter_mut().zip(a[0]).zip(a[1]) {
                let ($x, $y) = (f(w), f(v));
                *o = b($e);
            }
        };
    }
    macro_rules! map3 {
        ($x:ident, $y:ident, $z:ident => $e:expr) => {
            for (((o, &w), &v), &u) in out.iter_mut().zip(a[0]).zip(a[1]).zip(a[2]) {
                let ($x, $y, $z) = (f(w), f(v), f(u));
                *o = b($e);
            }
        };
    }
    // Reductions over the components of vector arguments.
    // Summed in component order from the first product, as `dot_lanes` does.
    let dot_lane = |x: &[u32], y: &[u32], n: usize, lane: usize| -> f32 {
        (1..n).fold(f(x[lane]) * f(y[lane]), |acc, k| acc + f(x[k * LANES + lane]) * f(y[k * LANES + lane]))
    };
    match fun {
        Intrinsic::Sin => map1!(x => libm::sinf(x)),
        Intrinsic::Cos => map1!(x => libm::cosf(x)),
        Intrinsic::Tan => map1!(x => libm::tanf(x)),
        Intrinsic::Asin => map1!(x => libm::asinf(x)),
        Intrinsic::Acos => map1!(x => libm::acosf(x)),
        Intrinsic::Atan => map1!(x => libm::atanf(x)),
        Intrinsic::Atan2 => map2!(y, x => libm::atan2f(y, x)),
        Intrinsic::Sinh => map1!(x => libm::sinhf(x)),
        Intrinsic::Cosh => map1!(x => libm::coshf(x)),
        Intrinsic::Tanh => map1!(x => libm::tanhf(x)),
        Intrinsic::Pow => map2!(x, y => libm::powf(x, y)),
        Intrinsic::Exp => map1!(x => libm::expf(x)),
        Intrinsic::Exp2 => map1!(x => libm::exp2f(x)),
        Intrinsic::Log => map1!(x => libm::logf(x)),
        Intrinsic::Log2 => map1!(x => libm::log2f(x)),
        // Square roots are correctly rounded everywhere; `f32::sqrt` vectorizes, as in the fast path.
        Intrinsic::Sqrt => map1!(x => x.sqrt()),
        Intrinsic::InverseSqrt => map1!(x => 1.0 / libm::sqrtf(x)),
        Intrinsic::Floor => map1!(x => libm::floorf(x)),
        Intrinsic::Ceil => map1!(x => libm::ceilf(x)),
        Intrinsic::Round => map1!(x => x.round_ties_even()),
        Intrinsic::Fract => map1!(x => x - libm::floorf(x)),
        Intrinsic::Trunc => map1!(x => libm::truncf(x)),
        Intrinsic::Saturate => map1!(x => x.clamp(0.0, 1.0)),
        Intrinsic::Radians => map1!(x => x * (std::f32::consts::PI / 180.0)),
        Intrinsic::Degrees => map1!(x => x * (180.0 / std::f32::consts::PI)),
        Intrinsic::Mix => map3!(x, y, t => x * (1.0 - t) + y * t),
        Intrinsic::Step => map2!(edge, x => if edge <= x { 1.0 } else { 0.0 }),
        Intrinsic::Smoothstep => map3!(lo, hi, x => {
            let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        }),
        Intrinsic::Fma => map3!(x, y, z => libm::fmaf(x, y, z)),
        Intrinsic::Abs => match s0 {
            Scalar::Float => map1!(x => x.abs()),
            Scalar::Int => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = (w as i32).wrapping_abs() as u32),
            _ => out.copy_from_slice(a[0]),
        },
        Intrinsic::Sign => match s0 {
            Scalar::Float => map1!(x => if x > 0.0 { 1.0 } else if x < 0.0 { -1.0 } else { 0.0 }),
            _ => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = (w as i32).signum() as u32),
        },
        Intrinsic::Min | Intrinsic::Max | Intrinsic::Clamp => {
            let is_min = fun == Intrinsic::Min;
            for (i, o) in out.iter_mut().enumerate() {
                let x = a[0][i];
                let pick = |p: u32, q: u32, want_min: bool| -> u32 {
                    let less = match s0 {
                        Scalar::Float => f(p) < f(q),
                        Scalar::Int => (p as i32) < (q as i32),
                        _ => p < q,
                    };
                    if less == want_min {
                        p
                    } else {
                        q
                    }
                };
                *o = match fun {
                    Intrinsic::Clamp => pick(pick(x, a[1][i], false), a[2][i], true),
                    _ => pick(x, a[1][i], is_min),
                };
            }
            if s0 == Scalar::Float && fun != Intrinsic::Clamp {
                // IEEE minNum/maxNum: a NaN operand yields the other operand.
                for (i, o) in out.iter_mut().enumerate() {
                    let (x, y) = (f(a[0][i]), f(a[1][i]));
                    *o = b(if is_min { x.min(y) } else { x.max(y) });
                }
            }
        }
        Intrinsic::Length | Intrinsic::Distance | Intrinsic::Dot => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let v = match fun {
                    Intrinsic::Dot if s0 != Scalar::Float => {
                        let mut acc = 0u32;
                        for k in 0..n {
                            acc = acc.wrapping_add(a[0][k * LANES + lane].wrapping_mul(a[1][k * LANES + lane]));
                        }
                        out[lane] = acc;
                        continue;
                    }
                    Intrinsic::Dot => dot_lane(a[0], a[1], n, lane),
                    Intrinsic::Length => dot_lane(a[0], a[0], n, lane).sqrt(),
                    _ => {
                        let d: f32 = (0..n)
                            .map(|k| {
                                let t = f(a[0][k * LANES + lane]) - f(a[1][k * LANES + lane]);
                                t * t
                            })
                            .sum();
                        libm::sqrtf(d)
                    }
                };
                out[lane] = b(v);
            }
        }
        Intrinsic::Normalize => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let len = libm::sqrtf(dot_lane(a[0], a[0], n, lane));
                for k in 0..n {
                    out[k * LANES + lane] = b(f(a[0][k * LANES + lane]) / len);
                }
            }
        }
        Intrinsic::Cross => {
            for lane in 0..LANES {
                let g = |v: &[u32], k: usize| f(v[k * LANES + lane]);
                let (x, y) = (a[0], a[1]);
                out[lane] = b(g(x, 1) * g(y, 2) - g(x, 2) * g(y, 1));
                out[LANES + lane] = b(g(x, 2) * g(y, 0) - g(x, 0) * g(y, 2));
                out[2 * LANES + lane] = b(g(x, 0) * g(y, 1) - g(x, 1) * g(y, 0));
            }
        }
        Intrinsic::Reflect => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let d = dot_lane(a[1], a[0], n, lane);
                for k in 0..n {
                    out[k * LANES + lane] = b(f(a[0][k * LANES + lane]) - 2.0 * d * f(a[1][k * LANES + lane]));
                }
            }
        }
        Intrinsic::Refract => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let eta = f(a[2][lane]);
                let d = dot_lane(a[1], a[0], n, lane);
                let k = 1.0 - eta * eta * (1.0 - d * d);
                for c in 0..n {
                    let v = if k < 0.0 {
                        0.0
                    } else {
                        eta * f(a[0][c * LANES + lane]) - (eta * d + libm::sqrtf(k)) * f(a[1][c * LANES + lane])
                    };
                    out[c * LANES + lane] = b(v);
                }
            }
        }
        Intrinsic::FaceForward => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let flip = dot_lane(a[2], a[1], n, lane) < 0.0;
                for c in 0..n {
                    let v = f(a[0][c * LANES + lane]);
                    out[c * LANES + lane] = b(if flip { v } else { -v });
                }
            }
        }
        Intrinsic::Determinant | Intrinsic::Transpose => {
            let size = match module.ty(types[0]) {
                Type::Matrix { size } => size as usize,
                _ => 2,
            };
            for lane in 0..LANES {
                let m = |c: usize, r: usize| f(a[0][(c * size + r) * LANES + lane]);
                if fun == Intrinsic::Transpose {
                    for c in 0..size {
                        for r in 0..size {
                            out[(c * size + r) * LANES + lane] = b(m(r, c));
                        }
                    }
                    continue;
                }
                let det = match size {
                    2 => m(0, 0) * m(1, 1) - m(1, 0) * m(0, 1),
                    3 => {
                        m(0, 0) * (m(1, 1) * m(2, 2) - m(2, 1) * m(1, 2))
                            - m(1, 0) * (m(0, 1) * m(2, 2) - m(2, 1) * m(0, 2))
                            + m(2, 0) * (m(0, 1) * m(1, 2) - m(1, 1) * m(0, 2))
                    }
                    _ => det4(&m),
                };
                out[lane] = b(det);
            }
        }
        Intrinsic::Any | Intrinsic::All => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let mut acc = fun == Intrinsic::All;
                for k in 0..n {
                    let v = a[0][k * LANES + lane] != 0;
                    acc = if fun == Intrinsic::All { acc && v } else { acc || v };
                }
                out[lane] = u32::from(acc);
            }
        }
        Intrinsic::Select => {
            let scalar_cond = comps(types[2]) == 1 && comps(ret) > 1;
            for (w, o) in out.chunks_mut(LANES).enumerate() {
                let cw = if scalar_cond { 0 } else { w };
                let (c, t, e) = (
                    &a[2][cw * LANES..(cw + 1) * LANES],
                    &a[1][w * LANES..(w + 1) * LANES],
                    &a[0][w * LANES..(w + 1) * LANES],
                );
                for l in 0..LANES {
                    // Branch-free: all ones where the condition holds.
                    let m = 0u32.wrapping_sub(u32::from(c[l] != 0));
                    o[l] = (t[l] & m) | (e[l] & !m);
                }
            }
        }
        Intrinsic::CountOneBits => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = w.count_ones()),
        Intrinsic::ReverseBits => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = w.reverse_bits()),
        Intrinsic::BitcastFloat | Intrinsic::BitcastInt | Intrinsic::BitcastUint => out.copy_from_slice(a[0]),
        Intrinsic::Dx | Intrinsic::Dy | Intrinsic::Fwidth => {
            // Fine derivatives within each 2x2 quad: lanes 4k, 4k+1 are the top row, 4k+2, 4k+3 the bottom.
            for (o_word, a_word) in out.chunks_mut(LANES).zip(a[0].chunks(LANES)) {
                for q in (0..LANES).step_by(4) {
                    let v = |i: usize| f(a_word[q + i]);
                    let dx_top = v(1) - v(0);
                    let dx_bottom = v(3) - v(2);
                    let dy_left = v(2) - v(0);
                    let dy_right = v(3) - v(1);
                    let dxs = [dx_top, dx_top, dx_bottom, dx_bottom];
                    let dys = [dy_left, dy_right, dy_left, dy_right];
                    for i in 0..4 {
                        o_word[q + i] = b(match fun {
                            Intrinsic::Dx => dxs[i],
                            Intrinsic::Dy => dys[i],
                            _ => dxs[i].abs() + dys[i].abs(),
                        });
                    }
                }
            }
        }
        // The machine evaluates these with the bound textures (`texture_op`).
        Intrinsic::TexelFetch | Intrinsic::TextureSize | Intrinsic::TextureLevels | Intrinsic::TextureLayers => {
            out.fill(0);
        }
    }
}

fn det4(m: &dyn Fn(usize, usize) -> f32) -> f32 {
    let mut det = 0.0;
    for c in 0..4 {
        let minor = |i: usize, j: usize| {
            let cols: Vec<usize> = (0..4).filter(|&x| x != c).collect();
            m(cols[i], j + 1)
        };
        let d3 = minor(0, 0) * (minor(1, 1) * minor(2, 2) - minor(2, 1) * minor(1, 2))
            - minor(1, 0) * (minor(0, 1) * minor(2, 2) - minor(2, 1) * minor(0, 2))
            + minor(2, 0) * (minor(0, 1) * minor(1, 2) - minor(1, 1) * minor(0, 2));
        let sign = if c % 2 == 0 { 1.0 } else { -1.0 };
        det += sign * m(c, 0) * d3;
    }
    det
}

/// The texture intrinsics, lane by lane: each lane's texture is the bound
/// texture its first argument names (a missing one reads as zero; renders
/// check every texture is bound before they start).
pub(super) fn texture_op(textures: &[Option<&Texture>], fun: Intrinsic, kind: Type, a: [&[u32]; 4], out: &mut [u32]) {
    use patina_compiler::tir::TextureKind;
    let (is3d, arrayed) = match kind {
        Type::Texture(TextureKind::Texture3d) => (true, false),
        Type::Texture(TextureKind::Texture2dArray | TextureKind::TextureCube) => (false, true),
        _ => (false, false),
    };
    for lane in 0..LANES {
        let tex = textures.get(a[0][lane] as usize).copied().flatten();
        let int = |k: usize, c: usize| a[k].get(c * LANES + lane).map_or(0, |w| *w as i32);
        match fun {
            Intrinsic::TexelFetch => {
                let (x, y) = (int(1, 0), int(1, 1));
                let (z, level) = if is3d {
                    (int(1, 2), int(2, 0))
                } else if arrayed {
                    (int(2, 0), int(3, 0))
                } else {
                    (0, int(2, 0))
                };
                let t = tex.map_or([0.0; 4], |t| t.fetch(level, x, y, z));
                for (c, v) in t.iter().enumerate() {
                    out[c * LANES + lane] = v.to_bits();
                }
            }
            Intrinsic::TextureSize => {
                let size = tex.map_or([0, 0, 0], |t| {
                    let l = &t.levels[int(1, 0).clamp(0, t.levels.len() as i32 - 1) as usize];
                    [l.width, l.height, l.depth]
                });
                let n = if is3d { 3 } else { 2 };
                for (c, v) in size.iter().take(n).enumerate() {
                    out[c * LANES + lane] = *v;
                }
            }
            Intrinsic::TextureLevels => out[lane] = tex.map_or(0, |t| t.levels.len() as u32),
            Intrinsic::TextureLayers => out[lane] = tex.map_or(0, Texture::depth),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorizable division lanes agree with the scalar definitions everywhere that matters.
    #[test]
    fn division_lanes_match_integer_division() {
        let mut vals: Vec<u32> = vec![0, 1, 2, 3, 7, 9, 0x7fff_ffff, 0x8000_0000, 0x8000_0001, u32::MAX, u32::MAX - 1];
        let mut x = 0x9e37_79b9u32;
        for _ in 0..4000 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            vals.push(x);
            vals.push(x >> (x & 31));
        }
        for &a in &vals {
            for &d in vals.iter().step_by(37).chain(&[0, 1, u32::MAX, 3, 0x8000_0000]) {
                assert_eq!(sdiv_lane(a, d), int_div(a, d, true), "{a} / {d} signed");
                let srem = a.wrapping_sub(sdiv_lane(a, d).wrapping_mul(d)) & rem_mask(a, d);
                assert_eq!(srem, int_rem(a, d, true), "{a} % {d} signed");
                assert_eq!(udiv_lane(a, d), int_div(a, d, false), "{a} / {d}");
                let keep = 0u32.wrapping_sub(u32::from(d != 0));
                assert_eq!(a.wrapping_sub(udiv_lane(a, d).wrapping_mul(d)) & keep, int_rem(a, d, false), "{a} % {d}");
            }
        }
    }
}
