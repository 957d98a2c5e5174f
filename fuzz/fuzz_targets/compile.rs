//! The whole compile: a program that checks clean also builds a naga module
//! that passes naga's validator with every flag, and every writer (WGSL,
//! SPIR-V, GLSL for each entry point, MSL, HLSL) accepts it.

#![no_main]

use libfuzzer_sys::fuzz_target;
use patina_compiler::back::{self, Target};
use patina_compiler::span::FileId;

fuzz_target!(|data: &[u8]| {
    let c = patina_compiler::check_bytes("fuzz.ptn", data, &mut patina_compiler::NoModules);
    assert!(!c.diagnostics.iter().any(|d| d.code == patina_compiler::Code::Internal), "{}", c.render());
    if c.has_errors() || c.module.entry_points.is_empty() {
        return;
    }
    let all: Vec<usize> = (0..c.module.entry_points.len()).collect();
    let built = match back::build(&c.module, &all, FileId(0)) {
        Ok(b) => b,
        Err(d) => panic!("a clean program did not build: {}", c.render_one(&d)),
    };
    for t in [Target::Wgsl, Target::Spirv, Target::Msl, Target::Hlsl] {
        if let Err(d) = back::write(&built, t, None, FileId(0)) {
            panic!("{t:?}: {}", c.render_one(&d));
        }
    }
    for (i, e) in c.module.entry_points.iter().enumerate() {
        let one = back::build(&c.module, &[i], FileId(0)).unwrap_or_else(|d| panic!("{}: {}", e.name, c.render_one(&d)));
        if let Err(d) = back::write(&one, Target::Glsl, Some(&e.name), FileId(0)) {
            panic!("GLSL {}: {}", e.name, c.render_one(&d));
        }
    }
});
