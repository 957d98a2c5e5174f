//! Helpers the runtime's test files share, over the public API.

#![allow(dead_code)]

use patina_runtime::compiler::tir::{ConstValue, Module};
use patina_runtime::{Backend, Error, Image, Program, Request, Runtime, Texture};
use std::sync::Arc;

/// The typed IR of a one-file program, which must check cleanly.
pub fn check(src: &str) -> Module {
    let c = patina_compiler::check("t.ptn", src, &mut patina_compiler::NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    c.module
}

/// Renders `r` on the CPU interpreter.
pub fn render_cpu(module: &Module, r: &Request) -> Result<Image, Error> {
    Program::new(module.clone()).render(&Runtime::cpu(), Backend::Cpu, r)
}

/// Evaluates entry point `entry` at `points` on the CPU.
pub fn eval_points(
    module: &Module,
    entry: usize,
    points: &[[f32; 3]],
    overrides: &[(usize, ConstValue)],
) -> Result<Vec<Vec<f32>>, Error> {
    eval_points_with(module, entry, points, overrides, &[])
}

/// [`eval_points`] with textures bound by parameter index.
pub fn eval_points_with(
    module: &Module,
    entry: usize,
    points: &[[f32; 3]],
    overrides: &[(usize, ConstValue)],
    textures: &[(usize, Arc<Texture>)],
) -> Result<Vec<Vec<f32>>, Error> {
    let r = Request { overrides: overrides.to_vec(), textures: textures.to_vec(), ..Request::new(entry, 1, 1) };
    Program::new(module.clone()).eval_points(&r, points)
}

/// The GPU the tests share (see `Runtime::shared_for_tests`).
pub fn gpu() -> Option<&'static Runtime> {
    Runtime::shared_for_tests()
}

/// Renders `r` on the shared GPU, with its timings.
pub fn render_gpu(runtime: &Runtime, module: &Module, r: &Request) -> Result<(Image, patina_runtime::Timing), Error> {
    let rendered = Program::new(module.clone()).render_with(runtime, Backend::Gpu, r, &|_, _| {})?;
    Ok((rendered.image, rendered.timing.unwrap_or_default()))
}
