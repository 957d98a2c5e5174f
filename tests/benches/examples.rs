//! Every example of the gallery rendered at 512 x 512 on the CPU, one thread,
//! with the interpreter's native kernels on and off (`set_native`), in
//! interleaved rounds: that no program gets slower with them, and how much
//! faster the ones that call kernel functions get. Materials are rendered in
//! their declared scenes, as `patina render` shows them.
//!
//! Run with `cargo bench -p patina-tests --bench examples`.

#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

mod common;
use common::medians;

use patina_runtime::{set_native, Backend, Program, Request, Runtime, SceneOptions};

fn main() {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples"));
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ptn"))
        .collect();
    files.sort();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let cpu = Runtime::cpu();
    println!("512x512, one thread, medians of 5 interleaved rounds (ms): native kernels off, on, off / on");
    let (mut total_off, mut total_on) = (0.0, 0.0);
    for path in files {
        let mut program = Program::load(&path).unwrap();
        program.bind_declared().unwrap();
        let entry = program.default_entry().unwrap();
        let size = if program.is_volume(entry) { 128 } else { 512 };
        let shown = program.prepare(entry, &SceneOptions::default(), size, size).unwrap();
        let mut request: Request = program.request_at(shown, size, size);
        if program.is_volume(shown) {
            request.depth = 16;
        }
        let render = |native: bool| {
            set_native(native);
            let img = pool.install(|| program.render(&cpu, Backend::Cpu, &request).unwrap());
            set_native(true);
            img.pixels[0][0]
        };
        let m = medians(5, &mut [&mut || render(false), &mut || render(true)]);
        total_off += m[0];
        total_on += m[1];
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        println!("  {name:16} {:8.1} {:8.1}   {:.2}x", m[0] * 1e3, m[1] * 1e3, m[0] / m[1]);
    }
    println!("  {:16} {:8.1} {:8.1}   {:.2}x", "all", total_off * 1e3, total_on * 1e3, total_off / total_on);
}
