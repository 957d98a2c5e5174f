//! The front end on any bytes: lexing, parsing and checking never panic,
//! and never report an internal error (E9999).

#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let c = patina_compiler::check_bytes("fuzz.ptn", data, &mut patina_compiler::NoModules);
    assert!(
        !c.diagnostics.iter().any(|d| d.code == patina_compiler::Code::Internal),
        "internal error: {}",
        c.render()
    );
});
