//! The GPU path, measured: pipeline creation, render throughput at 1024x1024
//! (readback included) for fbm and marble, and the overhead of one submission
//! (a 2x2 render). The CPU interpreter renders the same images in the same run
//! for comparison. On lavapipe this is a correctness gate, not a speed claim;
//! on a real GPU the same command measures it.
//!
//! Run with `cargo bench -p patina-tests --bench gpu`.

#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

mod common;
use common::checked;

use patina_runtime::{Backend, Program, Request, Runtime};
use std::time::Instant;

const N: u32 = 1024;

fn median(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[runs / 2]
}

fn main() {
    let gpu = match Runtime::new() {
        Ok(g) => g,
        Err(e) => {
            println!("no GPU adapter, nothing to measure: {e}");
            return;
        }
    };
    let info = gpu.adapter().map(|i| format!("{} ({:?})", i.name, i.backend)).unwrap_or_default();
    println!("adapter: {info}");
    let marble = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/marble.ptn")).unwrap();
    let programs = [
        ("fbm6", checked("use noise::{fbm};\ntexture b() -> float { fbm(uv * 16.0, octaves = 6) }")),
        ("marble", checked(&marble)),
    ];
    let ms = |secs: f64| f64::from(N * N) / secs / 1e6;
    let tiny = Request::new(0, 2, 2);
    for (name, module) in &programs {
        // A new program makes its pipeline again; the runtime measures that part of the render.
        let mut creations: Vec<f64> = (0..3)
            .map(|_| {
                let fresh = Program::new(module.clone());
                fresh.render_with(&gpu, Backend::Gpu, &tiny, &|_, _| {}).unwrap().timing.unwrap().pipeline_seconds
            })
            .collect();
        creations.sort_by(f64::total_cmp);
        let create = creations[1];
        let program = Program::new(module.clone());
        let r = Request::new(0, N, N);
        let mut subs = 0;
        let on_gpu = median(3, || {
            subs = program.render_with(&gpu, Backend::Gpu, &r, &|_, _| {}).unwrap().timing.unwrap().submissions;
        });
        let on_cpu = median(3, || {
            program.render(&gpu, Backend::Cpu, &r).unwrap();
        });
        println!(
            "{name:8} pipeline creation {:7.1} ms   GPU {:7.2} Msamples/s ({subs} submissions)   CPU interpreter {:7.2} Msamples/s   GPU/CPU {:.2}x",
            create * 1e3,
            ms(on_gpu),
            ms(on_cpu),
            on_cpu / on_gpu
        );
    }
    let program = Program::new(programs[0].1.clone());
    let overhead = median(21, || {
        program.render(&gpu, Backend::Gpu, &tiny).unwrap();
    });
    println!("one submission (a 2x2 render, buffers, readback): {:.2} ms", overhead * 1e3);
}
