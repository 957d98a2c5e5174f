//! Uniformity analysis: derivatives only in uniform control flow.
//!
//! `dx`, `dy` and `fwidth` compare values between neighbouring pixels, so all
//! pixels of a 2x2 quad must reach them together. This pass proves that, more
//! strictly than WGSL's own analysis so naga never sees a program it would
//! reject:
//! - a value is uniform when it depends only on literals, constants, uniform
//!   parameters, `time` and uniform locals; function parameters count as
//!   non-uniform, and a call is uniform only if its arguments are and the
//!   callee (transitively) reads no per-pixel built-in input;
//! - control flow is uniform inside `if`s and loops whose conditions and
//!   bounds are uniform, until a `return`, `break` or `continue` taken in
//!   non-uniform control flow, after which the rest of the function is not;
//!   a loop whose body contains such an exit is non-uniform throughout;
//! - a function that (transitively) takes a derivative may only be called in
//!   uniform control flow.

use crate::diagnostic::{Code, Diagnostic};
use crate::span::Span;
use crate::tir::{Block, Expr, ExprId, Function, LocalKind, Module, Stmt};

struct Facts {
    /// Takes a derivative, itself or through a callee.
    needs_uniform: Vec<bool>,
    /// Reads a per-pixel built-in input, itself or through a callee.
    varying: Vec<bool>,
}

fn facts(module: &Module) -> Facts {
    let n = module.functions.len();
    let mut needs = vec![false; n];
    let mut varying = vec![false; n];
    for (h, f) in module.functions.iter() {
        for (_, e) in f.exprs.iter() {
            match e {
                Expr::Intrinsic { fun, .. } if fun.is_derivative() => needs[h.index()] = true,
                Expr::Builtin(b) if !b.is_uniform() => varying[h.index()] = true,
                _ => {}
            }
        }
    }
    // Propagate from callees to callers until nothing changes.
    loop {
        let mut changed = false;
        for (h, f) in module.functions.iter() {
            for (callee, _) in f.calls() {
                let (c, i) = (callee.index(), h.index());
                if needs[c] && !needs[i] {
                    needs[i] = true;
                    changed = true;
                }
                if varying[c] && !varying[i] {
                    varying[i] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    Facts { needs_uniform: needs, varying }
}

struct Walker<'a> {
    func: &'a Function,
    facts: &'a Facts,
    uniform_local: Vec<bool>,
    /// Where control flow became non-uniform for the rest of the function.
    tainted: Option<Span>,
    report: bool,
    errors: Vec<Diagnostic>,
    changed: bool,
}

impl Walker<'_> {
    fn uniform(&self, e: ExprId) -> bool {
        let f = self.func;
        let all = |ids: &[ExprId]| ids.iter().all(|&i| self.uniform(i));
        match &f.exprs[e] {
            Expr::Literal(_) | Expr::Const(_) | Expr::ZeroValue(_) | Expr::Uniform(_) => true,
            Expr::Builtin(b) => b.is_uniform(),
            Expr::Local(l) => self.uniform_local[l.index()],
            Expr::Unary { arg, .. } => self.uniform(*arg),
            Expr::Binary { left, right, .. } => self.uniform(*left) && self.uniform(*right),
            // A call with inputs replaced is taken as varying: the scene renderer makes them, per pixel.
            Expr::Call { function, args, inputs } => {
                !self.facts.varying[function.index()] && all(args) && inputs.is_empty()
            }
            Expr::Intrinsic { args, .. } => all(args),
            Expr::Compose { components, .. } => all(components),
            Expr::Splat { value, .. } | Expr::Convert { value, .. } => self.uniform(*value),
            Expr::Swizzle { vector, .. } => self.uniform(*vector),
            Expr::Field { base, .. } => self.uniform(*base),
            Expr::Index { base, index } => self.uniform(*base) && self.uniform(*index),
        }
    }

    /// The first derivative (or call needing uniformity) inside an expression.
    fn derivative(&self, e: ExprId) -> Option<(ExprId, String)> {
        let f = self.func;
        let first = |ids: &[ExprId]| ids.iter().find_map(|&i| self.derivative(i));
        match &f.exprs[e] {
            Expr::Intrinsic { fun, args } => {
                if fun.is_derivative() {
                    Some((e, format!("`{}`", fun.name())))
                } else {
                    first(args)
                }
            }
            Expr::Call { function, args, inputs } => {
                if self.facts.needs_uniform[function.index()] {
                    Some((e, "a call to a function that takes a derivative".to_string()))
                } else {
                    let inputs: Vec<ExprId> = inputs.iter().map(|i| i.1).collect();
                    first(args).or_else(|| first(&inputs))
                }
            }
            Expr::Literal(_)
            | Expr::Const(_)
            | Expr::ZeroValue(_)
            | Expr::Uniform(_)
            | Expr::Builtin(_)
            | Expr::Local(_) => None,
            Expr::Unary { arg, .. } => self.derivative(*arg),
            Expr::Binary { left, right, .. } => self.derivative(*left).or_else(|| self.derivative(*right)),
            Expr::Compose { components, .. } => first(components),
            Expr::Splat { value, .. } | Expr::Convert { value, .. } => self.derivative(*value),
            Expr::Swizzle { vector, .. } => self.derivative(*vector),
            Expr::Field { base, .. } => self.derivative(*base),
            Expr::Index { base, index } => self.derivative(*base).or_else(|| self.derivative(*index)),
        }
    }

    fn visit_expr(&mut self, e: ExprId, ctrl: Option<Span>) {
        let Some(reason) = ctrl.or(self.tainted) else { return };
        if !self.report {
            return;
        }
        if let Some((at, what)) = self.derivative(e) {
            let span = self.func.exprs.span(at);
            self.errors.push(
                Diagnostic::new(
                    Code::DerivativeNonUniform,
                    self.func.file,
                    span,
                    format!("{what} is in non-uniform control flow"),
                )
                .with_label("derivative taken here")
                .with_secondary(self.func.file, reason, "control flow depends on this per-pixel value")
                .with_note("take the derivative before the branch, for example `let d = fwidth(x);`"),
            );
        }
    }

    fn set_local(&mut self, l: crate::tir::LocalId, uniform: bool) {
        if !uniform && self.uniform_local[l.index()] {
            self.uniform_local[l.index()] = false;
            self.changed = true;
        }
    }

    /// Walks a block; returns where it may leave non-uniformly, if anywhere.
    fn block(&mut self, b: &Block, ctrl: Option<Span>) -> Option<Span> {
        let mut exit = None;
        for s in &b.stmts {
            let ctrl = ctrl.or(self.tainted);
            match &s.kind {
                Stmt::Init { local, value } => {
                    self.visit_expr(*value, ctrl);
                    let u = ctrl.is_none() && self.uniform(*value);
                    self.set_local(*local, u);
                }
                Stmt::Store { place, value } => {
                    self.visit_expr(*value, ctrl);
                    let mut u = ctrl.is_none() && self.uniform(*value);
                    for a in &place.path {
                        if let crate::tir::Access::Index(i) = a {
                            self.visit_expr(*i, ctrl);
                            u &= self.uniform(*i);
                        }
                    }
                    self.set_local(place.local, u);
                }
                Stmt::If { cond, accept, reject } => {
                    self.visit_expr(*cond, ctrl);
                    let inner = ctrl.or(if self.uniform(*cond) { None } else { Some(self.func.exprs.span(*cond)) });
                    let a = self.block(accept, inner);
                    let r = self.block(reject, inner);
                    exit = exit.or(a).or(r);
                }
                Stmt::For { index, start, end, body, .. } => {
                    self.visit_expr(*start, ctrl);
                    self.visit_expr(*end, ctrl);
                    let bounds = self.uniform(*start) && self.uniform(*end);
                    let mut inner = ctrl.or(if bounds { None } else { Some(self.func.exprs.span(*end)) });
                    // A body that can leave non-uniformly makes every iteration non-uniform.
                    let saved = (self.report, self.tainted);
                    self.report = false;
                    let early = self.block(body, inner);
                    self.report = saved.0;
                    self.tainted = saved.1;
                    inner = inner.or(early);
                    self.set_local(*index, inner.is_none());
                    let e = self.block(body, inner);
                    if let Some(e) = e.or(early) {
                        self.tainted.get_or_insert(e);
                        exit = exit.or(Some(e));
                    }
                }
                Stmt::Return(v) => {
                    self.visit_expr(*v, ctrl);
                    if let Some(c) = ctrl {
                        self.tainted.get_or_insert(c);
                        exit = exit.or(Some(c));
                    }
                }
                Stmt::Break | Stmt::Continue => {
                    if let Some(c) = ctrl {
                        self.tainted.get_or_insert(c);
                        exit = exit.or(Some(c));
                    }
                }
            }
        }
        exit
    }
}

/// Reports every derivative taken in non-uniform control flow.
pub fn check(module: &Module, diags: &mut Vec<Diagnostic>) {
    let facts = facts(module);
    for (h, func) in module.functions.iter() {
        if !facts.needs_uniform[h.index()] && func.calls().next().is_none() {
            continue;
        }
        let uniform_local = func.locals.iter().map(|(_, l)| l.kind != LocalKind::Param).collect();
        let mut w = Walker {
            func,
            facts: &facts,
            uniform_local,
            tainted: None,
            report: false,
            errors: Vec::new(),
            changed: true,
        };
        // Local uniformity only ever goes from true to false, so this settles.
        let mut rounds = 0;
        while w.changed && rounds <= func.locals.len() + 1 {
            w.changed = false;
            w.tainted = None;
            w.block(&func.body, None);
            rounds += 1;
        }
        w.report = true;
        w.tainted = None;
        w.block(&func.body, None);
        diags.extend(w.errors);
    }
}
