//! Checking statements and blocks, and the rewriting of `if` and block
//! expressions into statements that store into a temporary.

use super::{Checker, LocalRef, Typed, MAX_LOOP_ITERATIONS};
use crate::ast::{self, ExprKind, StmtKind};
use crate::diagnostic::{Code, Diagnostic};
use crate::span::Span;
use crate::tir::{self, Access, Expr, LocalKind, Place, Scalar, Stmt, Type, TypeId};

/// The most 32-bit values a local (`let` or `var`) holding arrays may have: GPUs keep
/// locals in registers, and lavapipe took 15 s for an 8 x 8 render with 1024 of them
/// (0.65 s with 256).
pub const MAX_LOCAL_ARRAY_WORDS: u64 = 256;

/// Whether a block yields a value: a tail expression, or a last statement
/// that is an `if`/block whose branches yield one.
pub(crate) fn block_has_value(b: &ast::Block) -> bool {
    b.tail.is_some() || b.stmts.last().is_some_and(|s| matches!(&s.kind, StmtKind::Expr(e) if expr_has_value(e)))
}

fn expr_has_value(e: &ast::Expr) -> bool {
    match &e.kind {
        ExprKind::If { then, else_: Some(else_), .. } => block_has_value(then) || expr_has_value(else_),
        ExprKind::Block(b) => block_has_value(b),
        _ => false,
    }
}

/// Whether every path through a block ends in `return`.
fn always_returns(b: &[tir::Statement]) -> bool {
    b.iter().any(|s| match &s.kind {
        Stmt::Return(_) => true,
        Stmt::If { accept, reject, .. } => always_returns(&accept.stmts) && always_returns(&reject.stmts),
        _ => false,
    })
}

/// Whether a block always leaves by `return`, `break` or `continue`.
fn diverges(b: &[tir::Statement]) -> bool {
    b.iter().any(|s| match &s.kind {
        Stmt::Return(_) | Stmt::Break | Stmt::Continue => true,
        Stmt::If { accept, reject, .. } => diverges(&accept.stmts) && diverges(&reject.stmts),
        _ => false,
    })
}

/// The result of checking a block for its value.
enum BlockValue {
    Value(Typed),
    /// The block leaves by `return`, `break` or `continue` and has no value.
    Diverges,
    None,
}

impl Checker {
    /// Checks a function or entry point body returning `ret`.
    pub(crate) fn check_body(&mut self, body: &ast::Block, ret: TypeId) {
        let file = self.cur_file();
        if block_has_value(body) {
            match self.block_inner(body, true) {
                BlockValue::Value(v) => {
                    if let Some(id) = self.coerce(v, ret, "the last expression of a body is its return value") {
                        self.emit(Stmt::Return(id), v.span);
                    }
                }
                BlockValue::Diverges | BlockValue::None => {}
            }
            return;
        }
        self.block_inner(body, false);
        let stmts = self.cur.blocks.last().map(Vec::as_slice).unwrap_or(&[]);
        if !always_returns(stmts) {
            let end = Span::new(body.span.end.saturating_sub(1) as usize, body.span.end as usize);
            let rn = self.type_name(ret);
            self.error(
                Diagnostic::new(
                    Code::MissingReturn,
                    file,
                    end,
                    format!("function may reach its end without returning a `{rn}`"),
                )
                .with_label("the body can end here")
                .with_note("end the body with an expression, or `return` on every path"),
            );
        }
    }

    /// Checks a block's statements into the current statement list, in a new
    /// scope; with `want_value`, also its value.
    fn block_inner(&mut self, b: &ast::Block, want_value: bool) -> BlockValue {
        self.cur.scopes.push(Vec::new());
        let value_stmt = want_value && b.tail.is_none() && block_has_value(b);
        let n = b.stmts.len() - usize::from(value_stmt);
        let mut diverged_at: Option<Span> = None;
        let mut warned = false;
        for s in &b.stmts[..n] {
            if let (Some(_), false) = (diverged_at, warned) {
                self.error(
                    Diagnostic::new(Code::UnreachableCode, self.cur_file(), s.span, "statement is unreachable")
                        .with_label("never runs"),
                );
                warned = true;
            }
            let before = self.cur.blocks.last().map_or(0, Vec::len);
            self.stmt(s);
            let added = self.cur.blocks.last().map(|b| &b[before..]).unwrap_or(&[]);
            if diverges(added) {
                diverged_at.get_or_insert(s.span);
            }
        }
        if let (Some(_), false, Some(t)) = (diverged_at, warned, &b.tail) {
            self.error(
                Diagnostic::new(Code::UnreachableCode, self.cur_file(), t.span, "expression is unreachable")
                    .with_label("never evaluated"),
            );
        }
        let result = if !want_value {
            if let Some(t) = &b.tail {
                // A tail in statement position is checked for errors; its value is unused.
                let _ = self.expr(t);
            }
            BlockValue::None
        } else if let Some(t) = &b.tail {
            match self.expr(t) {
                Some(v) => BlockValue::Value(v),
                None => BlockValue::Diverges,
            }
        } else if value_stmt {
            let last = &b.stmts[b.stmts.len() - 1];
            match &last.kind {
                StmtKind::Expr(e) => match self.expr(e) {
                    Some(v) => BlockValue::Value(v),
                    None => BlockValue::Diverges,
                },
                _ => BlockValue::None,
            }
        } else if self.cur.blocks.last().is_some_and(|s| diverges(s)) {
            BlockValue::Diverges
        } else {
            BlockValue::None
        };
        self.cur.scopes.pop();
        result
    }

    /// A block used as a value: `{ let t = 2.0; t * t }`.
    pub(crate) fn block_value(&mut self, b: &ast::Block) -> Option<Typed> {
        match self.block_inner(b, true) {
            BlockValue::Value(v) => Some(v),
            BlockValue::Diverges => None,
            BlockValue::None => {
                self.error(
                    Diagnostic::new(Code::MissingValue, self.cur_file(), b.span, "block has no value")
                        .with_label("needs a value here")
                        .with_note("end the block with an expression and no `;`"),
                );
                None
            }
        }
    }

    /// Checks a branch into its own statement list.
    fn branch(&mut self, e: &ast::Expr, want_value: bool) -> (Vec<tir::Statement>, BlockValue) {
        match &e.kind {
            ExprKind::Block(b) => self.block_branch(b, want_value),
            _ => self.expr_branch(e, want_value),
        }
    }

    /// Checks a block branch into its own statement list.
    fn block_branch(&mut self, b: &ast::Block, want_value: bool) -> (Vec<tir::Statement>, BlockValue) {
        self.cur.blocks.push(Vec::new());
        let v = self.block_inner(b, want_value);
        let stmts = self.cur.blocks.pop().unwrap_or_default();
        (stmts, v)
    }

    /// Checks an `else if` branch into its own statement list.
    fn expr_branch(&mut self, e: &ast::Expr, want_value: bool) -> (Vec<tir::Statement>, BlockValue) {
        self.cur.blocks.push(Vec::new());
        let v = if want_value {
            match self.expr(e) {
                Some(v) => BlockValue::Value(v),
                None => BlockValue::Diverges,
            }
        } else {
            self.if_stmt(e);
            BlockValue::None
        };
        let stmts = self.cur.blocks.pop().unwrap_or_default();
        (stmts, v)
    }

    fn condition(&mut self, cond: &ast::Expr) -> Option<tir::ExprId> {
        let c = self.expr(cond)?;
        if c.ty != self.t.bool_ {
            let tn = self.type_name(c.ty);
            let mut d = Diagnostic::new(
                Code::ConditionNotBool,
                self.cur_file(),
                c.span,
                format!("condition must be `bool`, found `{tn}`"),
            )
            .with_label(format!("this is `{tn}`"));
            if matches!(self.tir.ty(c.ty), Type::Vector { scalar: Scalar::Bool, .. }) {
                d = d.with_note("reduce a bool vector with `any(...)` or `all(...)`");
            }
            self.error(d);
            return None;
        }
        Some(c.id)
    }

    /// `if c { a } else { b }` as a value: both branches store into a temporary.
    pub(crate) fn if_value(
        &mut self,
        cond: &ast::Expr,
        then: &ast::Block,
        else_: Option<&ast::Expr>,
        span: Span,
    ) -> Option<Typed> {
        let file = self.cur_file();
        let c = self.condition(cond);
        let Some(else_) = else_ else {
            self.error(
                Diagnostic::new(Code::MissingValue, file, span, "`if` without `else` has no value")
                    .with_label("used as a value here")
                    .with_note("add an `else` branch"),
            );
            return None;
        };
        let (mut a_stmts, a) = self.block_branch(then, true);
        let (mut b_stmts, b) = self.branch(else_, true);
        let c = c?;
        let (a_val, b_val) = match (&a, &b) {
            (BlockValue::Value(x), BlockValue::Value(y)) => (Some(*x), Some(*y)),
            (BlockValue::Value(x), BlockValue::Diverges) => (Some(*x), None),
            (BlockValue::Diverges, BlockValue::Value(y)) => (None, Some(*y)),
            (BlockValue::Diverges, BlockValue::Diverges) => {
                // Both branches leave (by `return`, say): keep them; the `if` has no value.
                let (accept, reject) = (tir::Block { stmts: a_stmts }, tir::Block { stmts: b_stmts });
                self.emit(Stmt::If { cond: c, accept, reject }, span);
                return None;
            }
            (BlockValue::None, _) | (_, BlockValue::None) => {
                let s = if matches!(a, BlockValue::None) { then.span } else { else_.span };
                self.error(
                    Diagnostic::new(Code::MissingValue, file, s, "branch has no value")
                        .with_label("needs a value here"),
                );
                return None;
            }
        };
        // The type is the first concrete branch's, so `if c { 1 } else { x }` works for a float `x`.
        let ty = match (a_val, b_val) {
            (Some(x), Some(y)) if x.abs.is_some() && y.abs.is_none() => y.ty,
            (Some(x), Some(y)) if x.abs.is_some() && y.abs.is_some() => {
                let is_float = |t: &Typed| matches!(t.abs, Some(super::Abstract::Float(_)));
                if is_float(&x) || is_float(&y) {
                    self.t.float
                } else {
                    self.concretize(x).ty
                }
            }
            (Some(x), _) => self.concretize(x).ty,
            (None, Some(y)) => self.concretize(y).ty,
            (None, None) => return None,
        };
        if matches!(self.tir.ty(ty), Type::Texture(_)) {
            self.error(
                Diagnostic::new(Code::InvalidTypeUse, file, span, "an `if` cannot choose between textures")
                    .with_label("texture value")
                    .with_note("branch around the code that uses the texture instead"),
            );
            return None;
        }
        // Branches that are plain expressions need no control flow: both are
        // evaluated (they cannot have effects) and `select` picks one.
        let selectable = matches!(self.tir.ty(ty), Type::Scalar(_) | Type::Vector { .. });
        if let (true, true, true, Some(x), Some(y)) = (selectable, a_stmts.is_empty(), b_stmts.is_empty(), a_val, b_val)
        {
            let accept = self.coerce(x, ty, "both branches of an `if` must have the same type")?;
            let reject = self.coerce(y, ty, "both branches of an `if` must have the same type")?;
            let fun = crate::intrinsics::Intrinsic::Select;
            let id = self.push_expr(Expr::Intrinsic { fun, args: vec![reject, accept, c] }, ty, span);
            return Some(Typed { id, ty, abs: None, span });
        }
        let temp = self.new_local("<if>", ty, LocalKind::Temp, span);
        for (val, stmts) in [(a_val, &mut a_stmts), (b_val, &mut b_stmts)] {
            if let Some(v) = val {
                let id = self.coerce(v, ty, "both branches of an `if` must have the same type")?;
                stmts.push(tir::Statement {
                    kind: Stmt::Store { place: Place { local: temp, path: Vec::new() }, value: id },
                    span: v.span,
                });
            }
        }
        let zero = self.push_expr(Expr::ZeroValue(ty), ty, span);
        self.emit(Stmt::Init { local: temp, value: zero }, span);
        self.emit(
            Stmt::If { cond: c, accept: tir::Block { stmts: a_stmts }, reject: tir::Block { stmts: b_stmts } },
            span,
        );
        Some(self.local_ref_value(LocalRef::Local(temp), span))
    }

    /// `if` in statement position.
    fn if_stmt(&mut self, e: &ast::Expr) {
        match &e.kind {
            ExprKind::If { cond, then, else_ } => {
                let c = self.condition(cond);
                let (a, _) = self.block_branch(then, false);
                let b = match else_ {
                    Some(e) => self.branch(e, false).0,
                    None => Vec::new(),
                };
                if let Some(c) = c {
                    self.emit(
                        Stmt::If { cond: c, accept: tir::Block { stmts: a }, reject: tir::Block { stmts: b } },
                        e.span,
                    );
                }
            }
            ExprKind::Block(b) => {
                self.block_inner(b, false);
            }
            _ => {
                let _ = self.expr(e);
            }
        }
    }

    fn stmt(&mut self, s: &ast::Stmt) {
        let file = self.cur_file();
        match &s.kind {
            StmtKind::Error => {}
            StmtKind::Expr(e) => self.if_stmt(e),
            StmtKind::Let { mutable, name, ty, value } => {
                let declared = ty.as_ref().map(|t| self.resolve_type(self.cur.module, t));
                if let Some(None) = declared {
                    // The type was wrong and is reported; still bind the name to avoid cascades.
                    if let Some(v) = value {
                        let _ = self.expr(v);
                    }
                    let l = self.new_local(&name.name, self.t.float, LocalKind::Let, name.span);
                    self.cur.reads[l.index()] += 1;
                    self.poison(name, l);
                    return;
                }
                let declared = declared.flatten();
                let checked = value.as_ref().map(|v| self.expr(v));
                let (ty, init) = match (declared, checked) {
                    (Some(t), Some(Some(v))) => (t, self.coerce(v, t, "")),
                    (None, Some(Some(v))) => {
                        let v = self.concretize(v);
                        (v.ty, Some(v.id))
                    }
                    (Some(t), None) => {
                        if !*mutable {
                            self.error(
                                Diagnostic::new(Code::MissingValue, file, s.span, "`let` needs a value")
                                    .with_label("no value"),
                            );
                        }
                        (t, Some(self.push_expr(Expr::ZeroValue(t), t, s.span)))
                    }
                    (None, None) => {
                        self.error(
                            Diagnostic::new(Code::MissingValue, file, s.span, "`var` needs a type or an initial value")
                                .with_label("type unknown"),
                        );
                        return;
                    }
                    (_, Some(None)) => {
                        let l = self.new_local(&name.name, declared.unwrap_or(self.t.float), LocalKind::Let, name.span);
                        self.cur.reads[l.index()] += 1;
                        self.poison(name, l);
                        return;
                    }
                };
                if matches!(self.tir.ty(ty), Type::Texture(_)) {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidTypeUse,
                            file,
                            s.span,
                            "textures cannot be stored in a `let` or `var`",
                        )
                        .with_label("texture value")
                        .with_note("use the parameter directly, or pass it to a function"),
                    );
                    return;
                }
                let kind = if *mutable { LocalKind::Var } else { LocalKind::Let };
                let words = self.words_of(ty);
                if self.has_array(ty) && words > MAX_LOCAL_ARRAY_WORDS {
                    let tn = self.type_name(ty);
                    self.error(
                        Diagnostic::new(
                            Code::LocalArrayTooLarge,
                            file,
                            name.span,
                            format!(
                                "`{}` holds {words} values, more than the limit of {MAX_LOCAL_ARRAY_WORDS} for a local array",
                                name.name
                            ),
                        )
                        .with_label(format!("this is `{tn}`"))
                        .with_note(
                            "GPUs keep local arrays in registers and spill large ones to slow scratch memory; \
                             a render can then take minutes (or reset the device)",
                        )
                        .with_note(
                            "read-only data can be a `const` table at module scope, large data an image texture",
                        ),
                    );
                    // The local is still declared, so its uses report nothing more.
                }
                let l = self.new_local(&name.name, ty, kind, name.span);
                if let Some(init) = init {
                    self.emit(Stmt::Init { local: l, value: init }, s.span);
                }
                self.bind_local(&name.name, LocalRef::Local(l), name.span);
            }
            StmtKind::Assign { target, op, op_span, value } => self.assign(target, *op, *op_span, value, s.span),
            StmtKind::For { var, start, end, cap, body } => {
                self.for_loop(var, start, end, cap.as_deref(), body, s.span)
            }
            StmtKind::Break | StmtKind::Continue => {
                if self.cur.loop_depth == 0 {
                    let word = if matches!(s.kind, StmtKind::Break) { "break" } else { "continue" };
                    self.error(
                        Diagnostic::new(Code::BreakOutsideLoop, file, s.span, format!("`{word}` outside a loop"))
                            .with_label("not in a loop"),
                    );
                    return;
                }
                self.emit(if matches!(s.kind, StmtKind::Break) { Stmt::Break } else { Stmt::Continue }, s.span);
            }
            StmtKind::Return(v) => {
                let ret = self.cur.func.ret;
                let rn = self.type_name(ret);
                match v {
                    None => {
                        self.error(
                            Diagnostic::new(
                                Code::MissingValue,
                                file,
                                s.span,
                                format!("`return` needs a value of type `{rn}`"),
                            )
                            .with_label("no value"),
                        );
                        // Still a return, so the body is not also reported as missing one.
                        let zero = self.push_expr(Expr::ZeroValue(ret), ret, s.span);
                        self.emit(Stmt::Return(zero), s.span);
                    }
                    Some(v) => {
                        if let Some(t) = self.expr(v) {
                            if let Some(id) = self.coerce(t, ret, &format!("the function returns `{rn}`")) {
                                self.emit(Stmt::Return(id), s.span);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Binds a name whose declaration failed, so later uses stay silent.
    fn poison(&mut self, name: &ast::Ident, l: tir::LocalId) {
        self.cur.stores[l.index()] += 1;
        self.bind_local(&name.name, LocalRef::Local(l), name.span);
        self.cur.poisoned.push(l);
    }

    fn for_loop(
        &mut self,
        var: &ast::Ident,
        start: &ast::Expr,
        end: &ast::Expr,
        cap: Option<&ast::Expr>,
        body: &ast::Block,
        span: Span,
    ) {
        let file = self.cur_file();
        let s = self.expr(start);
        let e = self.expr(end);
        let cap_value = cap.and_then(|c| self.loop_cap(c));
        let (Some(s), Some(e)) = (s, e) else { return };
        // Both bounds share one integer type: `uint` if either is, else `int`.
        let uint = self.t.uint;
        let ty = if s.ty == uint && s.abs.is_none() || e.ty == uint && e.abs.is_none() { uint } else { self.t.int };
        let (Some(si), Some(ei)) = (
            self.coerce(s, ty, "loop bounds are `int` or `uint`"),
            self.coerce(e, ty, "loop bounds are `int` or `uint`"),
        ) else {
            return;
        };
        let constant = |c: &Checker, id| crate::consteval::eval(&c.tir, &c.cur.func, id).ok().and_then(|v| v.as_f64());
        let trip = match (constant(self, si), constant(self, ei)) {
            (Some(a), Some(b)) => Some((b - a).max(0.0)),
            _ => None,
        };
        let max_iterations = match (cap, cap_value, trip) {
            (Some(c), Some(v), _) => {
                if v == 0 || v > MAX_LOOP_ITERATIONS {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidLoopBound,
                            file,
                            c.span,
                            format!("loop cap must be between 1 and {MAX_LOOP_ITERATIONS}, found {v}"),
                        )
                        .with_label("invalid cap"),
                    );
                }
                Some(v.clamp(1, MAX_LOOP_ITERATIONS))
            }
            (Some(_), None, _) => None,
            (None, _, Some(t)) => {
                if t > f64::from(MAX_LOOP_ITERATIONS) {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidLoopBound,
                            file,
                            start.span.to(end.span),
                            format!("loop runs {t} times, the limit is {MAX_LOOP_ITERATIONS}"),
                        )
                        .with_label("too many iterations"),
                    );
                }
                None
            }
            (None, _, None) => {
                self.error(
                    Diagnostic::new(
                        Code::InvalidLoopBound,
                        file,
                        start.span.to(end.span),
                        "loop bound is not a compile-time constant",
                    )
                    .with_label("runtime bound")
                    .with_note("give a runtime bound a cap, such as `for i in 0..n max 16`"),
                );
                None
            }
        };
        self.cur.scopes.push(Vec::new());
        let index = self.new_local(&var.name, ty, LocalKind::LoopIndex, var.span);
        if var.name.starts_with('_') {
            self.cur.reads[index.index()] += 1;
        }
        self.bind_local(&var.name, LocalRef::Local(index), var.span);
        self.cur.loop_depth += 1;
        self.cur.blocks.push(Vec::new());
        self.block_inner(body, false);
        let stmts = self.cur.blocks.pop().unwrap_or_default();
        self.cur.loop_depth -= 1;
        self.cur.scopes.pop();
        self.emit(Stmt::For { index, start: si, end: ei, max_iterations, body: tir::Block { stmts } }, span);
    }

    /// A loop cap: a constant integer, checked where the loop is so that names resolve.
    fn loop_cap(&mut self, c: &ast::Expr) -> Option<u32> {
        let file = self.cur_file();
        let t = self.expr(c)?;
        let id = if t.abs.is_some() { self.coerce(t, self.t.int, "")? } else { t.id };
        let problem = match crate::consteval::eval(&self.tir, &self.cur.func, id) {
            Ok(tir::ConstValue::Int(v)) if v >= 0 => return Some(v as u32),
            Ok(tir::ConstValue::Uint(v)) => return Some(v),
            Ok(tir::ConstValue::Int(v)) => format!("loop cap must not be negative, found {v}"),
            Ok(_) => format!("loop cap must be an integer, found `{}`", self.type_name(t.ty)),
            Err(_) => "loop cap must be a compile-time constant".to_string(),
        };
        self.error(
            Diagnostic::new(Code::InvalidLoopBound, file, c.span, problem)
                .with_label("invalid cap")
                .with_note("the cap bounds the loop on the GPU; write a constant such as `max 16`"),
        );
        None
    }

    /// Resolves an assignment target to a place and its type.
    fn place(&mut self, target: &ast::Expr) -> Option<(Place, TypeId, Option<Typed>)> {
        let file = self.cur_file();
        match &target.kind {
            ExprKind::Path(p) if p.segments.len() == 1 => {
                let name = &p.segments[0].name;
                match self.lookup_local(name) {
                    Some((LocalRef::Local(l), decl_span)) => {
                        let local = self.cur.func.locals[l].clone();
                        if local.kind != LocalKind::Var {
                            if self.cur.poisoned.contains(&l) {
                                return None;
                            }
                            let what = match local.kind {
                                LocalKind::Param => "a parameter",
                                LocalKind::LoopIndex => "a loop index",
                                _ => "a `let`",
                            };
                            let mut d = Diagnostic::new(
                                Code::AssignToImmutable,
                                file,
                                target.span,
                                format!("cannot assign to `{name}`, which is {what}"),
                            )
                            .with_label("assigned here")
                            .with_secondary(file, decl_span, "declared here");
                            if local.kind == LocalKind::Let {
                                d = d.with_note(format!("declare it with `var {name}` to make it mutable"));
                            }
                            self.error(d);
                            return None;
                        }
                        self.cur.stores[l.index()] += 1;
                        Some((Place { local: l, path: Vec::new() }, local.ty, None))
                    }
                    Some((LocalRef::Uniform(..), decl_span)) => {
                        self.error(
                            Diagnostic::new(
                                Code::AssignToImmutable,
                                file,
                                target.span,
                                format!("cannot assign to `{name}`, which is a uniform parameter"),
                            )
                            .with_label("assigned here")
                            .with_secondary(file, decl_span, "declared here")
                            .with_note(format!("copy it into a `var` first: `var {name}2 = {name};`")),
                        );
                        None
                    }
                    None if crate::tir::BuiltinInput::from_name(name).is_some()
                        && !self.modules[self.cur.module].scope.contains_key(name) =>
                    {
                        self.error(
                            Diagnostic::new(
                                Code::AssignToImmutable,
                                file,
                                target.span,
                                format!("cannot assign to built-in input `{name}`"),
                            )
                            .with_label("assigned here")
                            .with_note(format!("copy it into a `var` first: `var p = {name};`")),
                        );
                        None
                    }
                    None => {
                        if self.modules[self.cur.module].scope.contains_key(name) {
                            self.error(
                                Diagnostic::new(
                                    Code::InvalidAssignTarget,
                                    file,
                                    target.span,
                                    format!("cannot assign to `{name}`"),
                                )
                                .with_label("not a variable"),
                            );
                        } else {
                            let _ = self.expr(target);
                        }
                        None
                    }
                }
            }
            ExprKind::Field(base, field) => {
                let (mut place, ty, _) = self.place(base)?;
                if matches!(place.path.last(), Some(Access::Swizzle { .. })) {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidAssignTarget,
                            file,
                            target.span,
                            "cannot assign through a swizzle of a swizzle",
                        )
                        .with_label("assign to one swizzle"),
                    );
                    return None;
                }
                // Reuse expression checking on a stand-in value of the base type to type the field.
                let stand_in = self.push_expr(Expr::ZeroValue(ty), ty, base.span);
                let t = self.field(Typed { id: stand_in, ty, abs: None, span: base.span }, field, target.span)?;
                match self.cur.func.exprs[t.id].clone() {
                    Expr::Swizzle { pattern, len, .. } => {
                        let comps = &pattern[..len as usize];
                        if (1..comps.len()).any(|i| comps[..i].contains(&comps[i])) {
                            self.error(
                                Diagnostic::new(
                                    Code::InvalidAssignTarget,
                                    file,
                                    field.span,
                                    format!("swizzle `{}` names a component twice", field.name),
                                )
                                .with_label("repeated component"),
                            );
                            return None;
                        }
                        place.path.push(Access::Swizzle { pattern, len });
                    }
                    Expr::Field { index, .. } => place.path.push(Access::Field(index)),
                    _ => return None,
                }
                Some((place, t.ty, None))
            }
            ExprKind::Index(base, index) => {
                let (mut place, ty, _) = self.place(base)?;
                if matches!(place.path.last(), Some(Access::Swizzle { .. })) {
                    self.error(
                        Diagnostic::new(Code::InvalidAssignTarget, file, target.span, "cannot index into a swizzle")
                            .with_label("not a place"),
                    );
                    return None;
                }
                let i = self.expr(index)?;
                let stand_in = self.push_expr(Expr::ZeroValue(ty), ty, base.span);
                let t = self.index(Typed { id: stand_in, ty, abs: None, span: base.span }, i, target.span)?;
                let Expr::Index { index: idx, .. } = self.cur.func.exprs[t.id].clone() else { return None };
                place.path.push(Access::Index(idx));
                Some((place, t.ty, None))
            }
            ExprKind::Paren(inner) => self.place(inner),
            _ => {
                self.error(
                    Diagnostic::new(Code::InvalidAssignTarget, file, target.span, "cannot assign to this expression")
                        .with_label("not a place")
                        .with_note("assign to a `var`, or to a field, component or element of one"),
                );
                None
            }
        }
    }

    /// Builds an expression that reads the current value of a place.
    fn read_place(&mut self, place: &Place, span: Span) -> Typed {
        let mut cur = self.local_ref_value(LocalRef::Local(place.local), span);
        for a in &place.path {
            let ty = self.cur.func.expr_type(cur.id);
            let (e, t) = match a {
                Access::Field(i) => match self.tir.ty(ty) {
                    Type::Struct(s) => {
                        (Expr::Field { base: cur.id, index: *i }, self.tir.structs[s].fields[*i as usize].ty)
                    }
                    _ => (Expr::Field { base: cur.id, index: *i }, ty),
                },
                Access::Index(i) => {
                    let elem = match self.tir.ty(ty) {
                        Type::Array { base, .. } => base,
                        Type::Vector { scalar, .. } => self.intern(Type::Scalar(scalar)),
                        Type::Matrix { size } => self.intern(Type::Vector { size, scalar: Scalar::Float }),
                        _ => ty,
                    };
                    (Expr::Index { base: cur.id, index: *i }, elem)
                }
                Access::Swizzle { pattern, len } => {
                    let scalar = self.tir.ty(ty).scalar().unwrap_or(Scalar::Float);
                    let t = if *len == 1 {
                        self.intern(Type::Scalar(scalar))
                    } else {
                        self.intern(Type::Vector { size: *len, scalar })
                    };
                    (Expr::Swizzle { vector: cur.id, pattern: *pattern, len: *len }, t)
                }
            };
            let id = self.push_expr(e, t, span);
            cur = Typed { id, ty: t, abs: None, span };
        }
        cur
    }

    fn assign(&mut self, target: &ast::Expr, op: Option<ast::BinaryOp>, op_span: Span, value: &ast::Expr, span: Span) {
        let place = self.place(target);
        let v = self.expr(value);
        let (Some((place, ty, _)), Some(v)) = (place, v) else { return };
        let value = match op {
            None => self.coerce(v, ty, "the assigned value must have the variable's type"),
            Some(op) => {
                let current = self.read_place(&place, target.span);
                let Some(r) = self.binary(op, current, v, op_span.to(value.span)) else { return };
                self.coerce(r, ty, &format!("`{}=` must give a value of the variable's type", op.symbol()))
            }
        };
        if let Some(value) = value {
            self.emit(Stmt::Store { place, value }, span);
        }
    }
}
