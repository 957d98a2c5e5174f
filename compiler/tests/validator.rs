//! The validator accepts what the checker produces and rejects corrupted IR.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::tir::{Expr, Literal, Stmt};
use patina_compiler::{check, valid, Code, NoModules};

const PROGRAM: &str = "
fn f(x: float) -> float { x * 2.0 }
texture t(n: int = 3) -> float {
    var acc = 0.0;
    for i in 0..n max 8 { acc += f(float(i)); }
    acc
}
";

fn module() -> patina_compiler::tir::Module {
    let c = check("t.ptn", PROGRAM, &mut NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    c.module
}

#[test]
fn checked_programs_validate() {
    assert!(valid::validate(&module()).is_empty());
}

#[test]
fn a_literal_of_the_wrong_type_is_an_internal_error() {
    let mut m = module();
    let f = m.functions.handles().next().expect("a function");
    let func = &mut m.functions[f];
    let lit = func
        .exprs
        .handles()
        .find(|&e| matches!(func.exprs[e], Expr::Literal(Literal::Float(_))))
        .expect("a float literal");
    func.exprs[lit] = Expr::Literal(Literal::Bool(true));
    let errors = valid::validate(&m);
    assert_eq!(errors.len(), 1);
    assert_eq!(errors[0].code, Code::Internal);
    assert!(errors[0].message.contains("invalid typed IR in `f`"), "{}", errors[0].message);
}

#[test]
fn an_uncapped_runtime_loop_is_an_internal_error() {
    let mut m = module();
    let entry = m.entry_points[0].function;
    let body = &mut m.functions[entry].body;
    for s in &mut body.stmts {
        if let Stmt::For { max_iterations, .. } = &mut s.kind {
            *max_iterations = None;
        }
    }
    let errors = valid::validate(&m);
    assert_eq!(errors.len(), 1);
    assert!(errors[0].message.contains("runtime loop bound without a cap"), "{}", errors[0].message);
}
