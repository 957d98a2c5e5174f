//! The CPU interpreter against Rust's own results, on the semantics the
//! language reference fixes: intrinsics, integer rules, derivatives, divergent
//! control flow and the step budget.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
use common::render_cpu;
use patina_compiler::{check, NoModules};
use patina_runtime::{eval_expression, Request};

#[path = "../reference/perlin_table.rs"]
mod perlin_table;

fn value(expr: &str) -> String {
    eval_expression(expr).unwrap_or_else(|e| panic!("{expr}: {e}")).1
}

fn float(expr: &str) -> f32 {
    value(expr).parse::<f32>().unwrap_or_else(|_| panic!("{expr} is not a float: {}", value(expr)))
}

#[test]
fn transcendentals_match_libm_to_the_bit() {
    let cases: &[(&str, f32)] = &[
        ("sin(0.5)", libm::sinf(0.5)),
        ("cos(2.0)", libm::cosf(2.0)),
        ("tan(0.3)", libm::tanf(0.3)),
        ("asin(0.5)", libm::asinf(0.5)),
        ("acos(0.25)", libm::acosf(0.25)),
        ("atan(3.0)", libm::atanf(3.0)),
        ("atan2(1.0, -2.0)", libm::atan2f(1.0, -2.0)),
        ("sinh(0.7)", libm::sinhf(0.7)),
        ("cosh(0.7)", libm::coshf(0.7)),
        ("tanh(0.7)", libm::tanhf(0.7)),
        ("pow(2.0, 0.5)", libm::powf(2.0, 0.5)),
        ("exp(1.5)", libm::expf(1.5)),
        ("exp2(3.3)", libm::exp2f(3.3)),
        ("log(10.0)", libm::logf(10.0)),
        ("log2(10.0)", libm::log2f(10.0)),
        ("sqrt(2.0)", libm::sqrtf(2.0)),
        ("inverseSqrt(4.0)", 0.5),
        ("fma(2.0, 3.0, 1.0)", 7.0),
    ];
    for (expr, want) in cases {
        assert_eq!(float(expr).to_bits(), want.to_bits(), "{expr}");
    }
}

#[test]
fn rounding_and_ranges() {
    let cases: &[(&str, f32)] = &[
        ("round(2.5)", 2.0),
        ("round(3.5)", 4.0),
        ("round(-2.5)", -2.0),
        ("floor(-1.5)", -2.0),
        ("ceil(-1.5)", -1.0),
        ("trunc(-1.7)", -1.0),
        ("fract(-0.25)", 0.75),
        ("sign(-3.0)", -1.0),
        ("sign(0.0)", 0.0),
        ("abs(-2.5)", 2.5),
        ("min(1.0, 2.0)", 1.0),
        ("max(1.0, 2.0)", 2.0),
        ("clamp(5.0, 0.0, 1.0)", 1.0),
        ("saturate(-0.5)", 0.0),
        ("mix(2.0, 4.0, 0.25)", 2.5),
        ("step(0.5, 0.5)", 1.0),
        ("step(0.5, 0.4)", 0.0),
        ("smoothstep(0.0, 1.0, 0.25)", 0.15625),
        ("length(vec2(3.0, 4.0))", 5.0),
        ("distance(vec3(1.0, 2.0, 3.0), vec3(1.0, 2.0, 5.0))", 2.0),
        ("dot(vec3(1.0, 2.0, 3.0), vec3(4.0, 5.0, 6.0))", 32.0),
        ("determinant(mat2(1.0, 2.0, 3.0, 4.0))", -2.0),
        ("determinant(mat3(2.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 4.0))", 24.0),
        ("degrees(3.14159265)", 180.0),
        ("1.0 % 0.75", 0.25),
        ("-7.0 % 2.0", -1.0),
    ];
    for (expr, want) in cases {
        let got = float(expr);
        assert!((got - want).abs() <= 1e-5, "{expr}: got {got}, want {want}");
    }
}

#[test]
fn vector_functions() {
    assert_eq!(value("cross(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0))"), "vec3(0.0, 0.0, 1.0)");
    assert_eq!(value("normalize(vec2(3.0, 4.0))"), "vec2(0.6, 0.8)");
    assert_eq!(value("reflect(vec2(1.0, -1.0), vec2(0.0, 1.0))"), "vec2(1.0, 1.0)");
    assert_eq!(value("refract(vec2(0.0, -1.0), vec2(0.0, 1.0), 1.0)"), "vec2(0.0, -1.0)");
    assert_eq!(value("faceForward(vec2(0.0, 1.0), vec2(0.0, -1.0), vec2(0.0, 1.0))"), "vec2(0.0, 1.0)");
    assert_eq!(value("mix(vec2(0.0), vec2(4.0, 8.0), 0.25)"), "vec2(1.0, 2.0)");
    assert_eq!(value("clamp(vec3(-1.0, 0.5, 2.0), 0.0, 1.0)"), "vec3(0.0, 0.5, 1.0)");
    assert_eq!(value("step(0.5, vec2(0.2, 0.8))"), "vec2(0.0, 1.0)");
    assert_eq!(value("select(vec2(1.0), vec2(2.0), bvec2(true, false))"), "vec2(2.0, 1.0)");
    assert_eq!(value("any(bvec3(false, true, false))"), "true");
    assert_eq!(value("all(bvec2(true, false))"), "false");
    assert_eq!(value("transpose(mat2(1.0, 2.0, 3.0, 4.0))[0]"), "vec2(1.0, 3.0)");
    assert_eq!(value("mat2(1.0, 2.0, 3.0, 4.0) * vec2(1.0, 1.0)"), "vec2(4.0, 6.0)");
    assert_eq!(value("vec2(1.0, 1.0) * mat2(1.0, 2.0, 3.0, 4.0)"), "vec2(3.0, 7.0)");
}

#[test]
fn integer_rules_follow_wgsl() {
    // `uv` is zero in a probe, so `z` is a runtime zero the checker cannot fold.
    let z = "let z = int(uv.x);";
    assert_eq!(value(&format!("{z} 7 / z")), "7");
    assert_eq!(value(&format!("{z} 7 % z")), "0");
    assert_eq!(value(&format!("{z} (-2147483647 - 1 + z) / (-1 + z)")), "-2147483648");
    assert_eq!(value(&format!("{z} (-2147483647 - 1 + z) % (-1 + z)")), "0");
    assert_eq!(value(&format!("{z} (2147483647 + z) + 1")), "-2147483648");
    assert_eq!(value(&format!("{z} -7 / (2 + z)")), "-3");
    assert_eq!(value(&format!("{z} -7 % (2 + z)")), "-1");
    assert_eq!(value(&format!("{z} 1 << (33 + z)")), "2");
    assert_eq!(value(&format!("{z} -16 >> (2 + z)")), "-4");
    assert_eq!(value("let u = uint(uv.x); 0xffffffffu + u + 1u"), "0u");
    assert_eq!(value("countOneBits(0xf0u)"), "4u");
    assert_eq!(value("reverseBits(1u)"), "2147483648u");
    assert_eq!(value("bitcast_uint(1.0)"), "1065353216u");
    assert_eq!(value("int(-2.9)"), "-2");
    // WGSL's rule: saturation at the closest value also representable in f32.
    assert_eq!(value("int(1e20)"), "2147483520");
    assert_eq!(value("uint(1e20)"), "4294967040u");
    assert_eq!(value("uint(-5.0)"), "0u");
    assert_eq!(value(&format!("{z} let a = [10, 20, 30]; a[z - 5] + a[z + 9]")), "40");
}

#[test]
fn pcg_hash_matches_the_reference() {
    fn pcg(v: u32) -> u32 {
        let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
        let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
        (word >> 22) ^ word
    }
    for v in [0u32, 1, 42, 0xdead_beef, u32::MAX] {
        assert_eq!(value(&format!("pcg({v}u)")), format!("{}u", pcg(v)), "pcg({v})");
    }
}

fn render(src: &str, w: u32, h: u32) -> Vec<[f32; 4]> {
    let c = check("t.ptn", src, &mut NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    render_cpu(&c.module, &Request::new(0, w, h)).expect("renders").pixels
}

#[test]
fn derivatives_are_fine_differences_within_quads() {
    let px = render("texture t() -> float { dx(uv.x * 8.0) }", 64, 4);
    assert!(px.iter().all(|p| (p[0] - 8.0 / 64.0).abs() < 1e-6), "{:?}", &px[..4]);
    let py = render("texture t() -> float { dy(uv.y * uv.y) }", 8, 8);
    // Fine: each column of a quad has its own difference of the squares of its two rows.
    let v = |y: f32| ((y + 0.5) / 8.0).powi(2);
    assert!((py[0][0] - (v(1.0) - v(0.0))).abs() < 1e-6);
    assert!((py[8 * 2][0] - (v(3.0) - v(2.0))).abs() < 1e-6);
    let fw = render("texture t() -> float { fwidth(uv.x * 4.0 + uv.y * 2.0) }", 16, 16);
    assert!(fw.iter().all(|p| (p[0] - (4.0 / 16.0 + 2.0 / 16.0)).abs() < 1e-6));
}

#[test]
fn divergent_control_flow_retires_lanes() {
    let src = "
texture t() -> float {
    if uv.x < 0.25 { return 1.0; }
    var n = 0;
    for i in 0..64 {
        if float(i) >= uv.x * 64.0 { break; }
        if i % 2 == 1 { continue; }
        n += 1;
    }
    float(n)
}";
    let px = render(src, 64, 2);
    for x in 0..64u32 {
        let u = (x as f32 + 0.5) / 64.0;
        let want = if u < 0.25 { 1.0 } else { (0..64).filter(|&i| (i as f32) < u * 64.0 && i % 2 == 0).count() as f32 };
        assert_eq!(px[x as usize][0], want, "pixel {x}");
    }
}

#[test]
fn runaway_loops_hit_the_step_budget() {
    let src = "
texture t() -> float {
    var s = 0.0;
    for i in 0..65536 { for j in 0..65536 { for k in 0..65536 { s += 1.0; } } }
    s
}";
    let c = check("t.ptn", src, &mut NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    let r = Request { step_budget: 100_000, ..Request::new(0, 2, 2) };
    let err = render_cpu(&c.module, &r).expect_err("must stop");
    assert!(matches!(err, patina_runtime::Error::Eval(_)), "a stop is an evaluation error: {err:?}");
    let err = err.to_string();
    assert!(err.contains("stopped after 100000 steps"), "{err}");
}

#[test]
fn absurd_sizes_are_refused() {
    let c = check("t.ptn", "texture t() -> float { 1.0 }", &mut NoModules);
    for (w, h, d) in [(0, 10, 1), (20000, 10, 1), (10, 16385, 1), (16384, 16384, 2)] {
        let r = Request { depth: d, ..Request::new(0, w, h) };
        assert!(render_cpu(&c.module, &r).is_err(), "{w}x{h}x{d}");
    }
}

#[test]
fn marble_statistics_snapshot() {
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/marble.ptn")).unwrap();
    let px = render(&src, 96, 64);
    let mut text = String::from("marble 96x64, linear RGBA\n");
    for (k, name) in ["r", "g", "b", "a"].iter().enumerate() {
        let vals: Vec<f32> = px.iter().map(|p| p[k]).collect();
        let mean = vals.iter().sum::<f32>() / vals.len() as f32;
        let min = vals.iter().copied().fold(f32::INFINITY, f32::min);
        let max = vals.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        text.push_str(&format!("{name}: mean {mean:.4} min {min:.4} max {max:.4}\n"));
    }
    insta::assert_snapshot!("marble_stats", text);
}

/// Ken Perlin's reference improved noise (2002), in double precision.
fn perlin_reference(x: f64, y: f64, z: f64) -> f64 {
    let p = |i: i32| i32::from(perlin_table::PERM[(i & 255) as usize]);
    let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let lerp = |t: f64, a: f64, b: f64| a + t * (b - a);
    let grad = |hash: i32, x: f64, y: f64, z: f64| {
        let h = hash & 15;
        let u = if h < 8 { x } else { y };
        let v = if h < 4 {
            y
        } else if h == 12 || h == 14 {
            x
        } else {
            z
        };
        (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
    };
    let (fx, fy, fz) = (x.floor(), y.floor(), z.floor());
    let (xi, yi, zi) = ((fx as i32) & 255, (fy as i32) & 255, (fz as i32) & 255);
    let (x, y, z) = (x - fx, y - fy, z - fz);
    let (u, v, w) = (fade(x), fade(y), fade(z));
    let a = p(xi) + yi;
    let (aa, ab) = (p(a) + zi, p(a + 1) + zi);
    let b = p(xi + 1) + yi;
    let (ba, bb) = (p(b) + zi, p(b + 1) + zi);
    lerp(
        w,
        lerp(
            v,
            lerp(u, grad(p(aa), x, y, z), grad(p(ba), x - 1.0, y, z)),
            lerp(u, grad(p(ab), x, y - 1.0, z), grad(p(bb), x - 1.0, y - 1.0, z)),
        ),
        lerp(
            v,
            lerp(u, grad(p(aa + 1), x, y, z - 1.0), grad(p(ba + 1), x - 1.0, y, z - 1.0)),
            lerp(u, grad(p(ab + 1), x, y - 1.0, z - 1.0), grad(p(bb + 1), x - 1.0, y - 1.0, z - 1.0)),
        ),
    )
}

#[test]
fn perlin_matches_the_2002_reference() {
    let c = check("t.ptn", "use noise::{perlin};\nvolume t() -> float { perlin(position) }", &mut NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    // A deterministic spread of points, negative and far from the origin included.
    let mut points = Vec::new();
    let mut s = 12345u32;
    let mut next = || {
        s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (s >> 8) as f32 / 16_777_216.0
    };
    for _ in 0..4000 {
        points.push([next() * 512.0 - 256.0, next() * 64.0 - 32.0, next() * 8.0]);
    }
    let ours = common::eval_points(&c.module, 0, &points, &[]).expect("evaluates");
    let mut worst = 0.0f64;
    for (p, v) in points.iter().zip(&ours) {
        let want = perlin_reference(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        worst = worst.max((f64::from(v[0]) - want).abs());
    }
    assert!(worst < 2e-6, "largest difference from the reference: {worst}");
}

#[test]
fn perlin_2d_is_the_z0_slice_of_perlin_3d() {
    let src = "use noise::{perlin};\ntexture t() -> vec2 { let q = (uv - 0.5) * 300.0; vec2(perlin(q), perlin(vec3(q, 0.0))) }";
    for px in render(src, 96, 80) {
        assert_eq!(px[0], px[1]);
    }
}

#[test]
fn vector_and_portable_lane_loops_agree_to_the_bit() {
    let marble = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/marble.ptn")).unwrap();
    let src = "use noise::{fbm, perlin};\nuse hash::{pcg};\ntexture t() -> vec4 { \
        let q = uv * 37.0 - 11.0; \
        vec4(fbm(q, octaves = 6), perlin(vec3(q, uv.y * 5.0)), float(pcg(uvec2(ivec2(q * 9.0))) >> 8u), floor(q.x) / q.y) }";
    for program in [marble.as_str(), src] {
        patina_runtime::set_simd(false);
        let portable = render(program, 70, 30);
        patina_runtime::set_simd(true);
        let vector = render(program, 70, 30);
        let bits = |px: &[[f32; 4]]| px.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&portable), bits(&vector));
    }
}

#[test]
fn progress_reaches_the_total() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let c = check("t.ptn", "texture t() -> float { uv.x }", &mut NoModules);
    let (calls, last_total, max_done) = (AtomicUsize::new(0), AtomicUsize::new(0), AtomicUsize::new(0));
    let program = patina_runtime::Program::new(c.module);
    let runtime = patina_runtime::Runtime::cpu();
    let request = Request::new(0, 40, 9);
    let img = program
        .render_with(&runtime, patina_runtime::Backend::Cpu, &request, &|done, total| {
            calls.fetch_add(1, Ordering::Relaxed);
            last_total.store(total, Ordering::Relaxed);
            max_done.fetch_max(done, Ordering::Relaxed);
        })
        .expect("renders")
        .image;
    assert_eq!(img.pixels.len(), 40 * 9);
    // Nine rows are five strips of two rows; each reports once.
    assert_eq!(calls.load(Ordering::Relaxed), 5);
    assert_eq!(last_total.load(Ordering::Relaxed), 5);
    assert_eq!(max_done.load(Ordering::Relaxed), 5);
}

/// `render_encoded` quantizes as it renders (no float image): its files must be
/// the bytes of the rendered image's, for every format and output shape, at
/// sizes whose quads and batches do not divide the image, volumes and a slice range included.
#[test]
fn files_encoded_while_rendering_are_the_image_files() {
    use patina_runtime::{Backend, FileFormat, Program, Runtime};
    let programs = [
        "texture t() -> float { sin(uv.x * 40.0) * 0.6 + uv.y - 0.2 }",
        "texture t() -> vec2 { uv * 1.5 - 0.25 }",
        "texture t() -> color { color(uv.x, uv.y * uv.y, 1.0 - uv.x) }",
        "texture t() -> vec4 { vec4(uv, 0.5, uv.x * uv.y * 2.0) }",
        "volume v() -> float { position.z + position.x * 0.5 - 0.25 }",
    ];
    let formats = [FileFormat::Png, FileFormat::Png16, FileFormat::Exr, FileFormat::Raw, FileFormat::Ktx2];
    let cpu = Runtime::cpu();
    for src in programs {
        let p = Program::compile("t.ptn", src).unwrap();
        let volume = src.starts_with("volume");
        let mut requests = vec![Request::new(0, 37, 23), Request::new(0, 70, 1), Request::new(0, 1, 3)];
        if volume {
            for r in &mut requests {
                r.depth = 5;
            }
            requests.push(Request { slices: Some(1..4), ..requests[0].clone() });
        }
        for r in &requests {
            let image = p.render(&cpu, Backend::Cpu, r).unwrap();
            for format in formats {
                let file = p.render_encoded(&cpu, Backend::Cpu, r, &|_, _| {}, format).unwrap();
                assert_eq!(
                    file.bytes,
                    image.encode(format).unwrap(),
                    "{src} {}x{}x{} {format:?}",
                    r.width,
                    r.height,
                    r.depth
                );
            }
        }
    }
}
