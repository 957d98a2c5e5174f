//! Inlining for the interpreter: calls to straight-line functions are replaced
//! by the expressions those functions compute.
//!
//! A function whose body is only `let`s and a final `return` computes a pure
//! expression of its parameters. Every call to it is replaced by a copy of that
//! expression with the arguments in place of the parameters, so the
//! interpreter evaluates it without setting up a call frame. Functions are
//! rebuilt callees first, and each rebuilt arena keeps the invariant the
//! interpreter relies on: operands come before the expressions that use them.
//!
//! Loops with literal bounds and few iterations (the 3x3 neighbourhood of a
//! cellular noise) are unrolled: each iteration's copy of the body reads its
//! index as a literal, so everything that depends only on the index is hoisted
//! out of the batch loop with the other invariant expressions.

use patina_compiler::arena::Arena;
use patina_compiler::tir::{
    Access, Block, Expr, ExprId, Function, FunctionId, Literal, LocalId, LocalKind, Module, Statement, Stmt,
};
use std::collections::HashMap;

/// Largest callee body, in expressions, that is copied into its callers.
const MAX_INLINE_EXPRS: usize = 400;

/// Most iterations of a loop that is unrolled.
const MAX_UNROLL_TRIPS: i64 = 8;
/// Most statements an unrolled loop may expand to, nested loops counted.
const MAX_UNROLL_STATEMENTS: usize = 400;

/// Statements in `b`, those inside nested blocks included.
fn statement_count(b: &Block) -> usize {
    b.stmts
        .iter()
        .map(|s| match &s.kind {
            Stmt::If { accept, reject, .. } => 1 + statement_count(accept) + statement_count(reject),
            Stmt::For { body, .. } => 1 + statement_count(body),
            _ => 1,
        })
        .sum()
}

/// Whether `b` leaves its loop early: a `break` or `continue` outside nested
/// loops. (A loop index is never assigned: the checker refuses it, E0208.)
fn exits_early(b: &Block) -> bool {
    b.stmts.iter().any(|s| match &s.kind {
        Stmt::Break | Stmt::Continue => true,
        Stmt::If { accept, reject, .. } => exits_early(accept) || exits_early(reject),
        _ => false,
    })
}

/// The values of the index of a loop worth unrolling: literal integer bounds,
/// a handful of iterations, a body that runs to its end.
fn unroll_values(src: &Function, stmt: &Stmt) -> Option<Vec<Literal>> {
    let Stmt::For { start, end, max_iterations, body, .. } = stmt else { return None };
    let bound = |e: ExprId| match src.exprs[e] {
        Expr::Literal(Literal::Int(v)) => Some((i64::from(v), true)),
        Expr::Literal(Literal::Uint(v)) => Some((i64::from(v), false)),
        _ => None,
    };
    let ((lo, signed), (hi, _)) = (bound(*start)?, bound(*end)?);
    let trips = (hi - lo).clamp(0, i64::from(max_iterations.unwrap_or(u32::MAX)));
    if trips > MAX_UNROLL_TRIPS || statement_count(body) * trips as usize > MAX_UNROLL_STATEMENTS || exits_early(body) {
        return None;
    }
    Some((lo..lo + trips).map(|v| if signed { Literal::Int(v as i32) } else { Literal::Uint(v as u32) }).collect())
}

/// Whether `f` is `let`s followed by one `return`.
fn straight_line(f: &Function) -> bool {
    let n = f.body.stmts.len();
    n > 0
        && f.exprs.len() <= MAX_INLINE_EXPRS
        && f.entry_point.is_none()
        && f.body.stmts[..n - 1]
            .iter()
            .all(|s| matches!(&s.kind, Stmt::Init { local, .. } if f.locals[*local].kind == LocalKind::Let))
        && matches!(f.body.stmts[n - 1].kind, Stmt::Return(_))
}

struct Builder<'a> {
    exprs: Arena<Expr>,
    types: Vec<patina_compiler::tir::TypeId>,
    done: &'a [Option<Function>],
    /// Per rebuilt function, per expression: the function it was written in.
    done_origins: &'a [Option<Vec<FunctionId>>],
    /// Per built expression: the function it was written in.
    origins: Vec<FunctionId>,
    /// The function being rebuilt.
    me: FunctionId,
    /// The inlined callees whose expressions are being copied, innermost last.
    copying: Vec<FunctionId>,
    inline: &'a [bool],
    /// Per expression: whether it depends only on literals, constants, parameters and built-in inputs.
    invariant: Vec<bool>,
    /// The parameters of the function being rebuilt.
    params: Vec<LocalId>,
    /// The invariant expressions built so far, by their text and type.
    interned: HashMap<(String, patina_compiler::tir::TypeId), ExprId>,
}

impl Builder<'_> {
    fn push(&mut self, e: Expr, src: &Function, at: ExprId) -> ExprId {
        let ty = src.expr_type(at);
        // Expressions of literals, constants, parameters and built-in inputs are
        // built once: unrolled and inlined copies share them.
        let invariant = match &e {
            Expr::Literal(_) | Expr::Const(_) | Expr::Uniform(_) | Expr::Builtin(_) | Expr::ZeroValue(_) => true,
            // Parameters cannot be assigned: one value for the whole call.
            Expr::Local(l) => self.params.contains(l),
            Expr::Call { .. } => false,
            other => other.operands().iter().all(|o| self.invariant.get(o.index()).copied().unwrap_or(false)),
        };
        let key = invariant.then(|| (format!("{e:?}"), ty));
        if let Some(&id) = key.as_ref().and_then(|k| self.interned.get(k)) {
            return id;
        }
        let id = self.exprs.append(e, src.exprs.span(at));
        self.types.push(ty);
        self.invariant.push(invariant);
        let origin = match self.copying.last() {
            None => self.me,
            Some(c) => self.done_origins[c.index()].as_ref().and_then(|o| o.get(at.index()).copied()).unwrap_or(*c),
        };
        self.origins.push(origin);
        if let Some(k) = key {
            self.interned.insert(k, id);
        }
        id
    }

    /// Copies expression `e` of `src`, with `locals` giving the value of locals that are
    /// replaced by expressions (the parameters and `let`s of an inlined callee).
    fn copy(
        &mut self,
        src: &Function,
        e: ExprId,
        memo: &mut HashMap<ExprId, ExprId>,
        locals: &HashMap<LocalId, ExprId>,
    ) -> ExprId {
        if let Some(&m) = memo.get(&e) {
            return m;
        }
        let mut map = |b: &mut Builder<'_>, x: ExprId| b.copy(src, x, memo, locals);
        let new = match &src.exprs[e] {
            Expr::Local(l) if locals.contains_key(l) => locals[l],
            // A call that replaces built-in inputs keeps its frame: the callee reads them there.
            Expr::Call { function, args, inputs } if self.inline[function.index()] && inputs.is_empty() => {
                let args: Vec<ExprId> = args.iter().map(|a| map(self, *a)).collect();
                self.splice(*function, &args)
            }
            other => {
                let mut e2 = other.clone();
                match &mut e2 {
                    Expr::Unary { arg, .. } => *arg = map(self, *arg),
                    Expr::Binary { left, right, .. } => {
                        *left = map(self, *left);
                        *right = map(self, *right);
                    }
                    Expr::Call { args, inputs, .. } => {
                        for a in args.iter_mut() {
                            *a = map(self, *a);
                        }
                        for (_, v) in inputs.iter_mut() {
                            *v = map(self, *v);
                        }
                    }
                    Expr::Intrinsic { args, .. } => {
                        for a in args.iter_mut() {
                            *a = map(self, *a);
                        }
                    }
                    Expr::Compose { components, .. } => {
                        for c in components.iter_mut() {
                            *c = map(self, *c);
                        }
                    }
                    Expr::Splat { value, .. } | Expr::Convert { value, .. } => *value = map(self, *value),
                    Expr::Swizzle { vector, .. } => *vector = map(self, *vector),
                    Expr::Field { base, .. } => *base = map(self, *base),
                    Expr::Index { base, index } => {
                        *base = map(self, *base);
                        *index = map(self, *index);
                    }
                    Expr::Literal(_)
                    | Expr::Const(_)
                    | Expr::ZeroValue(_)
                    | Expr::Local(_)
                    | Expr::Uniform(_)
                    | Expr::Builtin(_) => {}
                }
                // `select(f, t, c)` with a known condition is one of its operands, already built.
                if let Expr::Intrinsic { fun: patina_compiler::intrinsics::Intrinsic::Select, args } = &e2 {
                    if let [f, t, c] = args[..] {
                        if let Expr::Literal(Literal::Bool(c)) = self.exprs[c] {
                            let chosen = if c { t } else { f };
                            memo.insert(e, chosen);
                            return chosen;
                        }
                    }
                }
                let e2 = self.fold(e2);
                self.push(e2, src, e)
            }
        };
        memo.insert(e, new);
        new
    }

    fn literal(&mut self, v: Literal, ty: patina_compiler::tir::TypeId, span: patina_compiler::span::Span) -> ExprId {
        let e = Expr::Literal(v);
        let key = (format!("{e:?}"), ty);
        if let Some(&id) = self.interned.get(&key) {
            return id;
        }
        let id = self.exprs.append(e, span);
        self.types.push(ty);
        self.invariant.push(true);
        self.origins.push(self.copying.last().copied().unwrap_or(self.me));
        self.interned.insert(key, id);
        id
    }

    /// Integer `+`, `-` and `*` of two literals become a literal (wrapping, as
    /// the language defines), so an unrolled loop's `i + 1` is a known index.
    fn fold(&self, e: Expr) -> Expr {
        use patina_compiler::ast::BinaryOp;
        // `float(3)` of an integer literal is a float literal (exact for the small indices of unrolled loops).
        if let Expr::Convert { value, to: patina_compiler::tir::Scalar::Float } = &e {
            return match self.exprs[*value] {
                Expr::Literal(Literal::Int(v)) if v.unsigned_abs() < 1 << 24 => Expr::Literal(Literal::Float(v as f32)),
                Expr::Literal(Literal::Uint(v)) if v < 1 << 24 => Expr::Literal(Literal::Float(v as f32)),
                _ => e,
            };
        }
        let Expr::Binary { op, left, right } = &e else { return e };
        let compare = |a: i64, b: i64| match op {
            BinaryOp::Eq => Some(a == b),
            BinaryOp::Ne => Some(a != b),
            BinaryOp::Lt => Some(a < b),
            BinaryOp::Le => Some(a <= b),
            BinaryOp::Gt => Some(a > b),
            BinaryOp::Ge => Some(a >= b),
            _ => None,
        };
        let known = match (&self.exprs[*left], &self.exprs[*right]) {
            (Expr::Literal(Literal::Int(a)), Expr::Literal(Literal::Int(b))) => compare(i64::from(*a), i64::from(*b)),
            (Expr::Literal(Literal::Uint(a)), Expr::Literal(Literal::Uint(b))) => compare(i64::from(*a), i64::from(*b)),
            _ => None,
        };
        if let Some(v) = known {
            return Expr::Literal(Literal::Bool(v));
        }
        let folded = match (&self.exprs[*left], &self.exprs[*right]) {
            (Expr::Literal(Literal::Int(a)), Expr::Literal(Literal::Int(b))) => match op {
                BinaryOp::Add => Some(Literal::Int(a.wrapping_add(*b))),
                BinaryOp::Sub => Some(Literal::Int(a.wrapping_sub(*b))),
                BinaryOp::Mul => Some(Literal::Int(a.wrapping_mul(*b))),
                _ => None,
            },
            (Expr::Literal(Literal::Uint(a)), Expr::Literal(Literal::Uint(b))) => match op {
                BinaryOp::Add => Some(Literal::Uint(a.wrapping_add(*b))),
                BinaryOp::Sub => Some(Literal::Uint(a.wrapping_sub(*b))),
                BinaryOp::Mul => Some(Literal::Uint(a.wrapping_mul(*b))),
                _ => None,
            },
            _ => None,
        };
        folded.map_or(e, Expr::Literal)
    }

    /// The expression a straight-line callee returns, built in this arena.
    fn splice(&mut self, callee: FunctionId, args: &[ExprId]) -> ExprId {
        self.copying.push(callee);
        let r = self.splice_body(callee, args);
        self.copying.pop();
        r
    }

    fn splice_body(&mut self, callee: FunctionId, args: &[ExprId]) -> ExprId {
        let done = self.done;
        let Some(f) = done[callee.index()].as_ref() else {
            return args.first().copied().unwrap_or_else(|| ExprId::from_index(0));
        };
        let mut locals: HashMap<LocalId, ExprId> = f.params.iter().copied().zip(args.iter().copied()).collect();
        let mut memo = HashMap::new();
        for s in &f.body.stmts {
            match &s.kind {
                Stmt::Init { local, value } => {
                    let v = self.copy(f, *value, &mut memo, &locals);
                    locals.insert(*local, v);
                }
                Stmt::Return(v) => return self.copy(f, *v, &mut memo, &locals),
                _ => {}
            }
        }
        args.first().copied().unwrap_or_else(|| ExprId::from_index(0))
    }

    /// Copies block `b` of `src`; `locals` gives the literal values of the
    /// indices of the loops being unrolled around it.
    fn block(
        &mut self,
        src: &Function,
        b: &Block,
        memo: &mut HashMap<ExprId, ExprId>,
        locals: &HashMap<LocalId, ExprId>,
    ) -> Block {
        let mut scope = locals.clone();
        let mut stmts = Vec::with_capacity(b.stmts.len());
        for s in &b.stmts {
            let none = &scope;
            if let Stmt::Init { local, value } = &s.kind {
                // A `let` of an invariant value is that value wherever it is read.
                if src.locals[*local].kind == LocalKind::Let {
                    let v = self.copy(src, *value, memo, none);
                    if self.invariant[v.index()] {
                        scope.insert(*local, v);
                        continue;
                    }
                    stmts.push(Statement { kind: Stmt::Init { local: *local, value: v }, span: s.span });
                    continue;
                }
            }
            let none = &scope;
            if let (Some(values), Stmt::For { index, body, .. }) = (unroll_values(src, &s.kind), &s.kind) {
                for v in values {
                    // Each iteration is a fresh copy: the memo would share the previous one's expressions.
                    let mut inner = scope.clone();
                    let lit = self.literal(v, src.locals[*index].ty, s.span);
                    inner.insert(*index, lit);
                    stmts.extend(self.block(src, body, &mut HashMap::new(), &inner).stmts);
                }
                continue;
            }
            stmts.push({
                let kind = match &s.kind {
                    Stmt::Init { local, value } => {
                        Stmt::Init { local: *local, value: self.copy(src, *value, memo, none) }
                    }
                    Stmt::Store { place, value } => {
                        let value = self.copy(src, *value, memo, none);
                        let mut place = place.clone();
                        for a in &mut place.path {
                            if let Access::Index(i) = a {
                                *i = self.copy(src, *i, memo, none);
                            }
                        }
                        Stmt::Store { place, value }
                    }
                    Stmt::If { cond, accept, reject } => {
                        let cond = self.copy(src, *cond, memo, none);
                        Stmt::If {
                            cond,
                            accept: self.block(src, accept, memo, none),
                            reject: self.block(src, reject, memo, none),
                        }
                    }
                    Stmt::For { index, start, end, max_iterations, body } => {
                        let start = self.copy(src, *start, memo, none);
                        let end = self.copy(src, *end, memo, none);
                        Stmt::For {
                            index: *index,
                            start,
                            end,
                            max_iterations: *max_iterations,
                            body: self.block(src, body, memo, none),
                        }
                    }
                    Stmt::Break => Stmt::Break,
                    Stmt::Continue => Stmt::Continue,
                    Stmt::Return(v) => Stmt::Return(self.copy(src, *v, memo, none)),
                };
                Statement { kind, span: s.span }
            });
        }
        Block { stmts }
    }
}

/// The functions of a module with calls to straight-line functions inlined.
pub struct Inlined {
    pub functions: Vec<Function>,
    /// Per function, per expression: the function of the module it was written
    /// in (whose file its span is in).
    pub origins: Vec<Vec<FunctionId>>,
}

/// Which functions of `module` a program can run: the entry points, every
/// function outside the standard library (a host or `patina eval` may call
/// one directly), and everything they call. A module holds every function of
/// the standard library modules it imports; most are never called.
pub fn live_functions(module: &Module) -> Vec<bool> {
    let mut live = vec![false; module.functions.len()];
    let mut stack: Vec<FunctionId> = module
        .functions
        .iter()
        .filter(|(_, f)| f.entry_point.is_some() || !f.module.starts_with("std::"))
        .map(|(id, _)| id)
        .collect();
    while let Some(f) = stack.pop() {
        if std::mem::replace(&mut live[f.index()], true) {
            continue;
        }
        stack.extend(module.functions[f].calls().map(|(callee, _)| callee).filter(|c| !live[c.index()]));
    }
    live
}

/// Every function of `module` that is live (see [`live_functions`]), rebuilt
/// with calls to straight-line functions inlined, except calls to the
/// functions `keep` names (which run as native kernels). The others are left
/// as empty functions of the same name and type.
pub fn inline_module(module: &Module, keep: &dyn Fn(FunctionId) -> bool) -> Inlined {
    let n = module.functions.len();
    let live = live_functions(module);
    let inline: Vec<bool> =
        module.functions.iter().map(|(id, f)| live[id.index()] && straight_line(f) && !keep(id)).collect();
    // Callees before callers: the call graph has no cycles.
    let mut order = Vec::new();
    let mut state = vec![0u8; n];
    for root in (0..n).filter(|&f| live[f]) {
        let mut stack = vec![(root, false)];
        while let Some((f, expanded)) = stack.pop() {
            if state[f] == 2 {
                continue;
            }
            if expanded {
                state[f] = 2;
                order.push(f);
                continue;
            }
            state[f] = 1;
            stack.push((f, true));
            for (callee, _) in module.functions[FunctionId::from_index(f)].calls() {
                if state[callee.index()] == 0 {
                    stack.push((callee.index(), false));
                }
            }
        }
    }
    let mut done: Vec<Option<Function>> = (0..n).map(|_| None).collect();
    let mut done_origins: Vec<Option<Vec<FunctionId>>> = (0..n).map(|_| None).collect();
    for f in order {
        let src = &module.functions[FunctionId::from_index(f)];
        let mut b = Builder {
            exprs: Arena::new(),
            types: Vec::new(),
            done: &done,
            done_origins: &done_origins,
            origins: Vec::new(),
            me: FunctionId::from_index(f),
            copying: Vec::new(),
            inline: &inline,
            invariant: Vec::new(),
            params: src.params.clone(),
            interned: HashMap::new(),
        };
        let mut memo = HashMap::new();
        let body = b.block(src, &src.body, &mut memo, &HashMap::new());
        let origins = b.origins;
        let rebuilt = Function { exprs: b.exprs, expr_types: b.types, body, ..src.clone() };
        done[f] = Some(rebuilt);
        done_origins[f] = Some(origins);
    }
    let (functions, origins) = done
        .into_iter()
        .zip(done_origins)
        .enumerate()
        .map(|(i, (f, o))| {
            let id = FunctionId::from_index(i);
            match (f, o) {
                (Some(f), Some(o)) => (f, o),
                _ => {
                    let src = &module.functions[id];
                    (Function::new(&src.name, &src.module, src.ret, src.file, src.span), Vec::new())
                }
            }
        })
        .unzip();
    Inlined { functions, origins }
}
