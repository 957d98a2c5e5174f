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
//! function over random inputs (131072 per function by default, more with
//! `PATINA_NATIVE_POINTS`).
//!
//! A call is given to a kernel when the callee is the standard library's
//! function of that name and signature, in the plain (not bounded) mode; the
//! inliner leaves such calls in place (`Program::new`).

use super::LANES;
use crate::texture::Texture;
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
    /// `tex::sample_level(t: texture2d, uv: vec2, lod: float, filter: int,
    /// mip: int, wrap: int, wrap_v: int, border: vec4) -> vec4`, for batches
    /// whose every lane filters with `NEAREST` or `BILINEAR` (see [`super::taps`]).
    SampleLevel2d,
}

/// Perlin's permutation and gradient components (16 each), as the module
/// defines them: the module's 512-entry table is the 256-entry permutation
/// written twice (checked; no kernel otherwise).
#[derive(Debug, Clone)]
pub(crate) struct PerlinTables {
    perm: [u8; 256],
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
    if f.module == "std::tex" && f.name == "sample_level" {
        let vec = |size| Type::Vector { size, scalar: Scalar::Float };
        let texture = Type::Texture(patina_compiler::tir::TextureKind::Texture2d);
        let want = [texture, vec(2), float, int, int, int, int, vec(4)];
        // The kernel's numbering of filters, mip and wrap modes must be the module's.
        let constant = |name: &str| {
            module.consts.iter().find(|(_, c)| c.module == "std::tex" && c.name == name).map(|(_, c)| &c.value)
        };
        let modes = [
            ("NEAREST", 0),
            ("BILINEAR", 1),
            ("MIP_NONE", 0),
            ("MIP_NEAREST", 1),
            ("REPEAT", 0),
            ("MIRROR", 1),
            ("CLAMP", 2),
            ("BORDER", 3),
            ("MIRROR_ONCE", 4),
        ];
        let numbered = modes.iter().all(|(name, v)| constant(name) == Some(&ConstValue::Int(*v)));
        return (params == want && module.ty(f.ret) == vec(4) && numbered).then_some(Kernel::SampleLevel2d);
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
    let doubled: [i32; 512] = ints(table("PERM")?)?.try_into().ok()?;
    let perm: [u8; 256] = std::array::from_fn(|i| doubled[i] as u8);
    if (0..256).any(|i| !(0..256).contains(&doubled[i]) || doubled[i + 256] != doubled[i]) {
        return None;
    }
    let gx: [f32; 16] = floats(table("GRAD_X")?)?.try_into().ok()?;
    let gy: [f32; 16] = floats(table("GRAD_Y")?)?.try_into().ok()?;
    let gz: [f32; 16] = floats(table("GRAD_Z")?)?.try_into().ok()?;
    // The vector kernels look the components up as bytes, which holds for these three values.
    let unit = |g: &f32| [1.0f32, -1.0, 0.0].iter().any(|u| u.to_bits() == g.to_bits());
    if ![gx, gy, gz].iter().flatten().all(unit) {
        return None;
    }
    Some(make(Box::new(PerlinTables { perm, grad: [gx, gy, gz] })))
}

impl Kernel {
    /// Whether this kernel computes a call with these arguments (`false`: run
    /// the Patina function instead).
    pub(super) fn takes(&self, args: &[&[u32]]) -> bool {
        match (self, args) {
            // An or over the lanes, one vector loop rather than an early exit.
            (Kernel::Worley3, [_, metric, _]) => {
                metric.len() >= LANES && metric[..LANES].iter().fold(0, |a, &m| a | m) == 0
            }
            (Kernel::SampleLevel2d, _) => super::taps::takes_sample_level(args),
            _ => true,
        }
    }

    /// Runs the kernel over a batch: `args` are the arguments' words (each
    /// `words x LANES`, structure of arrays), `out` the result's, `textures`
    /// the bound textures a texture argument indexes. Calls always fill whole
    /// batches (registers hold [`LANES`] entries per word).
    pub(super) fn run(&self, args: &[&[u32]], textures: &[Option<&Texture>], out: &mut [u32]) {
        // Word `w` of an argument as the floats of every lane.
        let comp = |a: &[u32], w: usize| -> [f32; LANES] { std::array::from_fn(|l| f32::from_bits(a[w * LANES + l])) };
        let write = |out: &mut [u32], r: [f32; LANES]| {
            for (o, v) in out.iter_mut().zip(r) {
                *o = v.to_bits();
            }
        };
        match (self, args) {
            (Kernel::Perlin3(t), [q]) => {
                let [qx, qy, qz] = words_of::<3>(q);
                perlin3_batch(t, qx, qy, qz, &mut words_of_mut::<1>(out)[0]);
            }
            (Kernel::Simplex3(t), [p]) => simplex3_batch(t, words_of::<3>(p), &mut words_of_mut::<1>(out)[0]),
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
                    // Selects rather than branches, so that the loop compiles to vector code.
                    for l in 0..LANES {
                        let on = i < n[l];
                        let pick = |next: f32, now: f32| if on { next } else { now };
                        sum[l] = pick(sum[l] + amplitude[l] * noise[l], sum[l]);
                        amplitude[l] = pick(amplitude[l] * g[l], amplitude[l]);
                    }
                    for c in &mut q {
                        for l in 0..LANES {
                            c[l] = if i < n[l] { c[l] * lac[l] } else { c[l] };
                        }
                    }
                }
                write(out, sum);
            }
            (Kernel::Worley3, [p, _, jitter]) => worley3_batch(words_of::<3>(p), &words_of::<1>(jitter)[0], out),
            (Kernel::SampleLevel2d, _) => super::taps::sample_level_batch(textures, args, out),
            _ => {}
        }
    }
}

/// The first `N` words of a register (`words x LANES` words, structure of
/// arrays) as each word's floats, read in place.
fn words_of<const N: usize>(register: &[u32]) -> &[[f32; LANES]; N] {
    match bytemuck::cast_slice::<u32, [f32; LANES]>(&register[..N * LANES]).first_chunk() {
        Some(words) => words,
        None => unreachable!("N * LANES words are N words of LANES"),
    }
}

/// [`words_of`], to write.
fn words_of_mut<const N: usize>(register: &mut [u32]) -> &mut [[f32; LANES]; N] {
    match bytemuck::cast_slice_mut::<u32, [f32; LANES]>(&mut register[..N * LANES]).first_chunk_mut() {
        Some(words) => words,
        None => unreachable!("N * LANES words are N words of LANES"),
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
/// operations: the lattice cells and fractions, the eight corners' hashes
/// ([`perlin3_hashes`]), then the gradients and the blends, each a loop over
/// the lanes (AVX2 where the CPU has it).
fn perlin3_batch(t: &PerlinTables, qx: &[f32; LANES], qy: &[f32; LANES], qz: &[f32; LANES], out: &mut [f32; LANES]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::avx2() {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            perlin3_batch_avx2(t, qx, qy, qz, out)
        };
        return;
    }
    perlin3_batch_portable(t, qx, qy, qz, out);
}

/// Perlin's hashes of the eight corners of each lane's cell, from the cell's
/// coordinates masked to 0..256, in the order AA, BA, AB, BB, then each plus
/// one (the far face): `PERM[AA]`, `PERM[BA]`, ..., `PERM[BB + 1]`.
///
/// The Patina source indexes the 512-entry table, which is the permutation
/// written twice, so `PERM[k]` is `perm[k % 256]` for every index it forms
/// (at most 511), and its sums `PERM[X] + Y` matter only modulo 256: the
/// whole hash is byte arithmetic, 64 lanes to a vector register. With AVX-512
/// VBMI a lookup is two 128-byte permutes and a blend.
///
/// A batch whose lanes all lie in one cell (noise of low frequency, where
/// neighbouring pixels share a cell) takes one lane's hashes for all.
fn perlin3_hashes(perm: &[u8; 256], cells: &[[u8; LANES]; 3], out: &mut [[u8; LANES]; 8]) {
    // An OR of differences rather than an early exit, so that the test is vector code.
    let differs = |c: &[u8; LANES]| c.iter().fold(0u8, |acc, v| acc | (v ^ c[0])) != 0;
    if !cells.iter().any(differs) {
        let lane = cells.map(|c| [c[0]; 1]);
        let mut one = [[0u8; 1]; 8];
        perlin3_hashes_of(perm, &lane, &mut one);
        for (o, h) in out.iter_mut().zip(one) {
            *o = [h[0]; LANES];
        }
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if super::lanes::avx512()
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx512vbmi")
    {
        // SAFETY: the CPU has these features, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            perlin3_hashes_vbmi(perm, cells, out)
        };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if super::lanes::avx2() {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            perlin3_hashes_avx2(perm, cells, out)
        };
        return;
    }
    perlin3_hashes_of(perm, cells, out);
}

/// [`perlin3_hashes`] for `N` lanes, one at a time (the portable code).
fn perlin3_hashes_of<const N: usize>(perm: &[u8; 256], cells: &[[u8; N]; 3], out: &mut [[u8; N]; 8]) {
    let p = |i: u8| perm[i as usize];
    for l in 0..N {
        let (x, y, z) = (cells[0][l], cells[1][l], cells[2][l]);
        let a = p(x).wrapping_add(y);
        let b = p(x.wrapping_add(1)).wrapping_add(y);
        let (aa, ab) = (p(a).wrapping_add(z), p(a.wrapping_add(1)).wrapping_add(z));
        let (ba, bb) = (p(b).wrapping_add(z), p(b.wrapping_add(1)).wrapping_add(z));
        for (k, c) in [aa, ba, ab, bb].into_iter().enumerate() {
            out[k][l] = p(c);
            out[k + 4][l] = p(c.wrapping_add(1));
        }
    }
}

/// [`perlin3_hashes`] with AVX-512 VBMI: the 256-byte permutation in four
/// registers, 64 lookups per `vpermi2b` pair.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vbmi")]
#[allow(unsafe_code)]
fn perlin3_hashes_vbmi(perm: &[u8; 256], cells: &[[u8; LANES]; 3], out: &mut [[u8; LANES]; 8]) {
    use std::arch::x86_64::*;
    // SAFETY (every load and store below): each is 64 bytes inside a 64- or 256-byte array.
    unsafe {
        let load = |p: *const u8| _mm512_loadu_si512(p.cast());
        let t = [0, 64, 128, 192].map(|o| load(perm.as_ptr().add(o)));
        // Bits 0-6 pick one of 128 bytes of a table pair, bit 7 the pair.
        let look = |i: __m512i| {
            let low = _mm512_permutex2var_epi8(t[0], i, t[1]);
            let high = _mm512_permutex2var_epi8(t[2], i, t[3]);
            _mm512_mask_blend_epi8(_mm512_movepi8_mask(i), low, high)
        };
        let one = _mm512_set1_epi8(1);
        let (x, y, z) = (load(cells[0].as_ptr()), load(cells[1].as_ptr()), load(cells[2].as_ptr()));
        let a = _mm512_add_epi8(look(x), y);
        let b = _mm512_add_epi8(look(_mm512_add_epi8(x, one)), y);
        let aa = _mm512_add_epi8(look(a), z);
        let ab = _mm512_add_epi8(look(_mm512_add_epi8(a, one)), z);
        let ba = _mm512_add_epi8(look(b), z);
        let bb = _mm512_add_epi8(look(_mm512_add_epi8(b, one)), z);
        for (k, c) in [aa, ba, ab, bb].into_iter().enumerate() {
            _mm512_storeu_si512(out[k].as_mut_ptr().cast(), look(c));
            _mm512_storeu_si512(out[k + 4].as_mut_ptr().cast(), look(_mm512_add_epi8(c, one)));
        }
    }
}

/// [`perlin3_hashes`] with AVX2: the permutation as sixteen 16-byte tables,
/// a lookup of 32 lanes one `vpshufb` per table on the index's low nibble,
/// kept where the high nibble names that table.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
fn perlin3_hashes_avx2(perm: &[u8; 256], cells: &[[u8; LANES]; 3], out: &mut [[u8; LANES]; 8]) {
    use std::arch::x86_64::*;
    // SAFETY (every load and store below): each is 16 or 32 bytes inside a 64- or 256-byte array.
    unsafe {
        let t: [__m256i; 16] =
            std::array::from_fn(|k| _mm256_broadcastsi128_si256(_mm_loadu_si128(perm.as_ptr().add(16 * k).cast())));
        let nibble = _mm256_set1_epi8(0x0f);
        // Both halves of the batch in one pass over the tables.
        let look = |i: [__m256i; 2]| {
            let lo = i.map(|v| _mm256_and_si256(v, nibble));
            let hi = i.map(|v| _mm256_and_si256(_mm256_srli_epi16::<4>(v), nibble));
            let mut r = lo.map(|l| _mm256_shuffle_epi8(t[0], l));
            for (k, table) in t.iter().enumerate().skip(1) {
                let key = _mm256_set1_epi8(k as i8);
                for h in 0..2 {
                    let hit = _mm256_cmpeq_epi8(hi[h], key);
                    r[h] = _mm256_blendv_epi8(r[h], _mm256_shuffle_epi8(*table, lo[h]), hit);
                }
            }
            r
        };
        let add = |a: [__m256i; 2], b: [__m256i; 2]| [_mm256_add_epi8(a[0], b[0]), _mm256_add_epi8(a[1], b[1])];
        let one = [_mm256_set1_epi8(1); 2];
        let load = |c: &[u8; LANES]| [0, 32].map(|o| _mm256_loadu_si256(c.as_ptr().add(o).cast()));
        let (x, y, z) = (load(&cells[0]), load(&cells[1]), load(&cells[2]));
        let a = add(look(x), y);
        let b = add(look(add(x, one)), y);
        let aa = add(look(a), z);
        let ab = add(look(add(a, one)), z);
        let ba = add(look(b), z);
        let bb = add(look(add(b, one)), z);
        let store = |o: &mut [u8; LANES], v: [__m256i; 2]| {
            _mm256_storeu_si256(o.as_mut_ptr().cast(), v[0]);
            _mm256_storeu_si256(o.as_mut_ptr().add(32).cast(), v[1]);
        };
        for (k, c) in [aa, ba, ab, bb].into_iter().enumerate() {
            store(&mut out[k], look(c));
            store(&mut out[k + 4], look(add(c, one)));
        }
    }
}

/// [`perlin3_batch_portable`] in AVX2, eight lanes at a time: the same
/// operations in the same order (IEEE single precision, no fused
/// multiply-add), the gradient tables in registers.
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
    let gradients = avx2::Gradients::load(&t.grad);
    let mut cells = [[0u8; LANES]; 3];
    let mut frac = [[0f32; LANES]; 3];
    // SAFETY (every load and store below): the lane offsets stay inside the 64-lane arrays.
    unsafe {
        let m255 = _mm256_set1_epi32(255);
        let mut ints = [[0i32; LANES]; 3];
        for base in (0..LANES).step_by(8) {
            for (c, q) in [qx, qy, qz].into_iter().enumerate() {
                let p = _mm256_loadu_ps(q.as_ptr().add(base));
                let fl = _mm256_floor_ps(p);
                let cell = _mm256_and_si256(avx2::to_int(fl), m255);
                _mm256_storeu_si256(ints[c].as_mut_ptr().add(base).cast(), cell);
                _mm256_storeu_ps(frac[c].as_mut_ptr().add(base), _mm256_sub_ps(p, fl));
            }
        }
        for (bytes, ints) in cells.iter_mut().zip(&ints) {
            for (b, i) in bytes.iter_mut().zip(ints) {
                *b = *i as u8;
            }
        }
    }
    let mut hashes = [[0u8; LANES]; 8];
    perlin3_hashes(&t.perm, &cells, &mut hashes);
    // SAFETY: as above; each hash load reads 8 bytes inside a 64-byte array.
    unsafe {
        let (one, six, fifteen, ten) =
            (_mm256_set1_ps(1.0), _mm256_set1_ps(6.0), _mm256_set1_ps(15.0), _mm256_set1_ps(10.0));
        let m15 = _mm256_set1_epi32(15);
        let fade = |t: __m256| {
            let t3 = _mm256_mul_ps(_mm256_mul_ps(t, t), t);
            let inner = _mm256_add_ps(_mm256_mul_ps(t, _mm256_sub_ps(_mm256_mul_ps(t, six), fifteen)), ten);
            _mm256_mul_ps(t3, inner)
        };
        let mix = |a: __m256, b: __m256, u: __m256| {
            _mm256_add_ps(_mm256_mul_ps(a, _mm256_sub_ps(one, u)), _mm256_mul_ps(b, u))
        };
        for base in (0..LANES).step_by(8) {
            let hash = |k: usize| {
                let bytes = _mm_loadl_epi64(hashes[k].as_ptr().add(base).cast());
                _mm256_and_si256(_mm256_cvtepu8_epi32(bytes), m15)
            };
            // The offsets are fractions (in -1..1, or NaN), so their doubles are exact.
            let grad = |k: usize, x: __m256, y: __m256, z: __m256| gradients.dot_doubled(hash(k), x, y, z);
            let (x, y, z) = (
                _mm256_loadu_ps(frac[0].as_ptr().add(base)),
                _mm256_loadu_ps(frac[1].as_ptr().add(base)),
                _mm256_loadu_ps(frac[2].as_ptr().add(base)),
            );
            let (ux, uy, uz) = (fade(x), fade(y), fade(z));
            let (x1, y1, z1) = (_mm256_sub_ps(x, one), _mm256_sub_ps(y, one), _mm256_sub_ps(z, one));
            let double = |v: __m256| _mm256_add_ps(v, v);
            let (x, y, z, x1, y1, z1) = (double(x), double(y), double(z), double(x1), double(y1), double(z1));
            let near =
                mix(mix(grad(0, x, y, z), grad(1, x1, y, z), ux), mix(grad(2, x, y1, z), grad(3, x1, y1, z), ux), uy);
            let far = mix(
                mix(grad(4, x, y, z1), grad(5, x1, y, z1), ux),
                mix(grad(6, x, y1, z1), grad(7, x1, y1, z1), ux),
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
    let [gx, gy, gz] = &t.grad;
    // floor is exact: the vector rounding instruction gives libm's floorf's value.
    let floor = |q: &[f32; LANES]| -> [f32; LANES] { std::array::from_fn(|l| q[l].floor()) };
    let (fx, fy, fz) = (floor(qx), floor(qy), floor(qz));
    let cell = |f: &[f32; LANES]| -> [u8; LANES] { std::array::from_fn(|l| (float_to_int(f[l]) & 255) as u8) };
    let mut hashes = [[0u8; LANES]; 8];
    perlin3_hashes(&t.perm, &[cell(&fx), cell(&fy), cell(&fz)], &mut hashes);
    let frac = |q: &[f32; LANES], f: &[f32; LANES]| -> [f32; LANES] { std::array::from_fn(|l| q[l] - f[l]) };
    let (x, y, z) = (frac(qx, &fx), frac(qy, &fy), frac(qz, &fz));
    let fade = |v: &[f32; LANES]| -> [f32; LANES] {
        std::array::from_fn(|l| {
            let t = v[l];
            t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
        })
    };
    let (ux, uy, uz) = (fade(&x), fade(&y), fade(&z));
    let grad = |k: usize, dx: f32, dy: f32, dz: f32| -> [f32; LANES] {
        std::array::from_fn(|l| {
            let h = (hashes[k][l] & 15) as usize;
            gx[h] * (x[l] - dx) + gy[h] * (y[l] - dy) + gz[h] * (z[l] - dz)
        })
    };
    let mix = |a: &[f32; LANES], b: &[f32; LANES], u: &[f32; LANES]| -> [f32; LANES] {
        std::array::from_fn(|l| a[l] * (1.0 - u[l]) + b[l] * u[l])
    };
    // `x - 0.0` is `x` (also for -0.0 and NaN), so each corner's offsets are written alike.
    let near = mix(
        &mix(&grad(0, 0.0, 0.0, 0.0), &grad(1, 1.0, 0.0, 0.0), &ux),
        &mix(&grad(2, 0.0, 1.0, 0.0), &grad(3, 1.0, 1.0, 0.0), &ux),
        &uy,
    );
    let far = mix(
        &mix(&grad(4, 0.0, 0.0, 1.0), &grad(5, 1.0, 0.0, 1.0), &ux),
        &mix(&grad(6, 0.0, 1.0, 1.0), &grad(7, 1.0, 1.0, 1.0), &ux),
        &uy,
    );
    *out = mix(&near, &far, &uz);
}

/// `noise::simplex(p: vec3)` over a batch: AVX2 where the CPU has it, else [`simplex3`] per lane.
fn simplex3_batch(t: &PerlinTables, p: &[[f32; LANES]; 3], out: &mut [f32; LANES]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::avx2() {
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
        // `pcg(x ^ pcg(y ^ hz))`, given `hz = pcg(z)`, the innermost hash.
        let hash = |x: __m256i, y: __m256i, hz: __m256i| {
            _mm256_and_si256(pcg(_mm256_xor_si256(x, pcg(_mm256_xor_si256(y, hz)))), m15)
        };
        // Cube corner `k` = x + 2y + 4z (each 0 or 1) as lane `k` of each component.
        let corner_x = _mm256_setr_epi32(0, 1, 0, 1, 0, 1, 0, 1);
        let corner_y = _mm256_setr_epi32(0, 0, 1, 1, 0, 0, 1, 1);
        let corner_z = _mm256_setr_epi32(0, 0, 0, 0, 1, 1, 1, 1);
        let corner = |d: [__m256; 3], h: __m256i| {
            let len = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(d[0], d[0]), _mm256_mul_ps(d[1], d[1])),
                _mm256_mul_ps(d[2], d[2]),
            );
            let tt = _mm256_max_ps(_mm256_sub_ps(six_tenths, len), zero);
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
            let first = c.map(|v| _mm256_broadcastd_epi32(_mm256_castsi256_si128(v)));
            let same =
                (0..3).fold(_mm256_set1_epi32(-1), |m, k| _mm256_and_si256(m, _mm256_cmpeq_epi32(c[k], first[k])));
            let h = if _mm256_movemask_epi8(same) == -1 {
                // The eight lanes share a cell: hash its eight cube corners, one per
                // lane, and give each lane its corners' hashes by a permute.
                let at = |o: __m256i, k: usize| _mm256_add_epi32(first[k], o);
                let cube = hash(at(corner_x, 0), at(corner_y, 1), pcg(at(corner_z, 2)));
                // i1 and i2 hold 0 or 1 per component: the corner's number is x + 2y + 4z.
                let number = |i: [__m256; 3]| {
                    let [x, y, z] = i.map(to_int);
                    _mm256_add_epi32(_mm256_add_epi32(x, _mm256_slli_epi32::<1>(y)), _mm256_slli_epi32::<2>(z))
                };
                [
                    _mm256_permutevar8x32_epi32(cube, _mm256_setzero_si256()),
                    _mm256_permutevar8x32_epi32(cube, number(i1)),
                    _mm256_permutevar8x32_epi32(cube, number(i2)),
                    _mm256_permutevar8x32_epi32(cube, _mm256_set1_epi32(7)),
                ]
            } else {
                // Every corner's z is the cell's or the next: two hashes, chosen per lane by i1.z and i2.z (0 or 1).
                let (hz, hz1) = (pcg(c[2]), pcg(c3[2]));
                let choose = |i: __m256| {
                    _mm256_castps_si256(_mm256_blendv_ps(
                        _mm256_castsi256_ps(hz),
                        _mm256_castsi256_ps(hz1),
                        _mm256_cmp_ps::<_CMP_EQ_OQ>(i, one),
                    ))
                };
                [
                    hash(c[0], c[1], hz),
                    hash(c1[0], c1[1], choose(i1[2])),
                    hash(c2[0], c2[1], choose(i2[2])),
                    hash(c3[0], c3[1], hz1),
                ]
            };
            let sum = _mm256_add_ps(
                _mm256_add_ps(_mm256_add_ps(corner(x0, h[0]), corner(x1, h[1])), corner(x2, h[2])),
                corner(x3, h[3]),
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
    if super::lanes::avx512() {
        // SAFETY: the CPU has AVX-512F, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            worley3_batch_avx512(p, jitter, out)
        };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if super::lanes::avx2() {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            worley3_batch_avx2(p, jitter, out)
        };
        return;
    }
    worley3_batch_portable(p, jitter, out);
}

/// The same loops in 16-lane registers: every operation is exact IEEE
/// arithmetic, a comparison or an integer operation, so the lanes' width
/// changes no bit (nothing is fused: Rust never contracts `a * b + c`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2")]
fn worley3_batch_avx512(p: &[[f32; LANES]; 3], jitter: &[f32; LANES], out: &mut [u32]) {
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
    // Plain loops, not nested `array::from_fn`s: those were calls (6% of a
    // render) that kept the lanes out of vector registers. `floor` is exact,
    // libm's floorf's value; only its integer is used, so a NaN's payload never shows.
    let mut c = [[0i32; LANES]; 3];
    let mut corner = [[0f32; LANES]; 3];
    // Per axis, the three cells -1, 0, 1 around c, wrapped and times the axis' prime.
    let mut cells = [[[0i32; LANES]; 3]; 3];
    for k in 0..3 {
        for l in 0..LANES {
            c[k][l] = float_to_int(p[k][l].floor());
            corner[k][l] = 0.5 - (p[k][l] - c[k][l] as f32);
        }
        for (o, cell) in cells[k].iter_mut().enumerate() {
            for l in 0..LANES {
                cell[l] = wrap(c[k][l].wrapping_add(o as i32 - 1)).wrapping_mul(PRIME[k]);
            }
        }
    }
    let mut cx = [[0f32; LANES]; 3];
    for (o, x) in cx.iter_mut().enumerate() {
        for l in 0..LANES {
            x[l] = corner[0][l] + (o as f32 - 1.0);
        }
    }
    let mut scale = [0f32; LANES];
    for l in 0..LANES {
        scale[l] = jitter[l] * UNIT;
    }
    let mut f1 = [[1e30f32; LANES]; 3];
    let mut f2 = [[1e30f32; LANES]; 3];
    let mut row = [[0i32; LANES]; 3];
    for k in -1i32..2 {
        for j in -1i32..2 {
            let (mut yz, mut dy0, mut dz0) = ([0i32; LANES], [0f32; LANES], [0f32; LANES]);
            for l in 0..LANES {
                yz[l] = cells[1][(j + 1) as usize][l] ^ cells[2][(k + 1) as usize][l];
                dy0[l] = corner[1][l] + j as f32;
                dz0[l] = corner[2][l] + k as f32;
            }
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

    /// Perlin's 16 gradient directions in registers, as byte tables for
    /// `vpshufb`: each component is 1.0, -1.0 or +0.0 (the kernel checks so),
    /// whose halves 0.5, -0.5 and 0.0 differ only in their top byte. A lookup
    /// shuffles that byte into place and adds the half to itself, which gives
    /// the component exactly: one in-lane shuffle and one add where a lookup
    /// by permutes needs two cross-lane permutes and a blend (slow on CPUs
    /// whose vector units are 128 bits wide).
    #[derive(Clone, Copy)]
    pub(super) struct Gradients([__m256i; 3]);

    impl Gradients {
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn load(grad: &[[f32; 16]; 3]) -> Gradients {
            Gradients(grad.map(|g| {
                let top: [u8; 16] = std::array::from_fn(|h| ((g[h] * 0.5).to_bits() >> 24) as u8);
                let mut both = [0u8; 32];
                both[..16].copy_from_slice(&top);
                both[16..].copy_from_slice(&top);
                // SAFETY: 32 bytes read from a 32-byte array.
                #[allow(unsafe_code)]
                unsafe {
                    _mm256_loadu_si256(both.as_ptr().cast())
                }
            }))
        }

        /// `GRAD_X[h] * x + GRAD_Y[h] * y + GRAD_Z[h] * z` for `h` in 0..16, in that order.
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn dot(self, h: __m256i, x: __m256, y: __m256, z: __m256) -> __m256 {
            // The index in each word's top byte; the other bytes' set bit 7 makes them zero.
            let at = _mm256_or_si256(_mm256_slli_epi32::<24>(h), _mm256_set1_epi32(0x0080_8080));
            let pick = |table: __m256i| {
                let half = _mm256_castsi256_ps(_mm256_shuffle_epi8(table, at));
                _mm256_add_ps(half, half)
            };
            let [gx, gy, gz] = self.0;
            _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(pick(gx), x), _mm256_mul_ps(pick(gy), y)),
                _mm256_mul_ps(pick(gz), z),
            )
        }

        /// [`Gradients::dot`] of `(x, y, z)` given doubled, as `(x + x, y + y, z + z)`,
        /// for coordinates whose doubles do not overflow: a half component times a
        /// doubled coordinate is the component times the coordinate exactly (and a
        /// NaN passes through either product unchanged), so the sum has `dot`'s
        /// bits with no doubling per lookup.
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn dot_doubled(self, h: __m256i, x2: __m256, y2: __m256, z2: __m256) -> __m256 {
            let at = _mm256_or_si256(_mm256_slli_epi32::<24>(h), _mm256_set1_epi32(0x0080_8080));
            let half = |table: __m256i| _mm256_castsi256_ps(_mm256_shuffle_epi8(table, at));
            let [gx, gy, gz] = self.0;
            _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(half(gx), x2), _mm256_mul_ps(half(gy), y2)),
                _mm256_mul_ps(half(gz), z2),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vector hash (where the CPU has AVX-512 VBMI) equals the per-lane one on every cell, and both
    /// equal the Patina source's arithmetic on the 512-entry table.
    #[test]
    fn perlin_hashes_agree_with_the_doubled_table() {
        let perm: [u8; 256] = std::array::from_fn(|i| (i as u8).wrapping_mul(167).wrapping_add(13));
        let doubled: Vec<i32> = (0..512).map(|i| i32::from(perm[i % 256])).collect();
        let mut state = 0x2545_f491u32;
        for round in 0..4096 {
            let cells: [[u8; LANES]; 3] = std::array::from_fn(|c| {
                std::array::from_fn(|l| {
                    state ^= state << 13;
                    state ^= state >> 17;
                    state ^= state << 5;
                    // Every cell of the first rounds' lanes, then random ones
                    // (in some rounds one cell for every lane).
                    if round < 4 && c == 0 {
                        (round * LANES + l) as u8
                    } else if round % 8 == 5 {
                        (round * 7 + c * 31) as u8
                    } else {
                        (state >> 7) as u8
                    }
                })
            });
            let (mut vector, mut portable) = ([[0u8; LANES]; 8], [[0u8; LANES]; 8]);
            perlin3_hashes(&perm, &cells, &mut vector);
            perlin3_hashes_of(&perm, &cells, &mut portable);
            assert_eq!(vector, portable);
            // The AVX2 path too, where AVX-512 takes the dispatch above.
            #[cfg(target_arch = "x86_64")]
            if crate::interp::lanes::avx2() {
                let mut avx2 = [[0u8; LANES]; 8];
                // SAFETY: the CPU has AVX2, checked just above.
                #[allow(unsafe_code)]
                unsafe {
                    perlin3_hashes_avx2(&perm, &cells, &mut avx2)
                };
                assert_eq!(avx2, portable);
            }
            for l in 0..LANES {
                let [x, y, z] = cells.map(|c| i32::from(c[l]));
                let p = |k: i32| doubled[k as usize];
                let (a, b) = (p(x) + y, p(x + 1) + y);
                let corners = [p(a) + z, p(b) + z, p(a + 1) + z, p(b + 1) + z];
                for (k, c) in corners.into_iter().enumerate() {
                    assert_eq!(i32::from(portable[k][l]), p(c));
                    assert_eq!(i32::from(portable[k + 4][l]), p(c + 1));
                }
            }
        }
    }
}
