//! Generates the parser from `grammar/patina.lalrpop` into `OUT_DIR`.

// A build script reads its environment; the crate's no-IO rule is for the library.
#![allow(clippy::disallowed_methods)]

fn main() {
    println!("cargo:rerun-if-changed=../grammar/patina.lalrpop");
    let out_dir = std::env::var("OUT_DIR").unwrap_or_else(|_| ".".to_string());
    let result = lalrpop::Configuration::new()
        .set_in_dir("../grammar")
        .set_out_dir(out_dir)
        .emit_rerun_directives(true)
        .process();
    if let Err(e) = result {
        eprintln!("lalrpop failed: {e}");
        std::process::exit(1);
    }
}
