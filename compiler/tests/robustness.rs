//! The front end never panics, overflows its stack or hangs, whatever the input.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::{check, Code, NoModules};
use proptest::prelude::*;

fn codes(src: &str) -> Vec<Code> {
    check("input.ptn", src, &mut NoModules).diagnostics.iter().map(|d| d.code).collect()
}

/// Token texts that random programs are assembled from.
const VOCAB: &[&str] = &[
    "fn", "pub", "use", "as", "struct", "const", "let", "var", "if", "else", "for", "in", "max", "break", "continue",
    "return", "texture", "volume", "true", "false", "x", "uv", "p", "fbm", "noise", "vec3", "float", "int", "Foo", "0",
    "1", "2.5", "0xffu", "#e8e0d0", "(", ")", "{", "}", "[", "]", ",", ";", ":", "::", ".", "..", "->", "=", "==",
    "!=", "<", "<=", ">", ">=", "+", "-", "*", "/", "%", "!", "~", "&", "|", "^", "&&", "||", "<<", ">>", "+=", "*=",
    "xy", "sin", "dx", "mix", "/*", "*/", "//", "///", "\n", "@", "\u{e9}",
];

/// Valid programs that the mutation test breaks in one place.
const BASES: &[&str] = &[
    include_str!("../../tests/cases/ok/control_flow.ptn"),
    include_str!("../../tests/cases/ok/structs.ptn"),
    include_str!("../../tests/cases/ok/loops.ptn"),
    include_str!("../../tests/cases/ok/swizzles.ptn"),
    include_str!("../../tests/cases/ok/overloads.ptn"),
    include_str!("../../tests/cases/ok/derivatives.ptn"),
    include_str!("../../tests/cases/ok/consts.ptn"),
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, .. ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let src = String::from_utf8_lossy(&bytes);
        let _ = codes(&src);
    }

    #[test]
    fn random_token_streams_never_panic(tokens in proptest::collection::vec(0..VOCAB.len(), 0..120)) {
        let src: Vec<&str> = tokens.iter().map(|&i| VOCAB[i]).collect();
        let _ = codes(&src.join(" "));
    }

    /// Programs that are valid up to one token dropped or swapped still give
    /// diagnostics, never a panic.
    #[test]
    fn mutated_programs_never_panic(which in 0..BASES.len(), cut in 0usize..2000, insert in 0..VOCAB.len()) {
        let base = BASES[which];
        let cut = cut.min(base.len());
        let cut = (0..=cut).rev().find(|&i| base.is_char_boundary(i)).unwrap_or(0);
        let src = format!("{}{}{}", &base[..cut], VOCAB[insert], &base[cut..]);
        let _ = codes(&src);
    }
}

fn wrap(body: &str) -> String {
    format!("texture t() -> float {{\n    {body}\n}}\n")
}

#[test]
fn ten_thousand_parentheses_are_a_diagnostic() {
    let src = wrap(&format!("{}1.0{}", "(".repeat(10_000), ")".repeat(10_000)));
    assert_eq!(codes(&src), vec![Code::NestingTooDeep]);
}

#[test]
fn long_prefix_operator_runs_are_a_diagnostic() {
    let src = wrap(&format!("{}1.0", "-".repeat(100_000)));
    assert_eq!(codes(&src), vec![Code::NestingTooDeep]);
}

#[test]
fn long_operator_chains_are_a_diagnostic() {
    let src = wrap(&vec!["uv.x"; 100_000].join(" + "));
    assert_eq!(codes(&src), vec![Code::NestingTooDeep]);
}

#[test]
fn long_else_if_chains_are_a_diagnostic() {
    let chain: Vec<String> = (0..20_000).map(|i| format!("if uv.x > {i}.0 {{ {i}.0 }}")).collect();
    let src = wrap(&format!("{} else {{ 0.0 }}", chain.join(" else ")));
    assert_eq!(codes(&src), vec![Code::NestingTooDeep]);
}

#[test]
fn deep_blocks_are_a_diagnostic() {
    let src = wrap(&format!("{}1.0{}", "{ ".repeat(5_000), " }".repeat(5_000)));
    assert_eq!(codes(&src), vec![Code::NestingTooDeep]);
}

#[test]
fn nesting_just_under_the_limit_is_fine() {
    let src = wrap(&format!("{}uv.x{}", "(".repeat(100), ")".repeat(100)));
    assert_eq!(codes(&src), vec![]);
}

#[test]
fn oversized_source_is_rejected_quickly() {
    let src = format!("// {}\n", "x".repeat(2 << 20));
    assert_eq!(codes(&src), vec![Code::SourceTooLarge]);
}

#[test]
fn many_functions_check_in_reasonable_time() {
    // A long but legal file: 2,000 functions calling their predecessor.
    let mut src = String::from("fn f0(x: float) -> float { x }\n");
    for i in 1..2000 {
        src.push_str(&format!("fn f{i}(x: float) -> float {{ f{}(x) * 0.5 + 1.0 }}\n", i - 1));
    }
    src.push_str("texture t() -> float { f1999(uv.x) }\n");
    assert_eq!(codes(&src), vec![]);
}
