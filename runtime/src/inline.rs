//! Inlining for the interpreter: calls to straight-line functions are replaced
//! by the expressions those functions compute.
//!
//! A function whose body is only `let`s and a final `return` computes a pure
//! expression of its parameters. Every call to it is replaced by a copy of that
//! expression with the arguments in place of the parameters, so the
//! interpreter evaluates it without setting up a call frame. Functions are
//! rebuilt callees first, and each rebuilt arena keeps the invariant the
//! interpreter relies on: operands come before the expressions that use them.

use patina_compiler::arena::Arena;
use patina_compiler::tir::{
    Access, Block, Expr, ExprId, Function, FunctionId, LocalId, LocalKind, Module, Statement, Stmt,
};
use std::collections::HashMap;

/// Largest callee body, in expressions, that is copied into its callers.
const MAX_INLINE_EXPRS: usize = 400;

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
    inline: &'a [bool],
}

impl Builder<'_> {
    fn push(&mut self, e: Expr, src: &Function, at: ExprId) -> ExprId {
        let id = self.exprs.append(e, src.exprs.span(at));
        self.types.push(src.expr_type(at));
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
            Expr::Call { function, args } if self.inline[function.index()] => {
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
                    Expr::Call { args, .. } | Expr::Intrinsic { args, .. } => {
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
                self.push(e2, src, e)
            }
        };
        memo.insert(e, new);
        new
    }

    /// The expression a straight-line callee returns, built in this arena.
    fn splice(&mut self, callee: FunctionId, args: &[ExprId]) -> ExprId {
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

    fn block(&mut self, src: &Function, b: &Block, memo: &mut HashMap<ExprId, ExprId>) -> Block {
        let none = HashMap::new();
        let stmts = b
            .stmts
            .iter()
            .map(|s| {
                let kind = match &s.kind {
                    Stmt::Init { local, value } => {
                        Stmt::Init { local: *local, value: self.copy(src, *value, memo, &none) }
                    }
                    Stmt::Store { place, value } => {
                        let value = self.copy(src, *value, memo, &none);
                        let mut place = place.clone();
                        for a in &mut place.path {
                            if let Access::Index(i) = a {
                                *i = self.copy(src, *i, memo, &none);
                            }
                        }
                        Stmt::Store { place, value }
                    }
                    Stmt::If { cond, accept, reject } => {
                        let cond = self.copy(src, *cond, memo, &none);
                        Stmt::If { cond, accept: self.block(src, accept, memo), reject: self.block(src, reject, memo) }
                    }
                    Stmt::For { index, start, end, max_iterations, body } => {
                        let start = self.copy(src, *start, memo, &none);
                        let end = self.copy(src, *end, memo, &none);
                        Stmt::For {
                            index: *index,
                            start,
                            end,
                            max_iterations: *max_iterations,
                            body: self.block(src, body, memo),
                        }
                    }
                    Stmt::Break => Stmt::Break,
                    Stmt::Continue => Stmt::Continue,
                    Stmt::Return(v) => Stmt::Return(self.copy(src, *v, memo, &none)),
                };
                Statement { kind, span: s.span }
            })
            .collect();
        Block { stmts }
    }
}

/// Every function of `module`, rebuilt with calls to straight-line functions inlined.
pub fn inline_module(module: &Module) -> Vec<Function> {
    let n = module.functions.len();
    let inline: Vec<bool> = module.functions.iter().map(|(_, f)| straight_line(f)).collect();
    // Callees before callers: the call graph has no cycles.
    let mut order = Vec::new();
    let mut state = vec![0u8; n];
    for root in 0..n {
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
    for f in order {
        let src = &module.functions[FunctionId::from_index(f)];
        let mut b = Builder { exprs: Arena::new(), types: Vec::new(), done: &done, inline: &inline };
        let mut memo = HashMap::new();
        let body = b.block(src, &src.body, &mut memo);
        let rebuilt = Function { exprs: b.exprs, expr_types: b.types, body, ..src.clone() };
        done[f] = Some(rebuilt);
    }
    done.into_iter()
        .enumerate()
        .map(|(i, f)| f.unwrap_or_else(|| module.functions[FunctionId::from_index(i)].clone()))
        .collect()
}
