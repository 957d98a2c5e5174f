//! Failures inside naga come back as internal-error diagnostics, not panics.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::back::{self, Target};
use patina_compiler::span::FileId;
use patina_compiler::{check, naga, Code, NoModules};

const PROGRAM: &str = "texture t(k: float = 2.0) -> float { uv.x * k }";

#[test]
fn a_module_naga_rejects_is_an_internal_error_with_the_naga_message() {
    let c = check("t.ptn", PROGRAM, &mut NoModules);
    let mut module = back::lower::lower(&c.module, &[0]).module;
    // Corrupt the callable function: claim it returns a bool.
    let bool_ty = module
        .types
        .insert(naga::Type { name: None, inner: naga::TypeInner::Scalar(naga::Scalar::BOOL) }, naga::Span::UNDEFINED);
    let (_, f) = module.functions.iter_mut().find(|(_, f)| f.name.as_deref() == Some("t")).expect("callable");
    f.result = Some(naga::FunctionResult { ty: bool_ty, binding: None });
    let d = back::validate(&module, FileId(0)).expect_err("naga must reject it");
    assert_eq!(d.code, Code::Internal);
    assert!(d.message.starts_with("internal compiler error: naga rejected the lowered module"), "{}", d.message);
}

#[test]
fn glsl_of_a_multi_entry_module_without_an_entry_is_an_error_value() {
    let src = "texture a() -> float { uv.x }\ntexture b() -> float { uv.y }";
    let c = check("t.ptn", src, &mut NoModules);
    let built = back::build(&c.module, &[0, 1], FileId(0)).expect("build");
    let err = back::write(&built, Target::Glsl, None, FileId(0)).expect_err("needs an entry");
    assert!(err.message.contains("choose one with --entry"), "{}", err.message);
    assert!(back::write(&built, Target::Glsl, Some("b"), FileId(0)).is_ok());
}

#[test]
fn entry_selection_names_what_exists() {
    let c = check("t.ptn", "texture a() -> float { uv.x }", &mut NoModules);
    assert_eq!(back::select_entries(&c.module, None), Ok(vec![0]));
    let err = back::select_entries(&c.module, Some("zz")).expect_err("unknown entry");
    assert_eq!(err, "no entry point `zz`; the file has: a");
    let lib = check("l.ptn", "pub fn f(x: float) -> float { x }", &mut NoModules);
    assert!(back::select_entries(&lib.module, None).is_err());
}
