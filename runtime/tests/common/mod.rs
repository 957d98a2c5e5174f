//! Helpers the runtime's test files share.

/// The typed IR of a one-file program, which must check cleanly.
pub fn check(src: &str) -> patina_compiler::tir::Module {
    let c = patina_compiler::check("t.ptn", src, &mut patina_compiler::NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    c.module
}
