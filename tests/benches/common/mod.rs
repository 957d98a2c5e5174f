//! What the benchmarks share; each uses some of it.

#![allow(dead_code)]

use criterion::black_box;
use std::time::Instant;

/// Runs every task `rounds` times, interleaved (task 1, task 2, ..., then again),
/// so a slower or faster phase of a busy machine affects all alike; returns
/// each task's median time in seconds.
pub fn medians(rounds: usize, tasks: &mut [&mut dyn FnMut() -> f32]) -> Vec<f64> {
    let mut t = vec![Vec::new(); tasks.len()];
    for _ in 0..rounds {
        for (k, task) in tasks.iter_mut().enumerate() {
            let s = Instant::now();
            black_box(task());
            t[k].push(s.elapsed().as_secs_f64());
        }
    }
    t.iter_mut()
        .map(|v| {
            v.sort_by(f64::total_cmp);
            v[rounds / 2]
        })
        .collect()
}

/// A checked program; checking is outside the timed region, as building a peer's noise object is.
pub fn checked(src: &str) -> patina_compiler::tir::Module {
    let c = patina_compiler::check("bench.ptn", src, &mut patina_compiler::NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    c.module
}
