//! Times each compile phase on a ~200-line program, and in the same run
//! naga's own WGSL parse + validate of the WGSL we emit, printing the ratio of
//! our whole source-to-validated-WGSL-plus-SPIR-V path to naga's.
//!
//! Run with `cargo bench -p patina-compiler --bench compile`.

#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

use criterion::{black_box, Criterion};
use patina_compiler::back::{self, Output, Target};
use patina_compiler::naga;
use patina_compiler::span::FileId;
use std::time::{Duration, Instant};

const SOURCE: &str = include_str!("bench.ptn");

fn full_path() -> (String, Vec<u32>) {
    let c = patina_compiler::check("bench.ptn", SOURCE, &mut patina_compiler::NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    let entries = back::select_entries(&c.module, None).unwrap();
    let built = back::build(&c.module, &entries, FileId(0)).expect("build");
    let Output::Text(wgsl) = back::write(&built, Target::Wgsl, None, FileId(0)).expect("wgsl") else { panic!() };
    let Output::Binary(spv) = back::write(&built, Target::Spirv, None, FileId(0)).expect("spirv") else { panic!() };
    (wgsl, spv)
}

fn naga_parse_validate(wgsl: &str) -> naga::valid::ModuleInfo {
    let module = naga::front::wgsl::parse_str(wgsl).expect("naga parses our WGSL");
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .expect("naga validates our WGSL")
}

fn phases(c: &mut Criterion) {
    let compilation = patina_compiler::check("bench.ptn", SOURCE, &mut patina_compiler::NoModules);
    let entries = back::select_entries(&compilation.module, None).unwrap();
    let built = back::build(&compilation.module, &entries, FileId(0)).unwrap();
    let (wgsl, _) = full_path();

    let mut g = c.benchmark_group("compile");
    g.bench_function("lex", |b| {
        b.iter(|| {
            let mut d = Vec::new();
            black_box(patina_compiler::lexer::lex(FileId(0), black_box(SOURCE), &mut d).tokens.len())
        })
    });
    g.bench_function("parse (lex + parse)", |b| {
        b.iter(|| {
            let mut d = Vec::new();
            black_box(patina_compiler::parser::parse(FileId(0), black_box(SOURCE), &mut d).items.len())
        })
    });
    g.bench_function("check (with the stdlib modules it uses)", |b| {
        b.iter(|| black_box(patina_compiler::check("bench.ptn", black_box(SOURCE), &mut patina_compiler::NoModules)))
    });
    g.bench_function("lower to naga", |b| b.iter(|| black_box(back::lower::lower(&compilation.module, &entries))));
    let lowered = back::lower::lower(&compilation.module, &entries).module;
    g.bench_function("naga validate (lowered module)", |b| {
        b.iter(|| {
            naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
                .validate(black_box(&lowered))
                .unwrap()
        })
    });
    g.bench_function("build (lower, validate, compact, validate)", |b| {
        b.iter(|| black_box(back::build(&compilation.module, &entries, FileId(0)).unwrap()))
    });
    g.bench_function("emit WGSL", |b| {
        b.iter(|| black_box(back::write(&built, Target::Wgsl, None, FileId(0)).unwrap()))
    });
    g.bench_function("emit SPIR-V", |b| {
        b.iter(|| black_box(back::write(&built, Target::Spirv, None, FileId(0)).unwrap()))
    });
    g.bench_function("patina: source to validated WGSL + SPIR-V", |b| b.iter(|| black_box(full_path())));
    g.bench_function("naga: parse + validate our WGSL", |b| {
        b.iter(|| black_box(naga_parse_validate(black_box(&wgsl))))
    });
    g.finish();
}

/// Median wall time of `f` over `runs` runs.
fn median(runs: usize, mut f: impl FnMut()) -> Duration {
    let mut times: Vec<Duration> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .collect();
    times.sort();
    times[runs / 2]
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    phases(&mut c);
    c.final_summary();
    let (wgsl, spv) = full_path();
    let ours = median(101, || {
        black_box(full_path());
    });
    let naga_time = median(101, || {
        black_box(naga_parse_validate(&wgsl));
    });
    println!(
        "\nbench.ptn: {} source lines -> {} WGSL lines, {} SPIR-V words",
        SOURCE.lines().count(),
        wgsl.lines().count(),
        spv.len()
    );
    println!("patina source -> validated WGSL + SPIR-V: {:.3} ms (median of 101)", ours.as_secs_f64() * 1e3);
    println!("naga WGSL parse + validate of that WGSL:  {:.3} ms (median of 101)", naga_time.as_secs_f64() * 1e3);
    println!("ratio patina / naga: {:.2}", ours.as_secs_f64() / naga_time.as_secs_f64());
}
