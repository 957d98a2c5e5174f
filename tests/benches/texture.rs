//! Image texturing on the CPU interpreter, beside simple references in the
//! same run: bilinear, trilinear and 16x anisotropic sampling of a 1024 x 1024
//! texture over a 1024 x 1024 image (against hand-written Rust bilinear and
//! trilinear loops over the same texels, which sum the samples and write no image), and building the mip chain and the summed-area
//! table of a 4096 x 4096 image (against the `image` crate's resize to half
//! size, one level, with its triangle filter). Prints medians of interleaved
//! rounds and the ratios.
//!
//! Run with `cargo bench -p patina-tests --bench texture`.

#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

mod common;
use common::{checked, medians};

use patina_compiler::tir::ColorSpace;
use patina_runtime::Texture;
use patina_runtime::{Backend, Program, Request, Runtime};
use std::sync::Arc;

const N: u32 = 1024;

fn texels(n: u32) -> Vec<[f32; 4]> {
    (0..n * n)
        .map(|i| {
            let v = (i.wrapping_mul(2_654_435_761) >> 8) as f32 / 16_777_216.0;
            [v, 1.0 - v, (i % n) as f32 / n as f32, 1.0]
        })
        .collect()
}

/// Renders a checked program sampling `t` over a 1024 x 1024 image on one
/// thread (its preparation for the interpreter included, as in the noise bench).
fn ours(program: &Program, t: &Arc<Texture>) -> f32 {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    let pool = POOL.get_or_init(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap());
    let r = Request { textures: vec![(0, Arc::clone(t))], ..Request::new(0, N, N) };
    let img = pool.install(|| program.render(&Runtime::cpu(), Backend::Cpu, &r).unwrap());
    img.pixels.iter().map(|p| p[0]).sum()
}

/// Bilinear sampling with repeat wrap written directly in Rust, at the same coordinates as `BILINEAR`.
fn hand_bilinear(t: &Texture) -> f32 {
    let l = &t.levels[0];
    let (w, h) = (l.width as i32, l.height as i32);
    let mut sum = 0.0;
    for y in 0..N {
        for x in 0..N {
            let (u, v) = ((x as f32 + 0.5) / N as f32 * 1.7, (y as f32 + 0.5) / N as f32 * 1.7);
            let (sx, sy) = (u * w as f32 - 0.5, v * h as f32 - 0.5);
            let (fx, fy) = (sx - sx.floor(), sy - sy.floor());
            let (x0, y0) = (sx.floor() as i32, sy.floor() as i32);
            let at = |x: i32, y: i32| l.texels[(y.rem_euclid(h) * w + x.rem_euclid(w)) as usize];
            let mut c = [0.0f32; 4];
            for (k, o) in c.iter_mut().enumerate() {
                let top = at(x0, y0)[k] * (1.0 - fx) + at(x0 + 1, y0)[k] * fx;
                let bottom = at(x0, y0 + 1)[k] * (1.0 - fx) + at(x0 + 1, y0 + 1)[k] * fx;
                *o = top * (1.0 - fy) + bottom * fy;
            }
            sum += c[0];
        }
    }
    sum
}

/// Repeat-wrapped bilinear sampling of one level, written directly in Rust.
fn bilinear_level(l: &patina_runtime::Level, u: f32, v: f32) -> f32 {
    let (w, h) = (l.width as i32, l.height as i32);
    let (sx, sy) = (u * w as f32 - 0.5, v * h as f32 - 0.5);
    let (fx, fy) = (sx - sx.floor(), sy - sy.floor());
    let (x0, y0) = (sx.floor() as i32, sy.floor() as i32);
    let at = |x: i32, y: i32| l.texels[(y.rem_euclid(h) * w + x.rem_euclid(w)) as usize][0];
    let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
    let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// Trilinear sampling of the receding plane of `trilinear` written directly in
/// Rust: the level of detail from the differences to the next pixel across
/// and down, then two bilinear levels blended.
fn hand_trilinear(t: &Texture) -> f32 {
    let size = t.levels[0].width as f32;
    let top = (t.levels.len() - 1) as f32;
    let plane = |x: f32, y: f32| {
        let (u, v) = (x / N as f32, y / N as f32);
        let z = 1.0 / (v + 0.02).max(0.02);
        ((u - 0.5) * z, z)
    };
    let mut sum = 0.0;
    for y in 0..N {
        for x in 0..N {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let p = plane(px, py);
            let (a, b) = (plane(px + 1.0, py), plane(px, py + 1.0));
            let len = |q: (f32, f32)| ((q.0 - p.0) * size).hypot((q.1 - p.1) * size);
            let lod = len(a).max(len(b)).max(1e-5).log2().clamp(0.0, top);
            let l0 = lod.floor();
            let c0 = bilinear_level(&t.levels[l0 as usize], p.0, p.1);
            let c = if lod > l0 {
                c0 + (bilinear_level(&t.levels[l0 as usize + 1], p.0, p.1) - c0) * (lod - l0)
            } else {
                c0
            };
            sum += c;
        }
    }
    sum
}

fn main() {
    let tex = Arc::new(Texture::from_texels(N, N, texels(N), ColorSpace::Linear).unwrap());
    let program = |src: &str| Program::new(checked(src));
    let bilinear = program("use tex::*;\ntexture b(t: texture2d) -> float { sample_level(t, uv * 1.7, 0.0).r }");
    // A receding plane, so every pixel's footprint spans two levels and is elongated.
    let plane = "let z = 1.0 / max(uv.y + 0.02, 0.02); let p = vec2((uv.x - 0.5) * z, z);";
    let trilinear = program(&format!("use tex::*;\ntexture b(t: texture2d) -> float {{ {plane} sample(t, p).r }}"));
    let aniso =
        program(&format!("use tex::*;\ntexture b(t: texture2d) -> float {{ {plane} sample(t, p, aniso = 16).r }}"));
    let m = medians(
        5,
        &mut [
            &mut || ours(&bilinear, &tex),
            &mut || hand_bilinear(&tex),
            &mut || ours(&trilinear, &tex),
            &mut || ours(&aniso, &tex),
            &mut || hand_trilinear(&tex),
        ],
    );
    let ms = |s: f64| f64::from(N * N) / s / 1e6;
    println!("\nsampling a 1024x1024 texture over a 1024x1024 image, 1 thread (Msamples/s, medians of 5):");
    println!("  patina bilinear:            {:7.2}", ms(m[0]));
    println!("  hand-written Rust bilinear: {:7.2}   patina at {:.0}%", ms(m[1]), m[1] / m[0] * 100.0);
    println!("  patina trilinear:           {:7.2}", ms(m[2]));
    println!("  hand-written Rust trilinear:{:7.2}   patina at {:.0}%", ms(m[4]), m[4] / m[2] * 100.0);
    println!("  patina 16x anisotropic:     {:7.2}   ({:.1}x the trilinear time)", ms(m[3]), m[3] / m[2]);

    const BIG: u32 = 4096;
    let big = texels(BIG);
    let rgba = image::Rgba32FImage::from_raw(BIG, BIG, big.iter().flatten().copied().collect()).unwrap();
    let m = medians(
        3,
        &mut [
            &mut || Texture::from_texels(BIG, BIG, big.clone(), ColorSpace::Linear).unwrap().levels.len() as f32,
            &mut || Texture::from_texels(BIG, BIG, big.clone(), ColorSpace::SummedArea).unwrap().levels[0].texels[5][0],
            &mut || {
                let half = image::imageops::resize(&rgba, BIG / 2, BIG / 2, image::imageops::FilterType::Triangle);
                half.as_raw()[0]
            },
            &mut || big.clone()[7][0],
        ],
    );
    println!("\nbuilding from a 4096x4096 RGBA f32 image (seconds, medians of 3; each includes copying the input):");
    println!("  patina mip chain (13 levels):       {:.3}", m[0]);
    println!("  patina summed-area table:           {:.3}", m[1]);
    println!("  image crate resize to 2048, Triangle: {:.3}   (one level, no input copy)", m[2]);
    println!("  the whole chain, less the copy, takes {:.2}x the time of that one resize", (m[0] - m[3]) / m[2]);
    println!("  copying the input alone:            {:.3}", m[3]);
}
