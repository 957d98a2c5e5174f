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

use super::lanes::float_to_int_lanes;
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
    const MISSING: LevelView<'static> = LevelView { texels: &[], width: 0, height: 0 };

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

/// The levels of a texture as [`LevelView`]s (at most 32: no texture has more), and
/// the highest level as `float(texture_levels(t) - 1)`.
struct Levels<'t> {
    views: [LevelView<'t>; 32],
    count: usize,
    top: f32,
}

impl<'t> Levels<'t> {
    fn of(tex: Option<&'t Texture>) -> Levels<'t> {
        let mut views = [LevelView::MISSING; 32];
        let levels = tex.map_or(&[][..], |t| &t.levels[..]);
        for (v, l) in views.iter_mut().zip(levels) {
            *v = LevelView { texels: &l.texels, width: l.width as i32, height: l.height as i32 };
        }
        let count = levels.len().min(32);
        Levels { views, count, top: (levels.len() as i32).wrapping_sub(1) as f32 }
    }

    /// Level `level`, clamped into the chain as `texture_size` and `texel_fetch` clamp it.
    #[inline(always)]
    fn view(&self, level: i32) -> LevelView<'t> {
        if self.count == 0 {
            return LevelView::MISSING;
        }
        self.views[level.clamp(0, self.count as i32 - 1) as usize]
    }
}

/// `sample_level`'s choice of levels for `lod`: the level to read, and the
/// weight of the next level (blended only where it is above 0).
#[inline(always)]
fn mip_levels(lod: f32, top: f32, mip: i32) -> (i32, f32) {
    let level = clamp_f(lod, 0.0, top);
    match mip {
        0 => (0, 0.0),
        1 => (float_to_int((level + 0.5).floor()), 0.0),
        _ => {
            let l0 = level.floor();
            (float_to_int(l0), level - l0)
        }
    }
}

/// `tex::filtered(t, uv, level, filter, wrap, border)` on level `l` for
/// `NEAREST` (`filter` 0) and `BILINEAR`: taps at negative indices read
/// `border`, which is `None` where no wrapped index can be negative.
#[inline(always)]
fn filtered(
    l: LevelView<'_>,
    filter: i32,
    modes: (i32, i32),
    border: Option<[f32; 4]>,
    (u, v): (f32, f32),
) -> [f32; 4] {
    // `texture_size(t, level)` is the size of the level `texel_fetch` reads.
    let (w, h) = (l.width, l.height);
    let tap = |x: i32, y: i32| match border {
        Some(b) if x < 0 || y < 0 => b,
        _ => l.fetch(x, y),
    };
    let (sx, sy) = (w as f32, h as f32);
    if filter == 0 {
        let (px, py) = (float_to_int((u * sx).floor()), float_to_int((v * sy).floor()));
        return tap(wrap_index(px, w, modes.0), wrap_index(py, h, modes.1));
    }
    let (stx, sty) = (u * sx - 0.5, v * sy - 0.5);
    let (bx, by) = (stx.floor(), sty.floor());
    let (ix, iy) = (float_to_int(bx), float_to_int(by));
    let (fx, fy) = (stx - bx, sty - by);
    let (x0, x1) = (wrap_index(ix, w, modes.0), wrap_index(ix.wrapping_add(1), w, modes.0));
    let (y0, y1) = (wrap_index(iy, h, modes.1), wrap_index(iy.wrapping_add(1), h, modes.1));
    let (a, b, d, e) = (tap(x0, y0), tap(x1, y0), tap(x0, y1), tap(x1, y1));
    let mut c = [0.0; 4];
    for k in 0..4 {
        c[k] = mix(mix(a[k], b[k], fx), mix(d[k], e[k], fx), fy);
    }
    c
}

/// One lane of `sample_level`: the level `mip` picks for `lod`, blended with
/// the next where its weight is above 0.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn sample_lane(
    levels: &Levels<'_>,
    filter: i32,
    mip: i32,
    modes: (i32, i32),
    border: Option<[f32; 4]>,
    p: (f32, f32),
    lod: f32,
) -> [f32; 4] {
    let (l0, frac) = mip_levels(lod, levels.top, mip);
    let c = filtered(levels.view(l0), filter, modes, border, p);
    if frac > 0.0 {
        let d = filtered(levels.view(l0.wrapping_add(1)), filter, modes, border, p);
        let mut blend = [0.0; 4];
        for k in 0..4 {
            blend[k] = mix(c[k], d[k], frac);
        }
        blend
    } else {
        c
    }
}

/// The interpreter's `mix`.
fn mix(x: f32, y: f32, t: f32) -> f32 {
    x * (1.0 - t) + y * t
}

/// Whether the kernel computes a batch: every lane's filter (argument 3) is `NEAREST` or `BILINEAR`.
pub(super) fn takes_sample_level(args: &[&[u32]]) -> bool {
    // A maximum over the lanes, not an early exit: one vector loop (it was half of the call's time).
    args.get(3).is_some_and(|filter| filter.len() >= LANES && filter[..LANES].iter().fold(0, |m, &f| m.max(f)) <= 1)
}

/// `tex::sample_level(t: texture2d, uv: vec2, lod: float, filter: int, mip: int,
/// wrap: int, wrap_v: int, border: vec4) -> vec4` over a batch; `args` and
/// `out` are structure-of-arrays words, as [`super::native::Kernel::run`] has them.
pub(super) fn sample_level_batch(textures: &[Option<&Texture>], args: &[&[u32]], out: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if super::lanes::avx2() {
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

/// `tex::BORDER`, the one wrap mode that reads the border colour.
const BORDER: i32 = 3;

#[inline(always)]
fn sample_level_lanes(textures: &[Option<&Texture>], args: &[&[u32]], out: &mut [u32]) {
    let [t, uv, lod, filter, mip, wrap, wrap_v, border] = args else { return };
    let float = |a: &[u32], w: usize, l: usize| f32::from_bits(a[w * LANES + l]);
    let modes_of = |l: usize| {
        let (wrap, wrap_v) = (wrap[l] as i32, wrap_v[l] as i32);
        (wrap, if wrap_v < 0 { wrap } else { wrap_v })
    };
    // Texture, filter, mip and wrap modes are usually the same in every lane (literals, parameters).
    let mut same = true;
    for a in [t, filter, mip, wrap, wrap_v] {
        for &x in &a[..LANES] {
            same &= x == a[0];
        }
    }
    let tex = textures.get(t[0] as usize).copied().flatten();
    let modes = modes_of(0);
    if let (true, Some(tex), false) = (same, tex, modes.0 == BORDER || modes.1 == BORDER) {
        // Every wrapped index is inside the level, so no tap reads the border.
        let levels = Levels::of(Some(tex));
        let (filter, mip) = (filter[0] as i32, mip[0] as i32);
        if filter == 1 && one_level(&levels, mip, uv, lod, modes, out) {
            return;
        }
        for l in 0..LANES {
            let p = (float(uv, 0, l), float(uv, 1, l));
            write_lane(out, l, sample_lane(&levels, filter, mip, modes, None, p, float(lod, 0, l)));
        }
        return;
    }
    // Per lane; a lane whose texture is the first lane's reuses its levels.
    let first = Levels::of(tex);
    for l in 0..LANES {
        let other;
        let levels = if t[l] == t[0] {
            &first
        } else {
            other = Levels::of(textures.get(t[l] as usize).copied().flatten());
            &other
        };
        let border = std::array::from_fn(|k| float(border, k, l));
        let p = (float(uv, 0, l), float(uv, 1, l));
        let c = sample_lane(levels, filter[l] as i32, mip[l] as i32, modes_of(l), Some(border), p, float(lod, 0, l));
        write_lane(out, l, c);
    }
}

/// Lane `l` of a `vec4` result.
#[inline(always)]
fn write_lane(out: &mut [u32], l: usize, c: [f32; 4]) {
    for (k, v) in c.iter().enumerate() {
        out[k * LANES + l] = v.to_bits();
    }
}

/// The shared-mode batch when it is bilinear and its lanes all read one
/// level and no second (the usual magnification and level-0 case): the
/// coordinates of every lane are computed in loops over the lanes, which
/// compile to vector code, then each lane reads its four texels. Returns
/// `false` (having written nothing) when the lanes need more than one level
/// or the texture is missing.
#[inline(always)]
fn one_level(levels: &Levels<'_>, mip: i32, uv: &[u32], lod: &[u32], modes: (i32, i32), out: &mut [u32]) -> bool {
    let (first, first_frac) = mip_levels(f32::from_bits(lod[0]), levels.top, mip);
    // Lanes that share one level of detail (bit for bit) share its levels: one call.
    let uniform = lod[..LANES].iter().fold(0, |acc, l| acc | (l ^ lod[0])) == 0;
    let one = if uniform {
        first_frac <= 0.0
    } else {
        lod[..LANES].iter().all(|&l| {
            let (level, frac) = mip_levels(f32::from_bits(l), levels.top, mip);
            level == first && frac <= 0.0
        })
    };
    if !one {
        return false;
    }
    let view = levels.view(first);
    // A missing texture's taps are zeros, which the per-lane path gives.
    if view.texels.is_empty() {
        return false;
    }
    let (w, h) = (view.width, view.height);
    let (sx, sy) = (w as f32, h as f32);
    let (mut ix, mut iy, mut fx, mut fy) = ([0i32; LANES], [0i32; LANES], [0f32; LANES], [0f32; LANES]);
    for l in 0..LANES {
        let stx = f32::from_bits(uv[l]) * sx - 0.5;
        let bx = stx.floor();
        ix[l] = float_to_int_lanes(bx);
        fx[l] = stx - bx;
    }
    for l in 0..LANES {
        let sty = f32::from_bits(uv[LANES + l]) * sy - 0.5;
        let by = sty.floor();
        iy[l] = float_to_int_lanes(by);
        fy[l] = sty - by;
    }
    // The taps' columns and row offsets, wrapped and clamped as `LevelView::fetch` clamps them, a loop each.
    // A power-of-two REPEAT is a mask (already within the level, so the clamp changes nothing): a loop without branches.
    let (mut cols, mut rows) = ([[0usize; 2]; LANES], [[0usize; 2]; LANES]);
    let mask = |n: i32, mode: i32| (mode == 0 && n & (n - 1) == 0).then_some(n - 1);
    let wrapped = |i: i32, n: i32, mode: i32| wrap_index(i, n, mode).clamp(0, n - 1) as usize;
    if let Some(m) = mask(w, modes.0) {
        for l in 0..LANES {
            cols[l] = [(ix[l] & m) as usize, (ix[l].wrapping_add(1) & m) as usize];
        }
    } else {
        for l in 0..LANES {
            cols[l] = [wrapped(ix[l], w, modes.0), wrapped(ix[l].wrapping_add(1), w, modes.0)];
        }
    }
    let wu = w as usize;
    if let Some(m) = mask(h, modes.1) {
        for l in 0..LANES {
            rows[l] = [(iy[l] & m) as usize * wu, (iy[l].wrapping_add(1) & m) as usize * wu];
        }
    } else {
        for l in 0..LANES {
            rows[l] = [wrapped(iy[l], h, modes.1) * wu, wrapped(iy[l].wrapping_add(1), h, modes.1) * wu];
        }
    }
    let t = view.texels;
    // Each lane's four channels together (one 4-wide vector of operations,
    // the same per channel), then laid out channel by channel.
    let mut texel = [[0f32; 4]; LANES];
    for l in 0..LANES {
        let ([x0, x1], [y0, y1]) = (cols[l], rows[l]);
        let (a, b, d, e) = (t[y0 + x0], t[y0 + x1], t[y1 + x0], t[y1 + x1]);
        let (fxl, fyl) = (fx[l], fy[l]);
        for k in 0..4 {
            texel[l][k] = mix(mix(a[k], b[k], fxl), mix(d[k], e[k], fxl), fyl);
        }
    }
    for k in 0..4 {
        for l in 0..LANES {
            out[k * LANES + l] = texel[l][k].to_bits();
        }
    }
    true
}
