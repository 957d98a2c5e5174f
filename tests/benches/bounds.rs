//! The bounded interpreter (docs/ACCURACY.md) against the plain one in the same
//! run: fbm of 6 octaves and the marble example at 256 x 256, one thread, medians
//! of 5 interleaved rounds. Prints Msamples/s and the slowdown, whose goal is at
//! most 3x.
//!
//! Run with `cargo bench -p patina-tests --bench bounds`.

#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

mod common;
use common::{checked, medians};

use patina_runtime::{Backend, Profile, Program, Request, Runtime};

const N: u32 = 256;
const FBM: &str = "use noise::{fbm};\ntexture b() -> float { fbm(uv * 16.0, octaves = 6) }";

fn main() {
    let marble = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/marble.ptn")).unwrap();
    let (fbm, marble) = (Program::new(checked(FBM)), Program::new(checked(&marble)));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let cpu = Runtime::cpu();
    let r = Request::new(0, N, N);
    let plain = |p: &Program| pool.install(|| p.render(&cpu, Backend::Cpu, &r).unwrap().pixels[0][0]);
    let bounded = |p: &Program| pool.install(|| p.render_bounded(&r, Profile::Practical).unwrap().bounds[0][0]);
    let m =
        medians(5, &mut [&mut || plain(&fbm), &mut || bounded(&fbm), &mut || plain(&marble), &mut || bounded(&marble)]);
    let ms = |s: f64| f64::from(N * N) / s / 1e6;
    println!("\nMsamples/s at {N}x{N}, 1 thread (medians of 5 interleaved rounds):");
    println!("  fbm6:   plain {:7.2}   bounded {:7.2}", ms(m[0]), ms(m[1]));
    println!("  marble: plain {:7.2}   bounded {:7.2}", ms(m[2]), ms(m[3]));
    println!("slowdown of the bounded mode (goal <= 3x):");
    println!("  fbm6:   {:.1}x", m[1] / m[0]);
    println!("  marble: {:.1}x", m[3] / m[2]);
}
