//! The procedural standard library, evaluated by the interpreter: ranges,
//! means, continuity and NaN-freedom of every noise, tiling of the periodic
//! variants, cellular-noise invariants, and a measurement proving the
//! antialiased patterns alias less than the plain ones.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
use common::check;

use common::{eval_points, render_cpu};
use patina_runtime::Request;

/// The red channel of `body` (a float expression of `uv`) over a w x h grid.
fn grid(uses: &str, body: &str, w: u32, h: u32) -> Vec<f32> {
    let m = check(&format!("{uses}\ntexture t() -> float {{ {body} }}"));
    render_cpu(&m, &Request::new(0, w, h)).unwrap().pixels.iter().map(|p| p[0]).collect()
}

struct Stats {
    min: f32,
    max: f32,
    mean: f32,
    /// Largest difference between horizontally adjacent samples.
    jump: f32,
}

fn stats(v: &[f32], w: usize) -> Stats {
    assert!(v.iter().all(|x| x.is_finite()), "NaN or infinity");
    let jump = v.chunks(w).flat_map(|row| row.windows(2).map(|p| (p[1] - p[0]).abs())).fold(0.0, f32::max);
    Stats {
        min: v.iter().copied().fold(f32::INFINITY, f32::min),
        max: v.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        mean: v.iter().sum::<f32>() / v.len() as f32,
        jump,
    }
}

#[test]
fn signed_noises_stay_in_range_with_mean_zero_and_are_continuous() {
    // 128 samples over 32 lattice cells: a step of 1/4 cell.
    for body in [
        "perlin(uv * 32.0 - 16.0)",
        "perlin(vec3(uv * 32.0 - 16.0, 0.37))",
        "perlin(vec4(uv * 32.0 - 16.0, 0.37, 2.6))",
        "simplex(uv * 32.0 - 16.0)",
        "simplex(vec3(uv * 32.0 - 16.0, 0.37))",
        "simplex(vec4(uv * 32.0 - 16.0, 0.37, 2.6))",
        "perlin(uv * 32.0 - 16.0, ivec2(8, 8))",
    ] {
        let s = stats(&grid("use noise::*;", body, 128, 128), 128);
        assert!(s.min >= -1.05 && s.max <= 1.05, "{body}: range {}..{}", s.min, s.max);
        assert!(s.max - s.min > 0.8, "{body}: too flat, {}..{}", s.min, s.max);
        assert!(s.mean.abs() < 0.06, "{body}: mean {}", s.mean);
        // Continuity: 1/64 of a cell apart, neighbours differ by little (simplex is
        // the steepest, about 12 per cell next to a vertex).
        let fine = body.replace("uv * 32.0", "uv * vec2(2.0, 0.25)");
        let f = stats(&grid("use noise::*;", &fine, 128, 8), 128);
        assert!(f.jump < 0.25, "{fine}: jumps by {}", f.jump);
    }
}

#[test]
fn noise_gradients_match_central_differences() {
    // Value and gradient in one call: the value is the noise's own, bit for bit, and the
    // gradient agrees with central differences (h = 1e-3) to their truncation and rounding.
    let h = "0.001";
    for (grad, noise, dims) in [
        ("perlin_grad", "perlin", 2),
        ("perlin_grad", "perlin", 3),
        ("simplex_grad", "simplex", 2),
        ("simplex_grad", "simplex", 3),
    ] {
        let (point, axes, parts) = match dims {
            2 => ("uv * 8.0 - 4.0", ["vec2(H, 0.0)", "vec2(0.0, H)", ""], ["y", "z", ""]),
            _ => (
                "vec3(uv * 8.0 - vec2(4.0123, 3.9629), 0.37 + uv.x)",
                ["vec3(H, 0.0, 0.0)", "vec3(0.0, H, 0.0)", "vec3(0.0, 0.0, H)"],
                ["y", "z", "w"],
            ),
        };
        let mut body = format!("let p = {point}; let g = {grad}(p); var e = abs(g.x - {noise}(p)) * 1000.0;");
        for (axis, part) in axes.iter().zip(parts).take(dims) {
            let axis = axis.replace('H', h);
            body += &format!(" e = max(e, abs(g.{part} - ({noise}(p + {axis}) - {noise}(p - {axis})) / (2.0 * {h})));");
        }
        body += " e";
        let mut errors = grid("use noise::*;", &body, 64, 64);
        errors.sort_by(f32::total_cmp);
        let (p99, worst) = (errors[errors.len() * 99 / 100], errors[errors.len() - 1]);
        // 3D simplex noise (radius^2 0.6, as Perlin's and Gustavson's) steps slightly where a
        // corner's kernel is cut off at a simplex's face: differences across a step are not slopes.
        let limit = if (grad, dims) == ("simplex_grad", 3) { p99 } else { worst };
        assert!(limit.is_finite() && limit < 2e-3, "{grad} in {dims}D: difference {limit:e} (99th percentile {p99:e})");
        // The gradient is not zero everywhere (the test would pass for a constant).
        let slopes = grid(
            "use noise::*;",
            &format!("let p = {point}; length({grad}(p).{})", if dims == 2 { "yz" } else { "yzw" }),
            64,
            64,
        );
        assert!(slopes.iter().sum::<f32>() / slopes.len() as f32 > 0.3, "{grad} in {dims}D: flat gradient");
    }
}

#[test]
fn unsigned_noises_stay_in_their_ranges() {
    for (body, lo, hi, mean) in [
        ("value_noise(uv.x * 32.0 + uv.y * 300.0)", 0.0, 1.0, 0.5),
        ("value_noise(uv * 32.0)", 0.0, 1.0, 0.5),
        ("value_noise(vec4(uv * 32.0, 0.5, 1.5))", 0.0, 1.0, 0.5),
        ("value_noise(uv * 32.0, ivec2(5, 5))", 0.0, 1.0, 0.5),
        ("turbulence(uv * 8.0)", 0.0, 1.0, 0.25),
        ("ridged(uv * 8.0)", 0.0, 1.0, 0.6),
        ("worley(uv * 16.0).f1", 0.0, 1.2, 0.5),
        ("crackle(uv * 16.0)", 0.0, 1.2, 0.3),
        ("voronoi(uv * 16.0)", 0.0, 1.0, 0.5),
    ] {
        let s = stats(&grid("use noise::*;\nuse cellular::*;", body, 128, 128), 128);
        assert!(s.min >= lo && s.max <= hi, "{body}: range {}..{}", s.min, s.max);
        assert!((s.mean - mean).abs() < 0.15, "{body}: mean {}", s.mean);
    }
}

#[test]
fn periodic_noises_repeat_and_tile() {
    let m = check(
        "use noise::*;\nuse cellular::*;\nvolume t() -> vec4 { let p = position.xy * 10.0 - 3.0; \
         let q = p + vec2(position.z * 4.0, 0.0); \
         vec4(perlin(p, ivec2(4, 6)) - perlin(q, ivec2(4, 6)), value_noise(p, ivec2(4, 3)) - value_noise(q, ivec2(4, 3)), \
              worley(p, ivec2(4, 5)).f1 - worley(q, ivec2(4, 5)).f1, perlin(p, ivec2(256, 256)) - perlin(p)) }",
    );
    // position.z = 1 shifts by 4 cells (one period of x); position.z = 0 shifts by nothing.
    let pts: Vec<[f32; 3]> = (0..200).map(|i| [(i as f32 * 0.37).fract(), (i as f32 * 0.113).fract(), 1.0]).collect();
    for v in eval_points(&m, 0, &pts, &[]).unwrap() {
        // Shifting by a period changes only the rounding of the fractional position.
        assert!(v[..3].iter().all(|d| d.abs() < 1e-5), "{v:?}");
        assert_eq!(v[3], 0.0, "period 256 is the plain noise");
    }
    // 3D Worley repeats along each axis; z = 1 shifts by one period of x.
    let w3 = check(
        "use cellular::*;\nvolume t() -> vec4 { let p = position * 6.0 - vec3(2.0, 1.0, 0.0); \
         let w = worley(p, ivec3(4, 5, 3)); let s = worley(p + vec3(4.0 * floor(position.z), 0.0, 3.0), ivec3(4, 5, 3)); \
         vec4(w.f1 - s.f1, w.f2 - s.f2, float(w.id) - float(s.id), 0.0) }",
    );
    for v in eval_points(&w3, 0, &pts, &[]).unwrap() {
        assert!(v[0].abs() < 1e-5 && v[1].abs() < 1e-5 && v[2] == 0.0, "{v:?}");
    }
    // A tileable texture: the column past the right edge continues the left one.
    let tile = check("use noise::*;\ntexture t() -> float { perlin(uv * 4.0, ivec2(4, 4)) }");
    let edge: Vec<[f32; 3]> =
        (0..64).flat_map(|j| [[0.0, j as f32 / 64.0, 0.0], [1.0, j as f32 / 64.0, 0.0]]).collect();
    let v = eval_points(&tile, 0, &edge, &[]).unwrap();
    for pair in v.chunks(2) {
        assert!((pair[0][0] - pair[1][0]).abs() < 1e-6, "{pair:?}");
    }
}

#[test]
fn cellular_distances_are_ordered_by_metric_and_rank() {
    let m = check(
        "use cellular::*;\ntexture t() -> vec4 { let p = uv * 12.0; let e = worley(p); \
         vec4(e.f2 - e.f1, worley(p, metric = CHEBYSHEV).f1, e.f1, worley(p, metric = MANHATTAN).f1) }",
    );
    for px in render_cpu(&m, &Request::new(0, 64, 64)).unwrap().pixels {
        assert!(px[0] >= 0.0, "F2 < F1");
        assert!(px[1] <= px[2] + 1e-6 && px[2] <= px[3] + 1e-6, "Chebyshev <= Euclidean <= Manhattan: {px:?}");
    }
}

/// Root-mean-square error of `w x h` renders of `body` against a render of
/// `reference` supersampled `ss x ss` times per pixel.
fn aliasing(body: &str, reference: &str, w: u32, h: u32, ss: u32) -> f32 {
    let uses = "use noise::*;\nuse pattern::*;";
    // A plane receding to the horizon: rows near the top are far away.
    let plane = |e: &str| {
        format!("let z = 1.0 / (1.05 - uv.y); let p = vec2((uv.x - 0.5) * z, z) * 3.0; {}", e.replace("$p", "p"))
    };
    let img = grid(uses, &plane(body), w, h);
    let fine = grid(uses, &plane(reference), ss * w, ss * h);
    let (n, fw) = (ss as usize, (ss * w) as usize);
    let mut sq = 0.0f64;
    for y in 0..h as usize {
        for x in 0..w as usize {
            let mut s = 0.0f32;
            for j in 0..n {
                for i in 0..n {
                    s += fine[(n * y + j) * fw + n * x + i];
                }
            }
            let e = f64::from(img[y * w as usize + x] - s / (n * n) as f32);
            sq += e * e;
        }
    }
    (sq / f64::from(w * h)).sqrt() as f32
}

#[test]
fn filtered_patterns_alias_less_than_plain_ones() {
    let plain = aliasing("checker($p)", "checker($p)", 96, 64, 4);
    let filtered = aliasing("checker_filtered($p)", "checker($p)", 96, 64, 4);
    eprintln!("checker RMS error against 4x4 supersampling: plain {plain:.4}, filtered {filtered:.4}");
    assert!(filtered < 0.6 * plain, "plain {plain}, filtered {filtered}");
    let plain = aliasing("stripes($p.x * 2.0)", "stripes($p.x * 2.0)", 96, 64, 4);
    let filtered = aliasing("stripes_filtered($p.x * 2.0)", "stripes($p.x * 2.0)", 96, 64, 4);
    eprintln!("stripes RMS error: plain {plain:.4}, filtered {filtered:.4}");
    assert!(filtered < 0.6 * plain, "plain {plain}, filtered {filtered}");
    // Noise needs many samples per pixel for a converged reference.
    let plain = aliasing("fbm($p, octaves = 5)", "fbm($p, octaves = 5)", 48, 32, 12);
    let filtered = aliasing("fbm_filtered($p, octaves = 5)", "fbm($p, octaves = 5)", 48, 32, 12);
    eprintln!("fbm RMS error against 12x12 supersampling: plain {plain:.4}, filtered {filtered:.4}");
    assert!(filtered < 0.75 * plain, "plain {plain}, filtered {filtered}");
}

#[test]
fn colour_conversions_round_trip() {
    let m = check(
        "use color::*;\ntexture t() -> vec4 { let c = color(uv.x, uv.y, 0.3); \
         let a = linear_to_srgb(srgb_to_linear(c)) - c; let b = hsv_to_rgb(rgb_to_hsv(c)) - c; \
         vec4(abs(a.r) + abs(a.g) + abs(a.b), abs(b.r) + abs(b.g) + abs(b.b), \
              ramp(0.25, [0.0, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [color(0.0), color(1.0), color(0.0), color(0.0), color(0.0), color(0.0), color(0.0), color(0.0)], count = 3).r, 0.0) }",
    );
    for px in render_cpu(&m, &Request::new(0, 32, 32)).unwrap().pixels {
        assert!(px[0] < 1e-5 && px[1] < 1e-5, "{px:?}");
        assert!((px[2] - 0.5).abs() < 1e-6, "ramp halfway between stops: {}", px[2]);
    }
}

/// The cellular module's lattice hash, written again in Rust. Without a
/// period, cells are taken modulo 2^30, as `worley` does.
fn cell_hash(c: [i32; 3]) -> i32 {
    let c = c.map(|x| x.rem_euclid(1 << 30));
    let (px, py, pz, mix) = (501_125_321i32, 1_136_930_381i32, 1_720_413_743i32, 668_265_261i32);
    (c[0].wrapping_mul(px) ^ c[1].wrapping_mul(py) ^ c[2].wrapping_mul(pz)).wrapping_mul(mix)
}

/// F1, F2 and the nearest feature point by brute force over the 5x5x5 cells
/// around `p`, in f64: the definition `worley` is checked against.
fn worley_reference(p: [f64; 3], jitter: f64, metric: u32) -> (f64, f64, [f64; 3]) {
    let unit = jitter / 4_294_967_296.0;
    let c = p.map(|x| x.floor() as i32);
    let (mut f1, mut f2, mut best) = (f64::MAX, f64::MAX, [0.0; 3]);
    for k in -2..=2 {
        for j in -2..=2 {
            for i in -2..=2 {
                let cell = [c[0] + i, c[1] + j, c[2] + k];
                let h = cell_hash(cell);
                let mix = [h, h.wrapping_mul(-1_640_531_535), h.wrapping_mul(-2_048_144_777)];
                let fp: [f64; 3] = std::array::from_fn(|a| f64::from(cell[a]) + 0.5 + f64::from(mix[a]) * unit);
                let d: [f64; 3] = std::array::from_fn(|a| (fp[a] - p[a]).abs());
                let dist = match metric {
                    1 => d[0] + d[1] + d[2],
                    2 => d[0].max(d[1]).max(d[2]),
                    _ => (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
                };
                if dist < f1 {
                    (f2, f1, best) = (f1, dist, fp);
                } else if dist < f2 {
                    f2 = dist;
                }
            }
        }
    }
    (f1, f2, best)
}

#[test]
fn worley_3d_matches_a_brute_force_search() {
    // Random points in the 8 cells per axis around the origin (negative coordinates included).
    let mut x = 12345u32;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        f64::from(x) / 4_294_967_296.0
    };
    let pts: Vec<[f32; 3]> = (0..3000).map(|_| [rnd() as f32, rnd() as f32, rnd() as f32]).collect();
    let mut fast_misses = 0;
    let mut fast_worst = 0.0f64;
    for (metric, name) in [(0, "EUCLIDEAN"), (1, "MANHATTAN"), (2, "CHEBYSHEV")] {
        for jitter in [1.0f64, 0.6] {
            let src = "use cellular::*;\nvolume t() -> vec4 { let p = position * 8.0 - 4.0; \
                 let e = worley(p, metric = METRIC, jitter = JITTER); vec4(e.f1, e.f2, e.point.x, worley_fast(p, jitter = JITTER)) }"
                .replace("METRIC", name)
                .replace("JITTER", &format!("{jitter:.1}"));
            let got = eval_points(&check(&src), 0, &pts, &[]).unwrap();
            let (mut f1_misses, mut f2_misses) = (0, 0);
            for (q, v) in pts.iter().zip(&got) {
                let p = q.map(|x| f64::from(x) * 8.0 - 4.0);
                let (f1, f2, point) = worley_reference(p, jitter, metric);
                if (f64::from(v[0]) - f1).abs() > 1e-5 {
                    // Every point outside the 27 cells is at least 1 away in every metric.
                    assert!(f1 >= 1.0 && f64::from(v[0]) > f1, "{name} jitter {jitter} at {p:?}: F1 {} vs {f1}", v[0]);
                    f1_misses += 1;
                    continue;
                }
                assert!(
                    (f64::from(v[2]) - point[0]).abs() < 1e-5,
                    "{name} at {p:?}: nearest point x {} vs {}",
                    v[2],
                    point[0]
                );
                if (f64::from(v[1]) - f2).abs() > 1e-5 {
                    // Only a point two cells away can be missed, and then only F2 is too large.
                    assert!(f64::from(v[1]) > f2, "{name} at {p:?}: F2 {} below the true {f2}", v[1]);
                    f2_misses += 1;
                }
                if metric == 0 {
                    let err = f64::from(v[3]) - f1;
                    assert!(err > -1e-5, "worley_fast below the true F1 at {p:?}");
                    if err > 1e-5 {
                        fast_misses += 1;
                        fast_worst = fast_worst.max(err);
                    }
                }
            }
            eprintln!(
                "{name}, jitter {jitter}: of {} points, F1 too large at {f1_misses} and F2 at {f2_misses}",
                pts.len()
            );
            let f1_allowed = if metric == 1 { pts.len() / 50 } else { 0 };
            assert!(f1_misses <= f1_allowed, "{name}: F1 wrong at {f1_misses} points");
            assert!(f2_misses * 20 < pts.len(), "{name}: F2 wrong at {f2_misses} points");
        }
    }
    eprintln!("worley_fast: F1 too large at {fast_misses} of {} points, by at most {fast_worst:.3}", 2 * pts.len());
    assert!(fast_misses * 20 < 2 * pts.len() && fast_worst < 0.5, "{fast_misses} misses, worst {fast_worst}");
}

/// `aastep` is `smoothstep(edge - w, edge + w, x)` written out: where the
/// width is not 0 the two agree to rounding, and where it is 0 (a constant
/// `x`, or a point evaluated alone) it is a hard step with 0.5 at the edge,
/// where WGSL leaves smoothstep with equal edges undefined.
#[test]
fn aastep_is_smoothstep_with_a_defined_hard_step() {
    let m = check(
        "use pattern::*;\ntexture t() -> vec4 { let x = uv.x * 3.0 + uv.y * uv.y; let w = 0.7 * fwidth(x); \
         vec4(aastep(1.3, x), smoothstep(1.3 - w, 1.3 + w, x), w, 0.0) }",
    );
    let mut ramp = 0;
    for p in render_cpu(&m, &Request::new(0, 256, 64)).unwrap().pixels {
        assert!(p[2] > 0.0, "{p:?}");
        // The two differ only in how `2 w` rounds: `(1.3 + w) - (1.3 - w)` loses low bits of w.
        assert!((p[0] - p[1]).abs() < 5e-5, "{p:?}");
        ramp += usize::from(p[0] > 0.0 && p[0] < 1.0);
    }
    assert!(ramp > 64, "only {ramp} pixels on the ramp");
    let step = check("use pattern::*;\nvolume t() -> float { aastep(position.x, position.y) }");
    let pts =
        [[0.5, 0.4, 0.0], [0.5, 0.5, 0.0], [0.5, 0.50000006, 0.0], [0.5, 0.6, 0.0], [0.0, 0.0, 0.0], [0.0, 1e-29, 0.0]];
    let got: Vec<f32> = eval_points(&step, 0, &pts, &[]).unwrap().iter().map(|v| v[0]).collect();
    assert_eq!(got, [0.0, 0.5, 1.0, 1.0, 0.5, 1.0]);
}

/// Where the inputs are ordinary the guards change nothing: `linearstep`,
/// `remap` and the spot cone's ramp in `incoming` equal the formulas they
/// replace exactly, and `triplanar_weights` (now dividing by the largest
/// component instead of the length) equals its old formula to rounding.
#[test]
fn guards_keep_ordinary_results() {
    let m = check(
        "use math::*;\nuse tex::*;\nuse scene::*;\nvolume t() -> vec4 { \
         let lo = position.x * 4.0 - 2.0; let hi = position.y * 4.0 - 2.0; let x = position.z * 6.0 - 3.0; \
         let n = position * 2.0 - 1.0; let w = pow(abs(normalize(n)), vec3(4.0)); let d = triplanar_weights(n) - w / (w.x + w.y + w.z); \
         let q = vec3(x, 0.0, lo); let tl = vec3(0.0, 2.0, 0.0) - q; \
         let spot = 1.0 / max(dot(tl, tl), 1e-4) * smoothstep(cos(radians(40.0)), cos(radians(20.0)), dot(-normalize(tl), vec3(0.0, -1.0, 0.0))); \
         vec4(linearstep(lo, hi, x) - saturate((x - lo) / (hi - lo)), remap(x, lo, hi, 0.5, 2.0) - (0.5 + (x - lo) * (2.0 - 0.5) / (hi - lo)), \
              abs(d.x) + abs(d.y) + abs(d.z), incoming(q, 2, vec3(0.0, 2.0, 0.0), vec3(0.0, -1.0, 0.0), vec2(20.0, 40.0)).amount - spot) }",
    );
    let mut x = 2463534242u32;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        x as f32 / 4_294_967_296.0
    };
    let pts: Vec<[f32; 3]> = (0..2000).map(|_| [rnd(), rnd(), rnd()]).filter(|p| (p[0] - p[1]).abs() > 1e-3).collect();
    let mut lit = 0;
    for (p, v) in pts.iter().zip(eval_points(&m, 0, &pts, &[]).unwrap()) {
        assert!(v[0] == 0.0 && v[1] == 0.0 && v[3] == 0.0, "at {p:?}: {v:?}");
        assert!(v[2] < 1e-6, "triplanar weights at {p:?} differ by {}", v[2]);
        lit += usize::from(p[2] > 0.4 && p[2] < 0.6);
    }
    assert!(lit > 100);
}

/// The guarded functions at and around their degenerate inputs (zero and
/// subnormal components, vectors along each other, equal edges, sharpness
/// below 0 and beyond any use): every result is finite, directions are unit
/// vectors, and triplanar weights sum to 1.
#[test]
fn guarded_functions_stay_finite_at_degenerate_inputs() {
    let comps = [-1.0f32, -1e-20, -1e-39, 0.0, 1e-39, 1e-31, 1e-15, 0.5, 1.0];
    let mut pts = Vec::new();
    for a in comps {
        for b in comps {
            pts.extend(comps.map(|c| [a, b, c]));
        }
    }
    for s in ["-5.0", "0.0", "0.3", "4.0", "1000.0", "1e30", "1e38"] {
        let m = check(&format!(
            "use tex::*;\nvolume t() -> vec4 {{ vec4(triplanar_weights(position, sharpness = {s}), 0.0) }}"
        ));
        for (p, v) in pts.iter().zip(eval_points(&m, 0, &pts, &[]).unwrap()) {
            assert!(v.iter().all(|c| c.is_finite() && *c >= 0.0), "sharpness {s} at {p:?}: {v:?}");
            assert!((v[0] + v[1] + v[2] - 1.0).abs() < 1e-5, "sharpness {s} at {p:?}: {v:?}");
        }
    }
    let m = check(
        "use math::*;\nuse tex::*;\nuse scene::*;\nuse surface::*;\nuse color::*;\nuse pattern::*;\nvolume t() -> vec4 { \
         let p = position; let one = length(normalize_or(p, vec3(0.0, 1.0, 0.0))) + length(decode_normal(p * 0.5 + 0.5)) \
             + length(light_to_point(p, vec3(0.0))) + length(bump_blinn(vec3(0.0, 0.0, 1.0), p, p.zxy, 1.0, 1.0)) - 4.0; \
         let uvs = spherical(p) + cylindrical(p) + direction_uv(p) + planar(vec3(1.0), p, p.zxy) + cylindrical(p, axis = 0); \
         let steps = linearstep(p.x, p.y, p.z) + remap(p.z, p.x, p.y) + aastep(p.x, p.y) + atan2_or(p.x, p.y); \
         let hsv = rgb_to_hsv(p); \
         vec4(one, uvs.x + uvs.y, steps, hsv.x + hsv.y + hsv.z + decal(vec3(0.0), vec3(0.0, 0.0, 1.0), vec3(0.0), p, p.zxy, p.y).weight) }",
    );
    for (p, v) in pts.iter().zip(eval_points(&m, 0, &pts, &[]).unwrap()) {
        assert!(v.iter().all(|c| c.is_finite()), "at {p:?}: {v:?}");
        assert!(v[0].abs() < 1e-5, "a direction that is not a unit vector at {p:?}: {}", v[0] + 4.0);
    }
}
