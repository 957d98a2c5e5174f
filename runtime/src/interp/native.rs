//! Native kernels: standard-library functions the interpreter runs as Rust
//! loops over a batch instead of instruction by instruction, as OSL builds
//! its noise into its runtime.
//!
//! The Patina source stays the definition (the GPU compiles it, and the
//! bounded mode and the switch [`set_native`] run it): each kernel repeats
//! its function's operations in the same order, with the interpreter's
//! semantics for every one (`floor` from libm, saturating float-to-int, wrapping
//! integer arithmetic, clamped indices, no fused multiply-add), so its results
//! are the same bits. The tables a kernel reads (Perlin's permutation, the
//! gradients) are taken from the module's own constants, so the two cannot
//! drift apart; `tests/native.rs` checks every kernel against the interpreted
//! function over millions of random inputs.
//!
//! A call is given to a kernel when the callee is the standard library's
//! function of that name and signature, in the plain (not bounded) mode; the
//! inliner leaves such calls in place (see [`keeps_call`]).

use super::LANES;
use patina_compiler::consteval::float_to_int;
use patina_compiler::tir::{ConstValue, Function, Module, Scalar, Type};
use std::sync::atomic::{AtomicBool, Ordering};

static NATIVE: AtomicBool = AtomicBool::new(true);

/// Whether programs compiled from now on run the standard library's hot
/// functions as native kernels (on by default). Both ways give the same bits:
/// this switch is for tests and measurements.
pub fn set_native(enabled: bool) {
    NATIVE.store(enabled, Ordering::Relaxed);
}

/// Whether [`set_native`] leaves native kernels on.
pub(super) fn native_enabled() -> bool {
    NATIVE.load(Ordering::Relaxed)
}

/// A function with a native kernel, and the tables it reads.
#[derive(Debug, Clone)]
pub(crate) enum Kernel {
    /// `noise::perlin(q: vec3) -> float`.
    Perlin3(Box<PerlinTables>),
    /// `noise::fbm(p: vec3, octaves: int, lacunarity: float, gain: float) -> float`.
    Fbm3(Box<PerlinTables>),
    /// `noise::simplex(p: vec3) -> float`.
    Simplex3(Box<PerlinTables>),
    /// `cellular::worley(p: vec3, metric: int, jitter: float) -> Cells3`, for
    /// batches whose every lane asks for the Euclidean metric (the others run
    /// the Patina function).
    Worley3,
}

/// Perlin's permutation (512 entries) and gradient components (16 each), as the module defines them.
#[derive(Debug, Clone)]
pub(crate) struct PerlinTables {
    perm: [i32; 512],
    grad: [[f32; 16]; 3],
}

/// The kernel for `f`, if it is a standard-library function that has one.
pub(crate) fn kernel_for(module: &Module, f: &Function) -> Option<Kernel> {
    let vec3 = Type::Vector { size: 3, scalar: Scalar::Float };
    let params: Vec<Type> = f.params.iter().map(|p| module.ty(f.locals[*p].ty)).collect();
    let (float, int) = (Type::Scalar(Scalar::Float), Type::Scalar(Scalar::Int));
    if f.module == "std::cellular" && f.name == "worley" && params == [vec3, int, float] {
        // The result is `Cells3`: f1, f2, id, point.
        let Type::Struct(st) = module.ty(f.ret) else { return None };
        let fields: Vec<(String, Type)> =
            module.structs[st].fields.iter().map(|fd| (fd.name.clone(), module.ty(fd.ty))).collect();
        let want = [("f1", float), ("f2", float), ("id", Type::Scalar(Scalar::Uint)), ("point", vec3)];
        let same = fields.len() == 4 && fields.iter().zip(want).all(|((n, t), (wn, wt))| n == wn && *t == wt);
        return same.then_some(Kernel::Worley3);
    }
    if f.module != "std::noise" || module.ty(f.ret) != Type::Scalar(Scalar::Float) {
        return None;
    }
    let make: fn(Box<PerlinTables>) -> Kernel = match (f.name.as_str(), &params[..]) {
        ("perlin", [p]) if *p == vec3 => Kernel::Perlin3,
        ("simplex", [p]) if *p == vec3 => Kernel::Simplex3,
        ("fbm", [p, o, l, g]) if *p == vec3 && *o == int && *l == float && *g == float => Kernel::Fbm3,
        _ => return None,
    };
    let table = |name: &str| {
        module.consts.iter().find(|(_, c)| c.module == "std::noise" && c.name == name).map(|(_, c)| &c.value)
    };
    let ints = |v: &ConstValue| -> Option<Vec<i32>> {
        let ConstValue::Composite(_, parts) = v else { return None };
        parts.iter().map(|p| if let ConstValue::Int(i) = p { Some(*i) } else { None }).collect()
    };
    let floats = |v: &ConstValue| -> Option<Vec<f32>> {
        let ConstValue::Composite(_, parts) = v else { return None };
        parts.iter().map(|p| if let ConstValue::Float(x) = p { Some(*x) } else { None }).collect()
    };
    let perm: [i32; 512] = ints(table("PERM")?)?.try_into().ok()?;
    let gx: [f32; 16] = floats(table("GRAD_X")?)?.try_into().ok()?;
    let gy: [f32; 16] = floats(table("GRAD_Y")?)?.try_into().ok()?;
    let gz: [f32; 16] = floats(table("GRAD_Z")?)?.try_into().ok()?;
    Some(make(Box::new(PerlinTables { perm, grad: [gx, gy, gz] })))
}

/// Whether the inliner should leave calls to `f` in place for a kernel.
pub(crate) fn keeps_call(module: &Module, f: &Function) -> bool {
    native_enabled() && kernel_for(module, f).is_some()
}

impl Kernel {
    /// Whether this kernel computes a call with these arguments (`false`: run
    /// the Patina function instead).
    pub(super) fn takes(&self, args: &[&[u32]]) -> bool {
        match (self, args) {
            (Kernel::Worley3, [_, metric, _]) => metric.iter().take(LANES).all(|&m| m == 0),
            _ => true,
        }
    }

    /// Runs the kernel over a batch: `args` are the arguments' words (each
    /// `words x LANES`, structure of arrays), `out` the result's. Calls always
    /// fill whole batches (registers hold [`LANES`] entries per word).
    pub(super) fn run(&self, args: &[&[u32]], out: &mut [u32]) {
        // Word `w` of an argument as the floats of every lane.
        let comp = |a: &[u32], w: usize| -> [f32; LANES] { std::array::from_fn(|l| f32::from_bits(a[w * LANES + l])) };
        let write = |out: &mut [u32], r: [f32; LANES]| {
            for (o, v) in out.iter_mut().zip(r) {
                *o = v.to_bits();
            }
        };
        match (self, args) {
            (Kernel::Perlin3(t), [q]) => {
                let mut r = [0f32; LANES];
                perlin3_batch(t, &comp(q, 0), &comp(q, 1), &comp(q, 2), &mut r);
                write(out, r);
            }
            (Kernel::Simplex3(t), [p]) => {
                let mut r = [0f32; LANES];
                simplex3_batch(t, &[comp(p, 0), comp(p, 1), comp(p, 2)], &mut r);
                write(out, r);
            }
            (Kernel::Fbm3(t), [p, octaves, lacunarity, gain]) => {
                let mut q = [comp(p, 0), comp(p, 1), comp(p, 2)];
                let (lac, g) = (comp(lacunarity, 0), comp(gain, 0));
                // `for i in 0..octaves max 16`: no trips for octaves <= 0, at most 16; lanes stop at their own count.
                let n: [i32; LANES] = std::array::from_fn(|l| (octaves[l] as i32).clamp(0, 16));
                let most = n.iter().copied().max().unwrap_or(0);
                let (mut sum, mut amplitude) = ([0f32; LANES], [1f32; LANES]);
                let mut noise = [0f32; LANES];
                for i in 0..most {
                    perlin3_batch(t, &q[0], &q[1], &q[2], &mut noise);
                    for l in 0..LANES {
                        if i < n[l] {
                            sum[l] += amplitude[l] * noise[l];
                            for c in &mut q {
                                c[l] *= lac[l];
                            }
                            amplitude[l] *= g[l];
                        }
                    }
                }
                write(out, sum);
            }
            (Kernel::Worley3, [p, _, jitter]) => {
                worley3_batch(&[comp(p, 0), comp(p, 1), comp(p, 2)], &comp(jitter, 0), out);
            }
            _ => {}
        }
    }
}

/// `hash::pcg(v: uint)`.
fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28).wrapping_add(4) & 31)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// `noise::simplex(p: vec3)` at one point, in the Patina source's order of operations.
fn simplex3(t: &PerlinTables, p: [f32; 3]) -> f32 {
    let f3 = 1.0f32 / 3.0;
    let g3 = 1.0f32 / 6.0;
    let s = (p[0] + p[1] + p[2]) * f3;
    let i = p.map(|c| libm::floorf(c + s));
    let u = (i[0] + i[1] + i[2]) * g3;
    let x0: [f32; 3] = std::array::from_fn(|k| p[k] - i[k] + u);
    // step(x0.yzx, x0.xyz): 1 where the edge (yzx) <= x (xyz).
    let step = |edge: f32, x: f32| if edge <= x { 1.0f32 } else { 0.0 };
    let g = [step(x0[1], x0[0]), step(x0[2], x0[1]), step(x0[0], x0[2])];
    let l = g.map(|c| 1.0 - c);
    let lzxy = [l[2], l[0], l[1]];
    let i1: [f32; 3] = std::array::from_fn(|k| g[k].min(lzxy[k]));
    let i2: [f32; 3] = std::array::from_fn(|k| g[k].max(lzxy[k]));
    let x1: [f32; 3] = std::array::from_fn(|k| x0[k] - i1[k] + g3);
    let x2: [f32; 3] = std::array::from_fn(|k| x0[k] - i2[k] + 2.0 * g3);
    let x3: [f32; 3] = std::array::from_fn(|k| x0[k] - 1.0 + 3.0 * g3);
    let c = i.map(float_to_int);
    let corner = |d: [f32; 3], c: [i32; 3]| {
        let t2 = (0.6 - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])).max(0.0);
        let h = (pcg(c[0] as u32 ^ pcg(c[1] as u32 ^ pcg(c[2] as u32))) & 15) as usize;
        let tt = t2 * t2;
        tt * tt * (t.grad[0][h] * d[0] + t.grad[1][h] * d[1] + t.grad[2][h] * d[2])
    };
    let add = |a: [i32; 3], b: [f32; 3]| -> [i32; 3] { std::array::from_fn(|k| a[k].wrapping_add(float_to_int(b[k]))) };
    32.0 * (corner(x0, c) + corner(x1, add(c, i1)) + corner(x2, add(c, i2)) + corner(x3, add(c, [1.0; 3])))
}

/// `noise::perlin(q: vec3)` over a batch, in the Patina source's order of
/// operations, each as a loop over the lanes so that it compiles to vector code (gathers for
/// the tables where the CPU has AVX2). Every table index is in range by
/// construction (at most 511), as in the Patina source.
fn perlin3_batch(t: &PerlinTables, qx: &[f32; LANES], qy: &[f32; LANES], qz: &[f32; LANES], out: &mut [f32; LANES]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::simd_enabled() && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            perlin3_batch_avx2(t, qx, qy, qz, out)
        };
        return;
    }
    perlin3_batch_portable(t, qx, qy, qz, out);
}

/// [`perlin3_batch_portable`] in AVX2, eight lanes at a time: the same
/// operations in the same order (IEEE single precision, no fused
/// multiply-add), with the tables read by gathers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
fn perlin3_batch_avx2(
    t: &PerlinTables,
    qx: &[f32; LANES],
    qy: &[f32; LANES],
    qz: &[f32; LANES],
    out: &mut [f32; LANES],
) {
    use std::arch::x86_64::*;
    let perm = t.perm.as_ptr();
    let gradients = avx2::Gradients::load(&t.grad);
    // SAFETY (every load, store and gather below): the lane offsets stay inside
    // the 64-lane arrays, and every gathered index is masked into its table.
    unsafe {
        let (one, six, fifteen, ten) =
            (_mm256_set1_ps(1.0), _mm256_set1_ps(6.0), _mm256_set1_ps(15.0), _mm256_set1_ps(10.0));
        let (m255, m511, m15) = (_mm256_set1_epi32(255), _mm256_set1_epi32(511), _mm256_set1_epi32(15));
        let to_int = |f: __m256| avx2::to_int(f);
        let fade = |t: __m256| {
            let t3 = _mm256_mul_ps(_mm256_mul_ps(t, t), t);
            let inner = _mm256_add_ps(_mm256_mul_ps(t, _mm256_sub_ps(_mm256_mul_ps(t, six), fifteen)), ten);
            _mm256_mul_ps(t3, inner)
        };
        let mix = |a: __m256, b: __m256, u: __m256| {
            _mm256_add_ps(_mm256_mul_ps(a, _mm256_sub_ps(one, u)), _mm256_mul_ps(b, u))
        };
        let gather = |idx: __m256i| _mm256_i32gather_epi32::<4>(perm, _mm256_and_si256(idx, m511));
        let grad =
            |h: __m256i, x: __m256, y: __m256, z: __m256| gradients.dot(_mm256_and_si256(gather(h), m15), x, y, z);
        let one_i = _mm256_set1_epi32(1);
        for base in (0..LANES).step_by(8) {
            let (px, py, pz) = (
                _mm256_loadu_ps(qx.as_ptr().add(base)),
                _mm256_loadu_ps(qy.as_ptr().add(base)),
                _mm256_loadu_ps(qz.as_ptr().add(base)),
            );
            let (fx, fy, fz) = (_mm256_floor_ps(px), _mm256_floor_ps(py), _mm256_floor_ps(pz));
            let bx = _mm256_and_si256(to_int(fx), m255);
            let by = _mm256_and_si256(to_int(fy), m255);
            let bz = _mm256_and_si256(to_int(fz), m255);
            let (x, y, z) = (_mm256_sub_ps(px, fx), _mm256_sub_ps(py, fy), _mm256_sub_ps(pz, fz));
            let (ux, uy, uz) = (fade(x), fade(y), fade(z));
            let a = _mm256_add_epi32(gather(bx), by);
            let aa = _mm256_add_epi32(gather(a), bz);
            let ab = _mm256_add_epi32(gather(_mm256_add_epi32(a, one_i)), bz);
            let b = _mm256_add_epi32(gather(_mm256_add_epi32(bx, one_i)), by);
            let ba = _mm256_add_epi32(gather(b), bz);
            let bb = _mm256_add_epi32(gather(_mm256_add_epi32(b, one_i)), bz);
            let (x1, y1, z1) = (_mm256_sub_ps(x, one), _mm256_sub_ps(y, one), _mm256_sub_ps(z, one));
            let near = mix(
                mix(grad(aa, x, y, z), grad(ba, x1, y, z), ux),
                mix(grad(ab, x, y1, z), grad(bb, x1, y1, z), ux),
                uy,
            );
            let (aa1, ba1, ab1, bb1) = (
                _mm256_add_epi32(aa, one_i),
                _mm256_add_epi32(ba, one_i),
                _mm256_add_epi32(ab, one_i),
                _mm256_add_epi32(bb, one_i),
            );
            let far = mix(
                mix(grad(aa1, x, y, z1), grad(ba1, x1, y, z1), ux),
                mix(grad(ab1, x, y1, z1), grad(bb1, x1, y1, z1), ux),
                uy,
            );
            _mm256_storeu_ps(out.as_mut_ptr().add(base), mix(near, far, uz));
        }
    }
}

#[inline(always)]
fn perlin3_batch_portable(
    t: &PerlinTables,
    qx: &[f32; LANES],
    qy: &[f32; LANES],
    qz: &[f32; LANES],
    out: &mut [f32; LANES],
) {
    let perm = &t.perm;
    let [gx, gy, gz] = &t.grad;
    // floor is exact: the vector rounding instruction gives libm's floorf's value.
    let floor = |q: &[f32; LANES]| -> [f32; LANES] { std::array::from_fn(|l| q[l].floor()) };
    let (fx, fy, fz) = (floor(qx), floor(qy), floor(qz));
    let cell = |f: &[f32; LANES]| -> [i32; LANES] { std::array::from_fn(|l| float_to_int(f[l]) & 255) };
    let (bx, by, bz) = (cell(&fx), cell(&fy), cell(&fz));
    let frac = |q: &[f32; LANES], f: &[f32; LANES]| -> [f32; LANES] { std::array::from_fn(|l| q[l] - f[l]) };
    let (x, y, z) = (frac(qx, &fx), frac(qy, &fy), frac(qz, &fz));
    let fade = |v: &[f32; LANES]| -> [f32; LANES] {
        std::array::from_fn(|l| {
            let t = v[l];
            t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
        })
    };
    let (ux, uy, uz) = (fade(&x), fade(&y), fade(&z));
    let look = |i: &[i32; LANES], add: i32, plus: &[i32; LANES]| -> [i32; LANES] {
        std::array::from_fn(|l| perm[(i[l].wrapping_add(add) & 511) as usize].wrapping_add(plus[l]))
    };
    let a = look(&bx, 0, &by);
    let b = look(&bx, 1, &by);
    let aa = look(&a, 0, &bz);
    let ab = look(&a, 1, &bz);
    let ba = look(&b, 0, &bz);
    let bb = look(&b, 1, &bz);
    let grad = |h: &[i32; LANES], add: i32, dx: f32, dy: f32, dz: f32| -> [f32; LANES] {
        std::array::from_fn(|l| {
            let k = (perm[(h[l].wrapping_add(add) & 511) as usize] & 15) as usize;
            gx[k] * (x[l] - dx) + gy[k] * (y[l] - dy) + gz[k] * (z[l] - dz)
        })
    };
    let mix = |a: &[f32; LANES], b: &[f32; LANES], u: &[f32; LANES]| -> [f32; LANES] {
        std::array::from_fn(|l| a[l] * (1.0 - u[l]) + b[l] * u[l])
    };
    // `x - 0.0` is `x` (also for -0.0 and NaN), so each corner's offsets are written alike.
    let near = mix(
        &mix(&grad(&aa, 0, 0.0, 0.0, 0.0), &grad(&ba, 0, 1.0, 0.0, 0.0), &ux),
        &mix(&grad(&ab, 0, 0.0, 1.0, 0.0), &grad(&bb, 0, 1.0, 1.0, 0.0), &ux),
        &uy,
    );
    let far = mix(
        &mix(&grad(&aa, 1, 0.0, 0.0, 1.0), &grad(&ba, 1, 1.0, 0.0, 1.0), &ux),
        &mix(&grad(&ab, 1, 0.0, 1.0, 1.0), &grad(&bb, 1, 1.0, 1.0, 1.0), &ux),
        &uy,
    );
    *out = mix(&near, &far, &uz);
}

/// `noise::simplex(p: vec3)` over a batch: AVX2 where the CPU has it, else [`simplex3`] per lane.
fn simplex3_batch(t: &PerlinTables, p: &[[f32; LANES]; 3], out: &mut [f32; LANES]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::simd_enabled() && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            simplex3_batch_avx2(t, p, out)
        };
        return;
    }
    for (l, o) in out.iter_mut().enumerate() {
        *o = simplex3(t, [p[0][l], p[1][l], p[2][l]]);
    }
}

/// [`simplex3`] in AVX2, eight lanes at a time, operation for operation: the
/// hashes in vector integer arithmetic (shifts per lane), the gradient tables
/// in registers, `max` and `min` with their operands placed so that a NaN
/// gives what `f32::max` and `f32::min` give.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
fn simplex3_batch_avx2(t: &PerlinTables, p: &[[f32; LANES]; 3], out: &mut [f32; LANES]) {
    use std::arch::x86_64::*;
    // SAFETY (every load and store below): the lane offsets stay inside the 64-lane arrays.
    unsafe {
        let f3 = _mm256_set1_ps(1.0f32 / 3.0);
        let g3s = 1.0f32 / 6.0;
        let (g3, g3x2, g3x3) = (_mm256_set1_ps(g3s), _mm256_set1_ps(2.0 * g3s), _mm256_set1_ps(3.0 * g3s));
        let (zero, one, six_tenths, thirty_two) =
            (_mm256_setzero_ps(), _mm256_set1_ps(1.0), _mm256_set1_ps(0.6), _mm256_set1_ps(32.0));
        let to_int = |f: __m256| avx2::to_int(f);
        let pcg = |v: __m256i| {
            let state = _mm256_add_epi32(
                _mm256_mullo_epi32(v, _mm256_set1_epi32(747_796_405)),
                _mm256_set1_epi32(2_891_336_453u32 as i32),
            );
            let shift = _mm256_add_epi32(_mm256_srli_epi32::<28>(state), _mm256_set1_epi32(4));
            let word = _mm256_mullo_epi32(
                _mm256_xor_si256(_mm256_srlv_epi32(state, shift), state),
                _mm256_set1_epi32(277_803_737),
            );
            _mm256_xor_si256(_mm256_srli_epi32::<22>(word), word)
        };
        let gradients = avx2::Gradients::load(&t.grad);
        let m15 = _mm256_set1_epi32(15);
        // f32::max(x, 0.0): `maxps` gives its second operand when the first is NaN.
        let corner = |d: [__m256; 3], c: [__m256i; 3]| {
            let len = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(d[0], d[0]), _mm256_mul_ps(d[1], d[1])),
                _mm256_mul_ps(d[2], d[2]),
            );
            let tt = _mm256_max_ps(_mm256_sub_ps(six_tenths, len), zero);
            let h = _mm256_and_si256(pcg(_mm256_xor_si256(c[0], pcg(_mm256_xor_si256(c[1], pcg(c[2]))))), m15);
            let dot = gradients.dot(h, d[0], d[1], d[2]);
            let t2 = _mm256_mul_ps(tt, tt);
            _mm256_mul_ps(_mm256_mul_ps(t2, t2), dot)
        };
        for base in (0..LANES).step_by(8) {
            let q = [0, 1, 2].map(|k| _mm256_loadu_ps(p[k].as_ptr().add(base)));
            let s = _mm256_mul_ps(_mm256_add_ps(_mm256_add_ps(q[0], q[1]), q[2]), f3);
            let i = q.map(|c| _mm256_floor_ps(_mm256_add_ps(c, s)));
            let u = _mm256_mul_ps(_mm256_add_ps(_mm256_add_ps(i[0], i[1]), i[2]), g3);
            let x0 = [0, 1, 2].map(|k| _mm256_add_ps(_mm256_sub_ps(q[k], i[k]), u));
            // step(edge, x): 1 where edge <= x (false for NaN).
            let step = |edge: __m256, x: __m256| _mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(edge, x), one);
            let g = [step(x0[1], x0[0]), step(x0[2], x0[1]), step(x0[0], x0[2])];
            let l = g.map(|c| _mm256_sub_ps(one, c));
            let lzxy = [l[2], l[0], l[1]];
            // Neither operand is NaN here (both are 0 or 1), so minps and maxps are f32::min and f32::max.
            let i1 = [0, 1, 2].map(|k| _mm256_min_ps(g[k], lzxy[k]));
            let i2 = [0, 1, 2].map(|k| _mm256_max_ps(g[k], lzxy[k]));
            let x1 = [0, 1, 2].map(|k| _mm256_add_ps(_mm256_sub_ps(x0[k], i1[k]), g3));
            let x2 = [0, 1, 2].map(|k| _mm256_add_ps(_mm256_sub_ps(x0[k], i2[k]), g3x2));
            let x3 = [0, 1, 2].map(|k| _mm256_add_ps(_mm256_sub_ps(x0[k], one), g3x3));
            let c = i.map(to_int);
            let c1 = [0, 1, 2].map(|k| _mm256_add_epi32(c[k], to_int(i1[k])));
            let c2 = [0, 1, 2].map(|k| _mm256_add_epi32(c[k], to_int(i2[k])));
            let c3 = c.map(|v| _mm256_add_epi32(v, _mm256_set1_epi32(1)));
            let sum = _mm256_add_ps(
                _mm256_add_ps(_mm256_add_ps(corner(x0, c), corner(x1, c1)), corner(x2, c2)),
                corner(x3, c3),
            );
            _mm256_storeu_ps(out.as_mut_ptr().add(base), _mm256_mul_ps(thirty_two, sum));
        }
    }
}

/// `cellular::worley(p: vec3, EUCLIDEAN, jitter)` over a batch: `search3` and
/// `merge3` of `stdlib/cellular.ptn` with the default period (2^30), operation
/// for operation, the lane loop innermost so that it compiles to vector code.
/// `out` is the `Cells3` result: f1, f2, id, point (6 words of [`LANES`]).
fn worley3_batch(p: &[[f32; LANES]; 3], jitter: &[f32; LANES], out: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::simd_enabled() && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            worley3_batch_avx2(p, jitter, out)
        };
        return;
    }
    worley3_batch_portable(p, jitter, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn worley3_batch_avx2(p: &[[f32; LANES]; 3], jitter: &[f32; LANES], out: &mut [u32]) {
    worley3_batch_portable(p, jitter, out);
}

#[inline(always)]
fn worley3_batch_portable(p: &[[f32; LANES]; 3], jitter: &[f32; LANES], out: &mut [u32]) {
    const PRIME: [i32; 3] = [501_125_321, 1_136_930_381, 1_720_413_743];
    const HASH_MIX: i32 = 668_265_261;
    const MIX_Y: i32 = -1_640_531_535;
    const MIX_Z: i32 = -2_048_144_777;
    // 2^-32, exactly.
    const UNIT: f32 = 1.0 / 4_294_967_296.0;
    const PERIOD: i32 = 1 << 30;
    // wrap(a, n): the remainder, made non-negative.
    let wrap = |a: i32| {
        let r = a.wrapping_rem(PERIOD);
        if r < 0 {
            r.wrapping_add(PERIOD)
        } else {
            r
        }
    };
    let c: [[i32; LANES]; 3] = std::array::from_fn(|k| std::array::from_fn(|l| float_to_int(libm::floorf(p[k][l]))));
    // Per axis, the three cells -1, 0, 1 around c, wrapped and times the axis' prime.
    let cells: [[[i32; LANES]; 3]; 3] = std::array::from_fn(|k| {
        std::array::from_fn(|o| {
            std::array::from_fn(|l| wrap(c[k][l].wrapping_add(o as i32 - 1)).wrapping_mul(PRIME[k]))
        })
    });
    let corner: [[f32; LANES]; 3] = std::array::from_fn(|k| std::array::from_fn(|l| 0.5 - (p[k][l] - c[k][l] as f32)));
    let cx: [[f32; LANES]; 3] = std::array::from_fn(|o| std::array::from_fn(|l| corner[0][l] + (o as f32 - 1.0)));
    let scale: [f32; LANES] = std::array::from_fn(|l| jitter[l] * UNIT);
    let mut f1 = [[1e30f32; LANES]; 3];
    let mut f2 = [[1e30f32; LANES]; 3];
    let mut row = [[0i32; LANES]; 3];
    for k in -1i32..2 {
        for j in -1i32..2 {
            let yz: [i32; LANES] =
                std::array::from_fn(|l| cells[1][(j + 1) as usize][l] ^ cells[2][(k + 1) as usize][l]);
            let dy0: [f32; LANES] = std::array::from_fn(|l| corner[1][l] + j as f32);
            let dz0: [f32; LANES] = std::array::from_fn(|l| corner[2][l] + k as f32);
            let slot = (k + 1) * 4 + j + 1;
            for col in 0..3 {
                for l in 0..LANES {
                    let h = (cells[0][col][l] ^ yz[l]).wrapping_mul(HASH_MIX);
                    let dx = cx[col][l] + h as f32 * scale[l];
                    let dy = dy0[l] + h.wrapping_mul(MIX_Y) as f32 * scale[l];
                    let dz = dz0[l] + h.wrapping_mul(MIX_Z) as f32 * scale[l];
                    let d = dx * dx + dy * dy + dz * dz;
                    f2[col][l] = f2[col][l].min(f1[col][l].max(d));
                    if d < f1[col][l] {
                        row[col][l] = slot;
                    }
                    f1[col][l] = f1[col][l].min(d);
                }
            }
        }
    }
    for l in 0..LANES {
        let (a, b, cc) = (f1[0][l], f1[1][l], f1[2][l]);
        let first = a.min(b.min(cc));
        let second = (a.min(b)).max(a.max(b).min(cc)).min(f2[0][l].min(f2[1][l].min(f2[2][l])));
        let col = if a == first {
            0
        } else if b == first {
            1
        } else {
            2
        };
        let r = row[col][l];
        let cell = [
            c[0][l].wrapping_add(col as i32).wrapping_sub(1),
            c[1][l].wrapping_add(r & 3).wrapping_sub(1),
            c[2][l].wrapping_add(r >> 2).wrapping_sub(1),
        ];
        let key = cell.map(wrap);
        let h = ((key[0].wrapping_mul(PRIME[0]) ^ key[1].wrapping_mul(PRIME[1])) ^ key[2].wrapping_mul(PRIME[2]))
            .wrapping_mul(HASH_MIX);
        let s = jitter[l] * UNIT;
        let offset = [h as f32 * s, h.wrapping_mul(MIX_Y) as f32 * s, h.wrapping_mul(MIX_Z) as f32 * s];
        out[l] = first.sqrt().to_bits();
        out[LANES + l] = second.sqrt().to_bits();
        out[2 * LANES + l] = h as u32;
        for k in 0..3 {
            out[(3 + k) * LANES + l] = (cell[k] as f32 + 0.5 + offset[k]).to_bits();
        }
    }
}

/// What the AVX2 kernels share.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// `float_to_int` on eight lanes: clamped into i32's range (to the largest
    /// f32 below 2^31), NaN to 0, then truncated.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn to_int(f: __m256) -> __m256i {
        let clamped =
            _mm256_min_ps(_mm256_max_ps(f, _mm256_set1_ps(-2_147_483_648.0)), _mm256_set1_ps(2_147_483_520.0));
        let not_nan = _mm256_cmp_ps::<_CMP_ORD_Q>(f, f);
        _mm256_cvttps_epi32(_mm256_and_ps(clamped, not_nan))
    }

    /// Perlin's 16 gradient directions (x, y and z components) in registers,
    /// two halves of eight each: a lookup is a permute of each half and a
    /// blend on bit 3 of the index, instead of a gather.
    #[derive(Clone, Copy)]
    pub(super) struct Gradients([(__m256, __m256); 3]);

    impl Gradients {
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn load(grad: &[[f32; 16]; 3]) -> Gradients {
            let half = |g: &[f32; 16], at: usize| {
                _mm256_setr_ps(g[at], g[at + 1], g[at + 2], g[at + 3], g[at + 4], g[at + 5], g[at + 6], g[at + 7])
            };
            Gradients(std::array::from_fn(|c| (half(&grad[c], 0), half(&grad[c], 8))))
        }

        /// `GRAD_X[h] * x + GRAD_Y[h] * y + GRAD_Z[h] * z` for `h` in 0..16, in that order.
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn dot(self, h: __m256i, x: __m256, y: __m256, z: __m256) -> __m256 {
            let eight = _mm256_set1_epi32(8);
            let upper = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(h, eight), eight));
            let pick = |(low, high): (__m256, __m256)| {
                _mm256_blendv_ps(_mm256_permutevar8x32_ps(low, h), _mm256_permutevar8x32_ps(high, h), upper)
            };
            let [gx, gy, gz] = self.0;
            _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(pick(gx), x), _mm256_mul_ps(pick(gy), y)),
                _mm256_mul_ps(pick(gz), z),
            )
        }
    }
}
