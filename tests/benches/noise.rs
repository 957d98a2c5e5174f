//! The CPU interpreter against peers, side by side in one run, on a 1024 x 1024
//! grid: fbm of 6 octaves of 3D Perlin noise (ours, the `noise` crate's
//! `Fbm<Perlin>` and fastnoise-lite's FBm), the same in 2D (with a hand-written
//! Rust loop of our algorithm), single 3D Perlin, 3D simplex and exact 3D
//! Worley F1 against both crates, and the marble example end to end; ours on 1
//! and 2 threads, and with the native kernels (`patina_runtime::set_native`)
//! on and off. Prints Msamples/s and the ratios the goals are stated in.
//!
//! Whole processes too, when a release build of the `patina` binary is there
//! (`cargo build --release -p patina-cli`): `patina render FILE --size N -o
//! out.png` on one thread, for fbm, Perlin, simplex and Worley at 1024 and
//! 2048, against this benchmark's own executable run as the peer's program
//! (`PATINA_PEER=...`: the peer's noise over the grid, written as an 8-bit
//! grey PNG, as `patina` writes a float result).
//!
//! Run with `cargo bench -p patina-tests --bench noise` (with `PATINA_BENCH_QUICK=1`,
//! only the interleaved medians; with `PATINA_BENCH_WHOLE_ONLY=1`, only the whole processes).

#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

mod common;
use common::{checked, medians};

/// A checked program ready to render.
fn program(src: &str) -> Program {
    Program::new(checked(src))
}

use criterion::Criterion;
use noise::{MultiFractal, NoiseFn};
use patina_runtime::{Backend, Program, Request, Runtime};

#[path = "../../runtime/reference/perlin_table.rs"]
mod perlin_table;

const N: u32 = 1024;
/// Lattice cells across the grid, the same for every implementation.
const SCALE: f32 = 16.0;

fn coord(i: u32) -> f32 {
    (i as f32 + 0.5) / N as f32 * SCALE
}

/// Renders a checked program on a pool of 1 or 2 threads (compiling it for the interpreter included).
fn ours(program: &Program, threads: usize) -> f32 {
    ours_with(program, threads, true)
}

/// [`ours`], with the native kernels on or off (the switch is read when the render prepares its program).
fn ours_with(program: &Program, threads: usize, native: bool) -> f32 {
    patina_runtime::set_native(native);
    static POOLS: std::sync::OnceLock<[rayon::ThreadPool; 2]> = std::sync::OnceLock::new();
    let pools = POOLS.get_or_init(|| [1, 2].map(|n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap()));
    let cpu = Runtime::cpu();
    let img = pools[threads - 1].install(|| program.render(&cpu, Backend::Cpu, &Request::new(0, N, N)).unwrap());
    patina_runtime::set_native(true);
    img.pixels.iter().map(|p| p[0]).sum()
}

const OUR_FBM: &str = "use noise::{fbm};\ntexture b() -> float { fbm(uv * 16.0, octaves = 6) }";
const OUR_FBM3: &str = "use noise::{fbm};\ntexture b() -> float { fbm(vec3(uv * 16.0, 0.5), octaves = 6) }";
const OUR_PERLIN3: &str = "use noise::{perlin};\ntexture b() -> float { perlin(vec3(uv * 16.0, 0.5)) }";
const OUR_SIMPLEX3: &str = "use noise::{simplex};\ntexture b() -> float { simplex(vec3(uv * 16.0, 0.5)) }";
const OUR_WORLEY3: &str = "use cellular::{worley};\ntexture b() -> float { worley(vec3(uv * 16.0, 0.5)).f1 }";
/// The 2x2x2-cell approximation, the same search the `noise` crate's Worley makes.
const OUR_WORLEY3_FAST: &str =
    "use cellular::{worley_fast};\ntexture b() -> float { worley_fast(vec3(uv * 16.0, 0.5)) }";

/// Perlin's improved noise in 2D and fbm written directly in Rust, the algorithm of `stdlib/noise.ptn`.
mod hand {
    fn p(i: i32) -> i32 {
        i32::from(super::perlin_table::PERM[(i & 255) as usize])
    }
    /// The gradient as the standard library computes it: a table of 16 directions.
    const GX: [f32; 16] = [1., -1., 1., -1., 1., -1., 1., -1., 0., 0., 0., 0., 1., 0., -1., 0.];
    const GY: [f32; 16] = [1., 1., -1., -1., 0., 0., 0., 0., 1., -1., 1., -1., 1., -1., 1., -1.];
    fn grad2(h: i32, x: f32, y: f32) -> f32 {
        let h = (h & 15) as usize;
        GX[h] * x + GY[h] * y
    }
    /// The `z = 0` slice from its four corners, as `perlin(vec2)` in the standard library.
    pub fn perlin2(x: f32, y: f32) -> f32 {
        let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
        let mix = |a: f32, b: f32, t: f32| a * (1.0 - t) + b * t;
        let (fx, fy) = (x.floor(), y.floor());
        let (xi, yi) = ((fx as i32) & 255, (fy as i32) & 255);
        let (x, y) = (x - fx, y - fy);
        let (u, v) = (fade(x), fade(y));
        let (a, b) = (p(xi) + yi, p(xi + 1) + yi);
        mix(
            mix(grad2(p(p(a)), x, y), grad2(p(p(b)), x - 1.0, y), u),
            mix(grad2(p(p(a + 1)), x, y - 1.0), grad2(p(p(b + 1)), x - 1.0, y - 1.0), u),
            v,
        )
    }
    pub fn fbm(x: f32, y: f32) -> f32 {
        let (mut sum, mut amp, mut q) = (0.0, 1.0, (x, y));
        for _ in 0..6 {
            sum += amp * perlin2(q.0, q.1);
            q = (q.0 * 2.0, q.1 * 2.0);
            amp *= 0.5;
        }
        sum
    }
}

fn grid(f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = 0.0;
    for j in 0..N {
        for i in 0..N {
            acc += f(coord(i), coord(j));
        }
    }
    acc
}

fn noise_rs_fbm() -> f32 {
    let fbm = noise::Fbm::<noise::Perlin>::new(0).set_octaves(6);
    grid(|x, y| fbm.get([f64::from(x), f64::from(y)]) as f32)
}

fn noise_rs_fbm3() -> f32 {
    let fbm = noise::Fbm::<noise::Perlin>::new(0).set_octaves(6);
    grid(|x, y| fbm.get([f64::from(x), f64::from(y), 0.5]) as f32)
}

fn fastnoise(fractal: bool, three_d: bool) -> f32 {
    let mut n = fastnoise_lite::FastNoiseLite::new();
    n.set_noise_type(Some(fastnoise_lite::NoiseType::Perlin));
    n.set_frequency(Some(1.0));
    if fractal {
        n.set_fractal_type(Some(fastnoise_lite::FractalType::FBm));
        n.set_fractal_octaves(Some(6));
    }
    if three_d {
        grid(|x, y| n.get_noise_3d(x, y, 0.5))
    } else {
        grid(|x, y| n.get_noise_2d(x, y))
    }
}

fn noise_rs_simplex3() -> f32 {
    let p = noise::OpenSimplex::new(0);
    grid(|x, y| p.get([f64::from(x), f64::from(y), 0.5]) as f32)
}

fn noise_rs_worley3() -> f32 {
    let w = noise::Worley::new(0).set_return_type(noise::core::worley::ReturnType::Distance);
    grid(|x, y| w.get([f64::from(x), f64::from(y), 0.5]) as f32)
}

fn fastnoise_3d(kind: fastnoise_lite::NoiseType) -> f32 {
    let mut n = fastnoise_lite::FastNoiseLite::new();
    n.set_noise_type(Some(kind));
    n.set_frequency(Some(1.0));
    grid(|x, y| n.get_noise_3d(x, y, 0.5))
}

fn noise_rs_perlin3() -> f32 {
    let p = noise::Perlin::new(0);
    grid(|x, y| p.get([f64::from(x), f64::from(y), 0.5]) as f32)
}

/// The noises timed as whole processes: the printed name, the noise's name in `PATINA_PEER`, our source.
const WHOLE: [(&str, &str, &str); 4] = [
    ("fbm6 3D", "fbm", OUR_FBM3),
    ("perlin 3D", "perlin", OUR_PERLIN3),
    ("simplex 3D", "simplex", OUR_SIMPLEX3),
    ("worley 3D F1", "worley", OUR_WORLEY3),
];

/// Runs as a peer's whole program when `PATINA_PEER` names one (`<noise>-<peer>`,
/// the noise `fbm`, `perlin`, `simplex` or `worley`, the peer `fastnoise` or
/// `noise-rs`): its noise over a `PATINA_PEER_SIZE` grid (1024 unless set), written to the
/// PNG file named by `PATINA_PEER_OUT`, as in-process above.
fn peer_program() -> bool {
    let Ok(which) = std::env::var("PATINA_PEER") else { return false };
    let out = std::env::var("PATINA_PEER_OUT").unwrap();
    let n: u32 = std::env::var("PATINA_PEER_SIZE").map_or(N, |s| s.parse().unwrap());
    let (noise, peer) = which.split_once('-').unwrap();
    assert!(WHOLE.iter().any(|w| w.1 == noise) && ["fastnoise", "noise-rs"].contains(&peer), "no peer `{which}`");
    let rs: Box<dyn NoiseFn<f64, 3>> = match noise {
        "fbm" => Box::new(noise::Fbm::<noise::Perlin>::new(0).set_octaves(6).set_frequency(1.0)),
        "perlin" => Box::new(noise::Perlin::new(0)),
        "simplex" => Box::new(noise::OpenSimplex::new(0)),
        _ => Box::new(noise::Worley::new(0).set_return_type(noise::core::worley::ReturnType::Distance)),
    };
    let mut fnl = fastnoise_lite::FastNoiseLite::new();
    fnl.set_frequency(Some(1.0));
    fnl.set_noise_type(Some(match noise {
        "simplex" => fastnoise_lite::NoiseType::OpenSimplex2,
        "worley" => fastnoise_lite::NoiseType::Cellular,
        _ => fastnoise_lite::NoiseType::Perlin,
    }));
    if noise == "fbm" {
        fnl.set_fractal_type(Some(fastnoise_lite::FractalType::FBm));
        fnl.set_fractal_octaves(Some(6));
    }
    let coord = |i: u32| (i as f32 + 0.5) / n as f32 * SCALE;
    let f = |x: f32, y: f32| -> f32 {
        if peer == "noise-rs" {
            rs.get([f64::from(x), f64::from(y), 0.5]) as f32
        } else {
            fnl.get_noise_3d(x, y, 0.5)
        }
    };
    let img = image::GrayImage::from_fn(n, n, |i, j| {
        image::Luma([((f(coord(i), coord(j)) * 0.5 + 0.5).clamp(0.0, 1.0) * 255.0).round() as u8])
    });
    img.save(out).unwrap();
    true
}

/// Whole processes, one thread each, at 1024x1024 and 2048x2048: `patina
/// render` of each noise against the peers' programs, in interleaved rounds.
fn whole_processes() {
    let patina = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../target/release/patina"));
    if !patina.exists() {
        println!("\nwhole processes: skipped (build the binary with `cargo build --release -p patina-cli`)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("patina-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out.png");
    let me = std::env::current_exe().unwrap();
    for size in [1024u32, 2048] {
        let mut runs: Vec<Box<dyn FnMut() -> f32>> = Vec::new();
        for (_, noise, src) in WHOLE {
            let file = dir.join(format!("{noise}.ptn"));
            std::fs::write(&file, src).unwrap();
            let ours_out = out.clone();
            runs.push(Box::new(move || {
                let status = std::process::Command::new(patina)
                    .args([
                        "render",
                        file.to_str().unwrap(),
                        "--size",
                        &size.to_string(),
                        "-o",
                        ours_out.to_str().unwrap(),
                    ])
                    .env("RAYON_NUM_THREADS", "1")
                    .status()
                    .unwrap();
                assert!(status.success());
                0.0
            }));
            for peer in ["fastnoise", "noise-rs"] {
                let (me, out) = (me.clone(), out.clone());
                runs.push(Box::new(move || {
                    let status = std::process::Command::new(&me)
                        .env("PATINA_PEER", format!("{noise}-{peer}"))
                        .env("PATINA_PEER_SIZE", size.to_string())
                        .env("PATINA_PEER_OUT", &out)
                        .status()
                        .unwrap();
                    assert!(status.success());
                    0.0
                }));
            }
        }
        let mut tasks: Vec<&mut dyn FnMut() -> f32> =
            runs.iter_mut().map(|r| r.as_mut() as &mut dyn FnMut() -> f32).collect();
        let m = medians(5, &mut tasks);
        println!(
            "\nwhole processes, {size}x{size} 8-bit grey PNG, one thread (medians of 5 interleaved rounds, seconds):"
        );
        for (k, (name, _, _)) in WHOLE.iter().enumerate() {
            let [ours, fnl, nrs] = [m[3 * k], m[3 * k + 1], m[3 * k + 2]];
            println!(
                "  {name:13} patina {ours:.3}   fastnoise-lite {fnl:.3}   noise-rs {nrs:.3}   ratio to the faster peer {:.2}x (goal >= 1.5)",
                fnl.min(nrs) / ours
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    if peer_program() {
        return;
    }
    // `PATINA_BENCH_WHOLE_ONLY=1`: only the whole processes.
    if std::env::var_os("PATINA_BENCH_WHOLE_ONLY").is_some() {
        whole_processes();
        return;
    }
    let marble = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/marble.ptn")).unwrap();
    let (fbm, perlin3, marble) = (program(OUR_FBM), program(OUR_PERLIN3), program(&marble));
    let (simplex3, worley3, worley3_fast) = (program(OUR_SIMPLEX3), program(OUR_WORLEY3), program(OUR_WORLEY3_FAST));
    let fbm3 = program(OUR_FBM3);
    let mut c = Criterion::default().sample_size(10).configure_from_args();
    // `PATINA_BENCH_QUICK=1` skips the criterion statistics and prints only the interleaved medians.
    if std::env::var_os("PATINA_BENCH_QUICK").is_none() {
        let mut g = c.benchmark_group("noise 1024x1024");
        g.bench_function("patina fbm6, 1 thread", |b| b.iter(|| ours(&fbm, 1)));
        g.bench_function("patina fbm6, 2 threads", |b| b.iter(|| ours(&fbm, 2)));
        g.bench_function("noise-rs Fbm<Perlin> 6", |b| b.iter(noise_rs_fbm));
        g.bench_function("fastnoise-lite FBm Perlin 6", |b| b.iter(|| fastnoise(true, false)));
        g.bench_function("hand-written Rust fbm6", |b| b.iter(|| grid(hand::fbm)));
        g.bench_function("patina perlin3, 1 thread", |b| b.iter(|| ours(&perlin3, 1)));
        g.bench_function("noise-rs Perlin 3D", |b| b.iter(noise_rs_perlin3));
        g.bench_function("fastnoise-lite Perlin 3D", |b| b.iter(|| fastnoise(false, true)));
        g.bench_function("patina marble, 1 thread", |b| b.iter(|| ours(&marble, 1)));
        g.finish();
        c.final_summary();
    }

    let ms = |secs: f64| f64::from(N * N) / secs / 1e6;
    let m = medians(
        7,
        &mut [
            &mut || ours(&fbm, 1),
            &mut || ours(&fbm, 2),
            &mut noise_rs_fbm,
            &mut || fastnoise(true, false),
            &mut || grid(hand::fbm),
            &mut || ours(&perlin3, 1),
            &mut noise_rs_perlin3,
            &mut || fastnoise(false, true),
            &mut || ours(&marble, 1),
            &mut || ours(&simplex3, 1),
            &mut noise_rs_simplex3,
            &mut || fastnoise_3d(fastnoise_lite::NoiseType::OpenSimplex2),
            &mut || ours(&worley3, 1),
            &mut noise_rs_worley3,
            &mut || fastnoise_3d(fastnoise_lite::NoiseType::Cellular),
            &mut || ours(&worley3_fast, 1),
            &mut || ours(&fbm3, 1),
            &mut || ours(&fbm3, 2),
            &mut || ours_with(&fbm3, 1, false),
            &mut noise_rs_fbm3,
            &mut || fastnoise(true, true),
            &mut || ours_with(&perlin3, 1, false),
        ],
    );
    let [fbm1, fbm2, nrs, fnl, hand, p3, nrs3, fnl3, marble1, s3, nrs_s3, fnl_s3, w3, nrs_w3, fnl_w3, w3f, f3, f3_2, f3_off, nrs_f3, fnl_f3, p3_off] =
        m[..]
    else {
        unreachable!()
    };
    println!("\nMsamples/s on a {N}x{N} grid (medians of 7 interleaved rounds):");
    println!("  patina fbm6:          {:7.2} (1 thread)  {:7.2} (2 threads)", ms(fbm1), ms(fbm2));
    println!("  noise-rs Fbm<Perlin>: {:7.2}", ms(nrs));
    println!("  fastnoise-lite FBm:   {:7.2}", ms(fnl));
    println!("  hand-written Rust:    {:7.2}", ms(hand));
    println!("  patina perlin3:       {:7.2}   noise-rs {:7.2}   fastnoise-lite {:7.2}", ms(p3), ms(nrs3), ms(fnl3));
    println!("  patina marble:        {:7.2}", ms(marble1));
    println!(
        "  patina simplex3:      {:7.2}   noise-rs OpenSimplex {:7.2}   fastnoise-lite OpenSimplex2 {:7.2}",
        ms(s3),
        ms(nrs_s3),
        ms(fnl_s3)
    );
    println!(
        "  patina worley3 F1:    {:7.2}   noise-rs Worley {:7.2}   fastnoise-lite Cellular {:7.2}",
        ms(w3),
        ms(nrs_w3),
        ms(fnl_w3)
    );
    println!("  patina worley_fast:   {:7.2}   (2x2x2 cells, as noise-rs searches)", ms(w3f));
    println!(
        "  patina fbm6 3D:       {:7.2} (1 thread)  {:7.2} (2 threads)  {:7.2} (native kernels off)   noise-rs {:7.2}   fastnoise-lite {:7.2}",
        ms(f3),
        ms(f3_2),
        ms(f3_off),
        ms(nrs_f3),
        ms(fnl_f3)
    );
    println!("  patina perlin3, native kernels off: {:7.2}", ms(p3_off));
    // Times: a larger ratio of the faster peer's time to ours is better.
    let faster = |a: f64, b: f64| a.min(b);
    println!("ratios to the faster peer, one thread (goal >= 1.5; native kernels on / off):");
    println!("  fbm6 3D:    {:.2}x / {:.2}x", faster(nrs_f3, fnl_f3) / f3, faster(nrs_f3, fnl_f3) / f3_off);
    println!("  perlin 3D:  {:.2}x / {:.2}x", faster(nrs3, fnl3) / p3, faster(nrs3, fnl3) / p3_off);
    println!("  simplex 3D: {:.2}x", faster(nrs_s3, fnl_s3) / s3);
    println!("  worley 3D:  {:.2}x (exact, 27 cells)", faster(nrs_w3, fnl_w3) / w3);
    println!("  2-thread speed-up, fbm6 3D: {:.2}x (goal >= 1.8)", f3 / f3_2);
    println!("ratios (earlier goals):");
    println!("  fbm vs noise-rs:        {:.2}x (>= 2)", nrs / fbm1);
    println!("  fbm vs fastnoise-lite:  {:.2}x (>= 1.5)", fnl / fbm1);
    println!("  fbm vs hand-written:    {:.0}% (>= 60%)", hand / fbm1 * 100.0);
    println!("  2-thread speed-up:      {:.2}x (>= 1.9)", fbm1 / fbm2);
    println!("  worley3 vs noise-rs:    {:.2}x exact 27 cells, {:.2}x worley_fast (>= 1.0)", nrs_w3 / w3, nrs_w3 / w3f);
    println!("  worley3 vs fastnoise:   {:.2}x (>= 0.9)", fnl_w3 / w3);
    println!("  simplex3 vs noise-rs:   {:.2}x", nrs_s3 / s3);
    whole_processes();
}
