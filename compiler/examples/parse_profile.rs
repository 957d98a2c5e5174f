//! Runs one compile phase of the benchmark program many times, for profilers:
//! `parse_profile [parse|check|build]`.

// A profiling program reads its arguments; the no-IO rule is for the library.
#![allow(clippy::disallowed_methods)]

fn main() {
    let src = include_str!("../benches/bench.ptn");
    let phase = std::env::args().nth(1).unwrap_or_else(|| "parse".into());
    let mut n = 0;
    for _ in 0..200 {
        match phase.as_str() {
            "check" => n += patina_compiler::check("b.ptn", src, &mut patina_compiler::NoModules).diagnostics.len(),
            "build" => {
                let c = patina_compiler::check("b.ptn", src, &mut patina_compiler::NoModules);
                let e = patina_compiler::back::select_entries(&c.module, None).unwrap_or_default();
                n += patina_compiler::back::build(&c.module, &e, patina_compiler::span::FileId(0))
                    .map_or(0, |b| b.resources.len());
            }
            _ => {
                let mut d = Vec::new();
                n += patina_compiler::parser::parse(patina_compiler::span::FileId(0), src, &mut d).items.len();
            }
        }
    }
    println!("{n}");
}
