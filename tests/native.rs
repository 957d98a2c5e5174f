//! The interpreter's native kernels (`patina_runtime::set_native`) against the
//! interpreted standard library they replace: the same bits for every case
//! and example, and for each kernel's function over random inputs (a NaN
//! equals any NaN: payloads are unspecified).
//!
//! Random inputs run the kernels three times: on the widest vector code the
//! CPU has, on AVX2 where it has AVX-512 (`set_avx512(false)`), and on the
//! portable code (`set_simd(false)`, as a CPU without AVX2 runs them).
//! The switches are global, so the tests here take a lock; they live in a test
//! binary of their own so that no other test sees it flipped.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_runtime::{set_avx512, set_native, set_simd, Backend, Program, Request, Runtime, SceneOptions};
use patina_tests::{cases_dir, check_file, ptn_files};
use std::sync::Mutex;

static SWITCH: Mutex<()> = Mutex::new(());

/// Renders `request` on the CPU with native kernels on and off (the switch is read when a render prepares its program).
fn both(program: &Program, request: &Request) -> (Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let cpu = Runtime::cpu();
    set_native(true);
    let on = program.render(&cpu, Backend::Cpu, request).map(|i| i.pixels);
    set_native(false);
    let off = program.render(&cpu, Backend::Cpu, request).map(|i| i.pixels);
    set_native(true);
    (on.unwrap(), off.unwrap())
}

/// The same bits, except that any NaN equals any NaN: Rust (RFC 3514), LLVM and
/// WGSL leave NaN payloads unspecified, and a debug and a release build of the
/// interpreter itself may give different ones.
fn same(p: f32, q: f32) -> bool {
    p.to_bits() == q.to_bits() || (p.is_nan() && q.is_nan())
}

fn same_bits(a: &[[f32; 4]], b: &[[f32; 4]]) -> Option<usize> {
    a.iter().zip(b).position(|(x, y)| x.iter().zip(y).any(|(p, q)| !same(*p, *q)))
}

#[test]
fn every_case_and_example_gives_the_same_bits_with_native_kernels_on_and_off() {
    let _guard = SWITCH.lock().unwrap_or_else(|e| e.into_inner());
    let repo = cases_dir().parent().unwrap().parent().unwrap().to_path_buf();
    let mut files = ptn_files(&cases_dir().join("ok"));
    files.extend(ptn_files(&repo.join("examples")));
    let mut checked = 0;
    let mut failures = Vec::new();
    for path in &files {
        let (_, c) = check_file(path);
        let mut program = Program::from_compilation(c, path.parent().map(|p| p.to_path_buf())).unwrap();
        program.bind_declared().unwrap();
        program.bind_test_patterns();
        for i in 0..program.entry_points().len() {
            let shown = program.prepare(i, &SceneOptions::default(), 48, 48).unwrap();
            let mut r = program.request_at(shown, 48, 48);
            if program.is_volume(shown) {
                r.depth = 4;
            }
            let (on, off) = both(&program, &r);
            if let Some(k) = same_bits(&on, &off) {
                failures.push(format!(
                    "{}::{}: pixel {k}: {:?} vs {:?}",
                    path.display(),
                    program.entry_points()[shown],
                    on[k],
                    off[k]
                ));
            }
            checked += 1;
        }
    }
    assert!(checked > 50, "{checked} entry points");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Random points in a volume: small and large coordinates, negative ones,
/// values next to integers, and a few infinities and NaNs. Every fifth batch
/// of 16 points (one interpreter batch, each point a quad) lies in a small
/// neighbourhood, so that its lanes share lattice cells as an image's do
/// (the kernels take shortcuts for such lanes).
fn random_points(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut s = seed;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (mut centre, mut spread) = ([0.0f32; 3], 0.0);
    (0..n)
        .map(|i| {
            if i % 80 == 64 {
                centre = std::array::from_fn(|_| ((next() >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 64.0);
                spread = [0.02, 0.3][i / 80 % 2];
            }
            std::array::from_fn(|k| {
                let r = next();
                let unit = (r >> 40) as f32 / (1u64 << 24) as f32;
                if i % 80 >= 64 {
                    return centre[k] + (unit - 0.5) * spread;
                }
                match i % 16 {
                    0 => f32::from_bits(r as u32),
                    1 => (unit - 0.5) * 2.0e6,
                    2 => ((r >> 20) % 512) as f32 - 256.0 + [0.0, 1e-7, -1e-7, 0.5][(r % 4) as usize],
                    3 => [f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 0.0, -0.0, 1.0e30][(r % 6) as usize],
                    _ => (unit - 0.5) * 64.0,
                }
            })
        })
        .collect()
}

/// Evaluates `program` at `points` with the native kernels off, on (the
/// widest vectors the CPU has), on with AVX2 where it has AVX-512
/// (`set_avx512(false)`), and on with the portable code (`set_simd(false)`,
/// as on a CPU without AVX2), the last two on a quarter of the points each,
/// and asserts that every component has the same bits.
fn assert_native_bits(what: &str, program: &Program, request: &Request, points: &[[f32; 3]]) {
    set_native(false);
    let off = program.eval_points(request, points).unwrap();
    set_native(true);
    let on = program.eval_points(request, points).unwrap();
    set_avx512(false);
    let avx2 = program.eval_points(request, &points[..points.len() / 4]);
    set_avx512(true);
    set_simd(false);
    let portable = program.eval_points(request, &points[..points.len() / 4]);
    set_simd(true);
    for (path, native) in [("native", on), ("native AVX2", avx2.unwrap()), ("native portable", portable.unwrap())] {
        for (k, (a, b)) in native.iter().zip(&off).enumerate() {
            assert!(
                a.iter().zip(b).all(|(p, q)| same(*p, *q)),
                "{what} at {:?} ({:08x?}): {path} {a:?} ({:08x?}) vs interpreted {b:?} ({:08x?})",
                points[k],
                points[k].map(f32::to_bits),
                a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            );
        }
    }
}

#[test]
fn each_kernel_gives_its_functions_bits_over_random_inputs() {
    let _guard = SWITCH.lock().unwrap_or_else(|e| e.into_inner());
    let count: usize = std::env::var("PATINA_NATIVE_POINTS").ok().and_then(|v| v.parse().ok()).unwrap_or(1 << 17);
    let functions = [
        ("perlin", "noise::perlin(position)"),
        ("simplex", "noise::simplex(position)"),
        ("fbm", "noise::fbm(position, 7)"),
        // Octaves, lacunarity and gain differ per lane: none, over the cap of 16, negative.
        (
            "fbm lanes",
            "noise::fbm(position, int(position.y * 0.7), 1.0 + fract(position.z), 0.3 + 0.4 * fract(position.x))",
        ),
        ("worley f1", "cellular::worley(position).f1"),
        ("worley f2", "cellular::worley(position, jitter = 0.6).f2"),
        ("worley id", "bitcast_float(cellular::worley(position).id)"),
        ("worley point", "dot(cellular::worley(position, jitter = fract(position.y)).point, vec3(1.0, 7.0, 49.0))"),
        // Lanes with another metric: the batch runs the Patina function.
        ("worley metrics", "cellular::worley(position, metric = int(position.x) & 1).f2"),
    ];
    for (name, body) in functions {
        let program =
            Program::compile("k.ptn", &format!("use noise;\nuse cellular;\nvolume k() -> float {{ {body} }}")).unwrap();
        let points = random_points(count, 0x9e37_79b9_7f4a_7c15 ^ name.len() as u64);
        assert_native_bits(name, &program, &program.request("k", 1, 1).unwrap(), &points);
    }
}

/// A texture of `w x h` texels with its mip chain, every texel and channel different.
fn test_texture(w: u32, h: u32) -> std::sync::Arc<patina_runtime::Texture> {
    let texels = (0..w * h)
        .map(|i| {
            let v = (i.wrapping_mul(2_654_435_761) >> 8) as f32 / 16_777_216.0;
            [v, 1.0 - v * v, (i % w) as f32 / w as f32, 0.25 + v * 0.5]
        })
        .collect();
    let space = patina_compiler::tir::ColorSpace::Linear;
    std::sync::Arc::new(patina_runtime::Texture::from_texels(w, h, texels, space).unwrap())
}

#[test]
fn texture_taps_give_their_functions_bits_over_random_inputs() {
    let _guard = SWITCH.lock().unwrap_or_else(|e| e.into_inner());
    let count: usize = std::env::var("PATINA_NATIVE_POINTS").ok().and_then(|v| v.parse().ok()).unwrap_or(1 << 17);
    // Per lane: coordinates anywhere (NaN and infinities too), levels of detail
    // below, inside and past the chain, every mip and wrap mode (5 is not one:
    // it clamps), wrap_v of -1 ("as wrap"), and a border colour.
    let args = "let m = abs(position * vec3(7.0, 11.0, 13.0)); \
        let wrap = int(m.x) % 6; let wrap_v = int(m.y) % 7 - 1; let mip = int(m.z) % 3; \
        let border = vec4(0.5, -1.0, position.z, 2.0);";
    let functions = [
        // Nearest or bilinear in every lane: the kernel runs.
        ("taps", "int(m.y * 3.0) & 1"),
        // A few lanes with other filters (bicubic, B-spline, quintic, smart): those batches run the Patina function.
        ("taps other filters", "select(int(m.y * 3.0) & 1, int(m.x) % 6, fract(m.z) < 0.05)"),
    ];
    for (w, h) in [(37, 23), (64, 32), (1, 1)] {
        for (name, filter) in functions {
            let src = format!(
                "use tex::*;\nvolume k(t: texture2d) -> vec4 {{ {args} \
                 sample_level(t, position.xy, position.z * 0.4, filter = {filter}, mip = mip, wrap = wrap, wrap_v = wrap_v, border = border) }}"
            );
            let program = Program::compile("k.ptn", &src).unwrap();
            let points = random_points(count / 32, 0x51ed_270b_27d9_5a3c ^ u64::from(w));
            let r = program.request("k", 1, 1).unwrap();
            let r = Request { textures: vec![(0, test_texture(w, h))], ..r };
            assert_native_bits(&format!("{name} on {w}x{h}"), &program, &r, &points);
        }
    }
}

/// The kernel's path for batches that share their modes (literal filter, mip
/// and wrap modes, as most programs write them), over random coordinates and
/// levels of detail: every mode but `BORDER` (which takes the per-lane path), each filter, each mip mode.
#[test]
fn texture_taps_with_literal_modes_give_their_functions_bits() {
    let _guard = SWITCH.lock().unwrap_or_else(|e| e.into_inner());
    let count: usize = std::env::var("PATINA_NATIVE_POINTS").ok().and_then(|v| v.parse().ok()).unwrap_or(1 << 17);
    let textures = [(37, 23), (64, 32)].map(|(w, h)| test_texture(w, h));
    for filter in 0..2 {
        for mip in 0..3 {
            for (wrap, wrap_v) in [(0, -1), (1, 2), (2, 4), (4, 0), (5, 1), (0, 3)] {
                // Levels of detail: most batches read one level, some two, and clustered batches share one (0 or 1.25)
                // bit for bit; coordinates near the image and far out.
                let src = format!(
                    "use tex::*;\nvolume k(t: texture2d) -> vec4 {{ \
                     sample_level(t, position.xy * select(1.0, 0.01, position.z > 0.0), \
                     select(select(0.0, 1.25, position.x > 0.0), fract(position.z) * 4.0, position.y > 0.0), \
                     filter = {filter}, mip = {mip}, wrap = {wrap}, wrap_v = {wrap_v}) }}"
                );
                let program = Program::compile("k.ptn", &src).unwrap();
                for tex in &textures {
                    let points = random_points(count / 512, 0x2f1c_9a77 ^ (filter * 31 + mip * 7 + wrap) as u64);
                    let r = Request { textures: vec![(0, tex.clone())], ..program.request("k", 1, 1).unwrap() };
                    let what = format!("filter {filter}, mip {mip}, wrap ({wrap}, {wrap_v})");
                    assert_native_bits(&what, &program, &r, &points);
                }
            }
        }
    }
}
