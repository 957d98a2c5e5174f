//! The `patina` command line as a user runs it: exit codes, output formats
//! and IO errors.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn patina(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_patina")).args(args).output().expect("run patina")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn case(path: &str) -> String {
    repo().join("tests/cases").join(path).display().to_string()
}

fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("patina-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("write temp file");
    path
}

#[test]
fn clean_program_exits_zero_and_prints_nothing() {
    let out = patina(&["check", &repo().join("examples/marble.ptn").display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty() && out.stdout.is_empty());
}

#[test]
fn errors_exit_one_with_rendered_diagnostics() {
    let out = patina(&["check", &case("err/E0200_type_mismatch.ptn")]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("error[E0200]: expected `float`, found `vec2`"), "{err}");
    assert!(err.contains("^^^^^^^^^ this is `vec2`"), "{err}");
    assert!(err.contains("2 error(s), 0 warning(s)"), "{err}");
}

#[test]
fn warnings_alone_exit_zero() {
    let out = patina(&["check", &case("err/W0001_unused_variable.ptn")]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("warning[W0001]"));
}

#[test]
fn several_files_report_all_and_fail_if_any_fails() {
    let out = patina(&["check", &case("ok/loops.ptn"), &case("err/E0215_break_outside_loop.ptn")]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("E0215"));
}

#[test]
fn json_format_is_machine_readable() {
    let out = patina(&["check", "--format", "json", &case("err/E0100_unknown_name.ptn")]);
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let items = v.as_array().expect("an array");
    assert_eq!(items.len(), 3);
    let first = &items[0];
    assert_eq!(first["code"], "E0100");
    assert_eq!(first["severity"], "error");
    assert_eq!(first["message"], "unknown name `lenght`");
    assert_eq!(first["line"], 3);
    assert_eq!(first["column"], 5);
    assert!(first["end"].as_u64() > first["start"].as_u64());
    assert_eq!(first["notes"][0], "did you mean `length`?");
    assert!(first["file"].as_str().is_some_and(|f| f.ends_with("E0100_unknown_name.ptn")));
}

#[test]
fn json_labels_carry_positions() {
    let out = patina(&["check", "--format", "json", &case("err/E0104_duplicate_definition.ptn")]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let label = &v[0]["labels"][0];
    assert_eq!(label["message"], "first declared here");
    assert_eq!(label["line"], 3);
}

#[test]
fn emit_tir_prints_the_typed_ir() {
    let out = patina(&["check", "--emit", "tir", &case("ok/control_flow.ptn")]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("fn#1 main::pick(x#0: float) -> float {"), "{text}");
}

#[test]
fn missing_file_is_a_usage_error() {
    let out = patina(&["check", "/definitely/not/here.ptn"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("error: cannot read /definitely/not/here.ptn"), "{err}");
}

#[test]
fn directory_is_a_usage_error() {
    let out = patina(&["check", &repo().join("examples").display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a directory"));
}

#[test]
fn non_utf8_source_is_a_usage_error() {
    let path = scratch("latin1.ptn", b"texture t() -> float { 1.0 } // caf\xe9\n");
    let out = patina(&["check", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is not valid UTF-8 (first bad byte at offset 35)"), "{err}");
}

#[test]
fn oversized_source_is_e0005() {
    let path = scratch("big.ptn", &vec![b' '; (1 << 20) + 10]);
    let out = patina(&["check", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains("error[E0005]: source file is 1048586 bytes, the limit is 1048576"));
}

#[test]
fn user_modules_load_from_the_importing_files_directory() {
    let dir = std::env::temp_dir().join(format!("patina-cli-mods-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    std::fs::write(dir.join("stripes.ptn"), "pub fn stripes(x: float) -> float { fract(x * 8.0) }\n").expect("write");
    std::fs::write(dir.join("main.ptn"), "use stripes::{stripes};\ntexture t() -> float { stripes(uv.x) }\n")
        .expect("write");
    let out = patina(&["check", &dir.join("main.ptn").display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let out = patina(&["check", &scratch("lonely.ptn", b"use nowhere::{x};\n").display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("error[E0102]: no module named `nowhere`"));
}

#[test]
fn bad_usage_exits_two() {
    assert_eq!(patina(&["check"]).status.code(), Some(2));
    assert_eq!(patina(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(patina(&["check", "--format", "yaml", "x.ptn"]).status.code(), Some(2));
    assert_eq!(patina(&["--help"]).status.code(), Some(0));
}

#[test]
fn every_example_checks_cleanly() {
    let examples = repo().join("examples");
    let mut n = 0;
    for entry in std::fs::read_dir(&examples).expect("examples dir").flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "ptn") {
            let out = patina(&["check", &path.display().to_string()]);
            assert_eq!(out.status.code(), Some(0), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
            n += 1;
        }
    }
    assert!(n >= 1);
}
