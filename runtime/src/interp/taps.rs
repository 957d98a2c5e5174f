//! Native kernels for image texture taps: `tex::sample_level` on a
//! `texture2d` with the nearest or bilinear filter, one lane at a time in
//! Rust instead of instruction by instruction (see [`super::native`]).
//!
//! The Patina source computes every wrap mode and selects one (straight-line
//! code is what the interpreter runs fastest); a kernel computes only the
//! selected mode, which is the same integer arithmetic, so the same texel.
//! Every float operation is the source's, in its order, with the
//! interpreter's `clamp` and float-to-int (and `floor`, which is exact on
//! every implementation), so the results are the
//! same bits; `tests/native.rs` checks them over random coordinates, levels,
//! wrap modes and borders.

use super::LANES;
use crate::texture::Texture;
use patina_compiler::consteval::float_to_int;

/// The interpreter's `clamp` of floats: the lower bound, then the upper (a NaN gives `hi`).
fn clamp_f(x: f32, lo: f32, hi: f32) -> f32 {
    let p = if x < lo { lo } else { x };
    if p < hi {
        p
    } else {
        hi
    }
}

/// The interpreter's `clamp` of integers, in the same order as [`clamp_f`].
fn clamp_i(x: i32, lo: i32, hi: i32) -> i32 {
    let p = if x < lo { lo } else { x };
    if p < hi {
        p
    } else {
        hi
    }
}

/// The language's `%` on `int`: 0 for a zero divisor and for `i32::MIN % -1`.
fn rem_i(a: i32, d: i32) -> i32 {
    if d == 0 || (a == i32::MIN && d == -1) {
        0
    } else {
        a % d
    }
}

/// `tex::wrap_index(i, n, mode)`.
fn wrap_index(i: i32, n: i32, mode: i32) -> i32 {
    match mode {
        // REPEAT: a power-of-two count is a mask (the same value for every `i`).
        0 if n > 0 && n & (n - 1) == 0 => i & (n - 1),
        0 => {
            let r = rem_i(i, n);
            if r < 0 {
                r.wrapping_add(n)
            } else {
                r
            }
        }
        // MIRROR.
        1 => {
            let n2 = n.wrapping_mul(2);
            let m0 = rem_i(i, n2);
            let m = if m0 < 0 { m0.wrapping_add(n2) } else { m0 };
            if m >= n {
                n2.wrapping_sub(1).wrapping_sub(m)
            } else {
                m
            }
        }
        // MIRROR_ONCE.
        4 => clamp_i(if i < 0 { (-1i32).wrapping_sub(i) } else { i }, 0, n.wrapping_sub(1)),
        // BORDER.
        3 => {
            if i < 0 || i >= n {
                -1
            } else {
                i
            }
        }
        // CLAMP, and any other value.
        _ => clamp_i(i, 0, n.wrapping_sub(1)),
    }
}

/// One mip level as `texel_fetch` reads it: the level index clamped into the
/// chain, coordinates clamped into the level; a missing texture is 0 x 0 and reads zeros.
#[derive(Clone, Copy)]
struct LevelView<'t> {
    texels: &'t [[f32; 4]],
    width: i32,
    height: i32,
}

impl<'t> LevelView<'t> {
    #[inline(always)]
    fn new(tex: Option<&'t Texture>, level: i32) -> LevelView<'t> {
        match tex {
            Some(t) => {
                let l = &t.levels[level.clamp(0, t.levels.len() as i32 - 1) as usize];
                LevelView { texels: &l.texels, width: l.width as i32, height: l.height as i32 }
            }
            None => LevelView { texels: &[], width: 0, height: 0 },
        }
    }

    /// `texel_fetch(t, ivec2(x, y), level)` ([`Texture::fetch`]).
    #[inline(always)]
    fn fetch(&self, x: i32, y: i32) -> [f32; 4] {
        if self.texels.is_empty() {
            return [0.0; 4];
        }
        let cx = x.clamp(0, self.width - 1) as usize;
        let cy = y.clamp(0, self.height - 1) as usize;
        self.texels[cy * self.width as usize + cx]
    }
}

/// One lane's arguments of `sample_level`, beside its texture.
struct Tap<'t> {
    tex: Option<&'t Texture>,
    filter: i32,
    wrap: (i32, i32),
    border: [f32; 4],
}

impl Tap<'_> {
    /// `tex::filtered(t, uv, level, filter, wrap, border)` for `NEAREST` and `BILINEAR`.
    #[inline(always)]
    fn filtered(&self, (u, v): (f32, f32), level: i32) -> [f32; 4] {
        // `texture_size(t, level)` is the size of the level `texel_fetch` reads.
        let view = LevelView::new(self.tex, level);
        let (w, h) = (view.width, view.height);
        let tap = |x: i32, y: i32| if x < 0 || y < 0 { self.border } else { view.fetch(x, y) };
        let (sx, sy) = (w as f32, h as f32);
        if self.filter == 0 {
            let (px, py) = (float_to_int((u * sx).floor()), float_to_int((v * sy).floor()));
            return tap(wrap_index(px, w, self.wrap.0), wrap_index(py, h, self.wrap.1));
        }
        let (stx, sty) = (u * sx - 0.5, v * sy - 0.5);
        let (bx, by) = (stx.floor(), sty.floor());
        let (ix, iy) = (float_to_int(bx), float_to_int(by));
        let (fx, fy) = (stx - bx, sty - by);
        let (x0, x1) = (wrap_index(ix, w, self.wrap.0), wrap_index(ix.wrapping_add(1), w, self.wrap.0));
        let (y0, y1) = (wrap_index(iy, h, self.wrap.1), wrap_index(iy.wrapping_add(1), h, self.wrap.1));
        let (a, b, d, e) = (tap(x0, y0), tap(x1, y0), tap(x0, y1), tap(x1, y1));
        std::array::from_fn(|k| mix(mix(a[k], b[k], fx), mix(d[k], e[k], fx), fy))
    }
}

/// `tex::BORDER`, the one wrap mode that reads the border colour.
const BORDER: i32 = 3;

/// [`sample_level_lanes`] for a batch whose lanes share a texture (bound),
/// filter, mip mode and wrap modes, neither of which is `BORDER`: every
/// wrapped index is then inside the level, so no tap reads the border.
#[inline(always)]
fn uniform_batch(tex: &Texture, filter: i32, mip: i32, modes: (i32, i32), uv: &[u32], lod: &[u32], out: &mut [u32]) {
    let n = tex.levels.len().min(32);
    let mut views = [LevelView { texels: &[], width: 0, height: 0 }; 32];
    for (v, l) in views.iter_mut().zip(&tex.levels) {
        *v = LevelView { texels: &l.texels, width: l.width as i32, height: l.height as i32 };
    }
    let views = &views[..n];
    let top = (tex.levels.len() as i32).wrapping_sub(1) as f32;
    if filter == 1 && one_level(views, mip, uv, lod, top, modes, out) {
        return;
    }
    for l in 0..LANES {
        let p = (f32::from_bits(uv[l]), f32::from_bits(uv[LANES + l]));
        let level = clamp_f(f32::from_bits(lod[l]), 0.0, top);
        let c = match mip {
            0 => bilinear_in(views, filter, modes, p, 0),
            1 => bilinear_in(views, filter, modes, p, float_to_int((level + 0.5).floor())),
            _ => {
                let l0 = level.floor();
                let frac = level - l0;
                let c = bilinear_in(views, filter, modes, p, float_to_int(l0));
                if frac > 0.0 {
                    let d = bilinear_in(views, filter, modes, p, float_to_int(l0).wrapping_add(1));
                    std::array::from_fn(|k| mix(c[k], d[k], frac))
                } else {
                    c
                }
            }
        };
        for (k, v) in c.iter().enumerate() {
            out[k * LANES + l] = v.to_bits();
        }
    }
}

/// [`uniform_batch`] for bilinear batches whose lanes all read one level and
/// no second (the usual magnification and level-0 case): the coordinates of
/// every lane are computed in loops over the lanes, which compile to vector
/// code, then each lane reads its four texels. Returns `false` (having
/// written nothing) when the lanes need more than one level.
#[inline(always)]
fn one_level(
    views: &[LevelView<'_>],
    mip: i32,
    uv: &[u32],
    lod: &[u32],
    top: f32,
    modes: (i32, i32),
    out: &mut [u32],
) -> bool {
    let level = |l: usize| -> Option<i32> {
        let level = clamp_f(f32::from_bits(lod[l]), 0.0, top);
        match mip {
            0 => Some(0),
            1 => Some(float_to_int((level + 0.5).floor())),
            _ => {
                let l0 = level.floor();
                (level - l0 <= 0.0 || (level - l0).is_nan()).then(|| float_to_int(l0))
            }
        }
    };
    let Some(first) = level(0) else { return false };
    let mut one = true;
    for l in 1..LANES {
        one &= level(l) == Some(first);
    }
    if !one {
        return false;
    }
    let view = views[first.clamp(0, views.len() as i32 - 1) as usize];
    let (w, h) = (view.width, view.height);
    let (sx, sy) = (w as f32, h as f32);
    let (mut ix, mut iy, mut fx, mut fy) = ([0i32; LANES], [0i32; LANES], [0f32; LANES], [0f32; LANES]);
    for l in 0..LANES {
        let stx = f32::from_bits(uv[l]) * sx - 0.5;
        let bx = stx.floor();
        ix[l] = float_to_int(bx);
        fx[l] = stx - bx;
    }
    for l in 0..LANES {
        let sty = f32::from_bits(uv[LANES + l]) * sy - 0.5;
        let by = sty.floor();
        iy[l] = float_to_int(by);
        fy[l] = sty - by;
    }
    for l in 0..LANES {
        let (x0, x1) = (wrap_index(ix[l], w, modes.0), wrap_index(ix[l].wrapping_add(1), w, modes.0));
        let (y0, y1) = (wrap_index(iy[l], h, modes.1), wrap_index(iy[l].wrapping_add(1), h, modes.1));
        let (a, b, d, e) = (view.fetch(x0, y0), view.fetch(x1, y0), view.fetch(x0, y1), view.fetch(x1, y1));
        for k in 0..4 {
            out[k * LANES + l] = mix(mix(a[k], b[k], fx[l]), mix(d[k], e[k], fx[l]), fy[l]).to_bits();
        }
    }
    true
}

/// `tex::filtered` on one level (clamped into `views`) for [`uniform_batch`]: nearest (`filter` 0) or bilinear.
#[inline(always)]
fn bilinear_in(views: &[LevelView<'_>], filter: i32, modes: (i32, i32), (u, v): (f32, f32), level: i32) -> [f32; 4] {
    let l = views[level.clamp(0, views.len() as i32 - 1) as usize];
    let (w, h) = (l.width, l.height);
    let (sx, sy) = (w as f32, h as f32);
    if filter == 0 {
        let (px, py) = (float_to_int((u * sx).floor()), float_to_int((v * sy).floor()));
        return l.fetch(wrap_index(px, w, modes.0), wrap_index(py, h, modes.1));
    }
    let (stx, sty) = (u * sx - 0.5, v * sy - 0.5);
    let (bx, by) = (stx.floor(), sty.floor());
    let (ix, iy) = (float_to_int(bx), float_to_int(by));
    let (fx, fy) = (stx - bx, sty - by);
    let (x0, x1) = (wrap_index(ix, w, modes.0), wrap_index(ix.wrapping_add(1), w, modes.0));
    let (y0, y1) = (wrap_index(iy, h, modes.1), wrap_index(iy.wrapping_add(1), h, modes.1));
    let (a, b, d, e) = (l.fetch(x0, y0), l.fetch(x1, y0), l.fetch(x0, y1), l.fetch(x1, y1));
    let mut c = [0.0; 4];
    for k in 0..4 {
        c[k] = mix(mix(a[k], b[k], fx), mix(d[k], e[k], fx), fy);
    }
    c
}

/// The interpreter's `mix`.
fn mix(x: f32, y: f32, t: f32) -> f32 {
    x * (1.0 - t) + y * t
}

/// Whether the kernel computes a batch: every lane's filter (argument 3) is `NEAREST` or `BILINEAR`.
pub(super) fn takes_sample_level(args: &[&[u32]]) -> bool {
    args.get(3).is_some_and(|filter| filter.iter().take(LANES).all(|&f| f <= 1))
}

/// `tex::sample_level(t: texture2d, uv: vec2, lod: float, filter: int, mip: int,
/// wrap: int, wrap_v: int, border: vec4) -> vec4` over a batch; `args` and
/// `out` are structure-of-arrays words, as [`super::native::Kernel::run`] has them.
pub(super) fn sample_level_batch(textures: &[Option<&Texture>], args: &[&[u32]], out: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::simd_enabled() && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unsafe_code)]
        unsafe {
            sample_level_avx2(textures, args, out)
        };
        return;
    }
    sample_level_lanes(textures, args, out);
}

/// [`sample_level_lanes`] compiled for AVX2, where `floor` is one instruction
/// (exact, as libm's `floorf` is) rather than a call.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sample_level_avx2(textures: &[Option<&Texture>], args: &[&[u32]], out: &mut [u32]) {
    sample_level_lanes(textures, args, out);
}

#[inline(always)]
fn sample_level_lanes(textures: &[Option<&Texture>], args: &[&[u32]], out: &mut [u32]) {
    let [t, uv, lod, filter, mip, wrap, wrap_v, border] = args else { return };
    // Texture, filter, mip and wrap modes are usually the same in every lane (literals, parameters).
    let mut same = true;
    for a in [t, filter, mip, wrap, wrap_v] {
        for &x in &a[..LANES] {
            same &= x == a[0];
        }
    }
    if same {
        let tex = textures.get(t[0] as usize).copied().flatten();
        let (wrap, wrap_v) = (wrap[0] as i32, wrap_v[0] as i32);
        let modes = (wrap, if wrap_v < 0 { wrap } else { wrap_v });
        if let (Some(tex), false) = (tex, modes.0 == BORDER || modes.1 == BORDER) {
            uniform_batch(tex, filter[0] as i32, mip[0] as i32, modes, uv, lod, out);
            return;
        }
    }
    let float = |a: &[u32], w: usize, l: usize| f32::from_bits(a[w * LANES + l]);
    for l in 0..LANES {
        let tex = textures.get(t[l] as usize).copied().flatten();
        let (wrap, wrap_v) = (wrap[l] as i32, wrap_v[l] as i32);
        let tap = Tap {
            tex,
            filter: filter[l] as i32,
            wrap: (wrap, if wrap_v < 0 { wrap } else { wrap_v }),
            border: std::array::from_fn(|k| float(border, k, l)),
        };
        let p = (float(uv, 0, l), float(uv, 1, l));
        let levels = tex.map_or(0, |t| t.levels.len() as i32);
        let level = clamp_f(float(lod, 0, l), 0.0, levels.wrapping_sub(1) as f32);
        let c = match mip[l] as i32 {
            0 => tap.filtered(p, 0),
            1 => tap.filtered(p, float_to_int((level + 0.5).floor())),
            _ => {
                let l0 = level.floor();
                let frac = level - l0;
                let c = tap.filtered(p, float_to_int(l0));
                if frac > 0.0 {
                    let d = tap.filtered(p, float_to_int(l0).wrapping_add(1));
                    std::array::from_fn(|k| mix(c[k], d[k], frac))
                } else {
                    c
                }
            }
        };
        for (k, v) in c.iter().enumerate() {
            out[k * LANES + l] = v.to_bits();
        }
    }
}
