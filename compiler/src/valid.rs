//! The validator: re-checks the typed IR's invariants independently of the checker.
//!
//! The checker promises backends a well-formed [`Module`] (see the invariants
//! in [`crate::tir`]). This pass verifies that promise from the IR alone: every
//! handle is in range and refers backwards (expressions form a DAG built
//! children first), every operator, call and constructor has operands of the
//! types it needs, statements store values of the right type, and loops are
//! bounded. A failure is a compiler bug, reported as an internal error (E9999)
//! rather than left for a backend to trip over.

use crate::consteval;
use crate::diagnostic::{Code, Diagnostic};
use crate::intrinsics::{self, Pat};
use crate::tir::{
    Access, BinaryOp, Block, Expr, ExprId, Function, FunctionId, Module, Scalar, Stmt, Type, TypeId, UnaryOp,
};

struct Validator<'a> {
    module: &'a Module,
    func: &'a Function,
    errors: Vec<String>,
}

impl Validator<'_> {
    fn ty(&self, e: ExprId) -> Type {
        self.module.ty(self.func.expr_type(e))
    }

    fn fail(&mut self, e: Option<ExprId>, msg: String) {
        let at = e.map(|e| format!(" (expression #{})", e.index())).unwrap_or_default();
        self.errors.push(format!("{msg}{at}"));
    }

    fn type_ok(&self, t: TypeId) -> bool {
        t.index() < self.module.types.len()
    }

    fn expr(&mut self, e: ExprId) {
        let f = self.func;
        let ty = f.expr_type(e);
        let result = self.module.ty(ty);
        let children = f.exprs[e].operands();
        if let Some(bad) = children.iter().find(|c| c.index() >= e.index()) {
            self.fail(Some(e), format!("operand #{} does not precede its user", bad.index()));
            return;
        }
        let name = |t: TypeId| self.module.type_name(t);
        match &f.exprs[e] {
            Expr::Literal(l) => {
                let want = match l {
                    crate::tir::Literal::Bool(_) => Scalar::Bool,
                    crate::tir::Literal::Int(_) => Scalar::Int,
                    crate::tir::Literal::Uint(_) => Scalar::Uint,
                    crate::tir::Literal::Float(_) => Scalar::Float,
                };
                if result != Type::Scalar(want) {
                    self.fail(Some(e), format!("literal has type {}", name(ty)));
                }
            }
            Expr::Const(c) => match self.module.consts.get(*c) {
                Some(def) if def.ty == ty => {}
                _ => self.fail(Some(e), "constant handle or type is wrong".into()),
            },
            Expr::ZeroValue(t) => {
                if *t != ty || matches!(result, Type::Texture(_)) {
                    self.fail(Some(e), "zero value of the wrong type".into());
                }
            }
            Expr::Local(l) => match f.locals.get(*l) {
                Some(local) if local.ty == ty => {}
                _ => self.fail(Some(e), "local handle or type is wrong".into()),
            },
            Expr::Uniform(i) => {
                let param = f
                    .entry_point
                    .and_then(|ep| self.module.entry_points.get(ep))
                    .and_then(|ep| ep.params.get(*i as usize));
                if param.is_none_or(|p| p.ty != ty) {
                    self.fail(Some(e), format!("uniform {i} is not a parameter of this entry point"));
                }
            }
            Expr::Builtin(b) => {
                if result != b.ty() {
                    self.fail(Some(e), format!("built-in `{}` has type {}", b.name(), name(ty)));
                }
            }
            Expr::Unary { op, arg } => {
                let a = self.ty(*arg);
                let ok = f.expr_type(*arg) == ty
                    && match op {
                        UnaryOp::Neg => matches!(a.scalar(), Some(Scalar::Int | Scalar::Float)),
                        UnaryOp::Not => a.scalar() == Some(Scalar::Bool),
                        UnaryOp::BitNot => matches!(a.scalar(), Some(Scalar::Int | Scalar::Uint)),
                    };
                if !ok {
                    self.fail(Some(e), format!("`{}` on {}", op.symbol(), name(f.expr_type(*arg))));
                }
            }
            Expr::Binary { op, left, right } => self.binary(e, *op, *left, *right),
            Expr::Call { function, args, inputs } => {
                self.call(e, *function, args);
                for (k, (b, v)) in inputs.iter().enumerate() {
                    if b.is_uniform() || inputs[..k].iter().any(|(c, _)| c == b) {
                        self.fail(Some(e), format!("input `{}` replaced twice, or a uniform input replaced", b.name()));
                    }
                    if self.ty(*v) != b.ty() {
                        self.fail(Some(e), format!("input `{}` replaced by a {}", b.name(), name(f.expr_type(*v))));
                    }
                }
            }
            Expr::Intrinsic { fun, args } => {
                let arg_types: Vec<Type> = args.iter().map(|a| self.ty(*a)).collect();
                let matched = fun.def().overloads.iter().any(|ov| {
                    ov.params.len() == args.len()
                        && ov.params.iter().zip(&arg_types).find(|(p, _)| **p == Pat::T).is_some_and(|(_, &t)| {
                            ov.class.contains(t)
                                && ov
                                    .params
                                    .iter()
                                    .zip(&arg_types)
                                    .all(|(p, a)| intrinsics::instantiate_arg(*p, t) == *a)
                                && intrinsics::instantiate(ov.ret, t) == result
                        })
                });
                if !matched {
                    self.fail(Some(e), format!("`{}` with operands that match no overload", fun.name()));
                }
            }
            Expr::Compose { ty: t, components } => self.compose(e, *t, components),
            Expr::Splat { size, value } => {
                let ok =
                    matches!(self.ty(*value), Type::Scalar(s) if result == Type::Vector { size: *size, scalar: s });
                if !ok {
                    self.fail(Some(e), "splat of the wrong shape".into());
                }
            }
            Expr::Convert { value, to } => {
                let from = self.ty(*value);
                let ok = match (from, result) {
                    (Type::Scalar(_), Type::Scalar(s)) => s == *to,
                    (Type::Vector { size: a, .. }, Type::Vector { size: b, scalar }) => a == b && scalar == *to,
                    _ => false,
                };
                if !ok {
                    self.fail(Some(e), "conversion of the wrong shape".into());
                }
            }
            Expr::Swizzle { vector, pattern, len } => {
                let ok = match self.ty(*vector) {
                    Type::Vector { size, scalar } => {
                        (1..=4).contains(len)
                            && pattern[..*len as usize].iter().all(|&c| c < size)
                            && if *len == 1 {
                                result == Type::Scalar(scalar)
                            } else {
                                result == Type::Vector { size: *len, scalar }
                            }
                    }
                    _ => false,
                };
                if !ok {
                    self.fail(Some(e), "swizzle out of range or of the wrong type".into());
                }
            }
            Expr::Field { base, index } => {
                let ok = match self.ty(*base) {
                    Type::Struct(s) => self.module.structs[s].fields.get(*index as usize).is_some_and(|fd| fd.ty == ty),
                    _ => false,
                };
                if !ok {
                    self.fail(Some(e), "field access on a non-struct or past its fields".into());
                }
            }
            Expr::Index { base, index } => {
                let elem_ok = match self.ty(*base) {
                    Type::Array { base: b, .. } => b == ty,
                    Type::Vector { scalar, .. } => result == Type::Scalar(scalar),
                    Type::Matrix { size } => result == Type::Vector { size, scalar: Scalar::Float },
                    _ => false,
                };
                if !elem_ok || !matches!(self.ty(*index), Type::Scalar(Scalar::Int | Scalar::Uint)) {
                    self.fail(Some(e), "indexing of the wrong types".into());
                }
            }
        }
    }

    fn binary(&mut self, e: ExprId, op: BinaryOp, left: ExprId, right: ExprId) {
        let f = self.func;
        let (lt, rt, res) = (self.ty(left), self.ty(right), self.ty(e));
        let same = f.expr_type(left) == f.expr_type(right);
        let sv = |t: Type| matches!(t, Type::Scalar(_) | Type::Vector { .. });
        let bool_shape = |t: Type| match t {
            Type::Vector { size, .. } => Type::Vector { size, scalar: Scalar::Bool },
            _ => Type::Scalar(Scalar::Bool),
        };
        let ok = match op {
            BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul | BinaryOp::Div | BinaryOp::Rem => {
                let numeric = sv(lt) && lt.scalar().is_some_and(Scalar::is_numeric);
                (same && numeric && res == lt)
                    || match (op, lt, rt) {
                        (BinaryOp::Mul, Type::Matrix { size: a }, Type::Matrix { size: b }) => a == b && res == lt,
                        (BinaryOp::Add | BinaryOp::Sub, Type::Matrix { .. }, Type::Matrix { .. }) => same && res == lt,
                        (BinaryOp::Mul, Type::Matrix { size: a }, Type::Vector { size: b, scalar: Scalar::Float }) => {
                            a == b && res == rt
                        }
                        (BinaryOp::Mul, Type::Vector { size: a, scalar: Scalar::Float }, Type::Matrix { size: b }) => {
                            a == b && res == lt
                        }
                        (BinaryOp::Mul, Type::Matrix { .. }, Type::Scalar(Scalar::Float)) => res == lt,
                        (BinaryOp::Mul, Type::Scalar(Scalar::Float), Type::Matrix { .. }) => res == rt,
                        _ => false,
                    }
            }
            BinaryOp::Eq | BinaryOp::Ne => same && sv(lt) && res == bool_shape(lt),
            BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge => {
                same && sv(lt) && lt.scalar() != Some(Scalar::Bool) && res == bool_shape(lt)
            }
            BinaryOp::And | BinaryOp::Or => lt == Type::Scalar(Scalar::Bool) && same && res == lt,
            BinaryOp::BitAnd | BinaryOp::BitOr | BinaryOp::BitXor => {
                same && sv(lt) && lt.scalar().is_some() && res == lt
            }
            BinaryOp::Shl | BinaryOp::Shr => {
                sv(lt)
                    && matches!(lt.scalar(), Some(Scalar::Int | Scalar::Uint))
                    && matches!(rt.scalar(), Some(Scalar::Int | Scalar::Uint))
                    && lt.components() == rt.components()
                    && res == lt
            }
        };
        if !ok {
            let (l, r) = (self.module.type_name(f.expr_type(left)), self.module.type_name(f.expr_type(right)));
            self.fail(Some(e), format!("`{}` on {l} and {r}", op.symbol()));
        }
    }

    fn call(&mut self, e: ExprId, function: FunctionId, args: &[ExprId]) {
        let Some(callee) = self.module.functions.get(function) else {
            self.fail(Some(e), "call to a function that does not exist".into());
            return;
        };
        if callee.entry_point.is_some() {
            self.fail(Some(e), "call to an entry point".into());
        }
        let params: Vec<TypeId> = callee.params.iter().map(|p| callee.locals[*p].ty).collect();
        let args: Vec<TypeId> = args.iter().map(|a| self.func.expr_type(*a)).collect();
        if params != args || callee.ret != self.func.expr_type(e) {
            self.fail(Some(e), format!("call to `{}` with arguments of the wrong types", callee.name));
        }
    }

    fn compose(&mut self, e: ExprId, t: TypeId, components: &[ExprId]) {
        let f = self.func;
        let ok = t == f.expr_type(e)
            && match self.module.ty(t) {
                Type::Vector { size, scalar } => {
                    let mut total = 0u8;
                    let all = components.iter().all(|c| match self.ty(*c) {
                        Type::Scalar(s) if s == scalar => {
                            total += 1;
                            true
                        }
                        Type::Vector { size: n, scalar: s } if s == scalar => {
                            total += n;
                            true
                        }
                        _ => false,
                    });
                    all && total == size
                }
                Type::Matrix { size } => {
                    components.len() == size as usize
                        && components.iter().all(|c| self.ty(*c) == Type::Vector { size, scalar: Scalar::Float })
                }
                Type::Array { base, len } => {
                    components.len() == len as usize && components.iter().all(|c| f.expr_type(*c) == base)
                }
                Type::Struct(s) => {
                    let fields = &self.module.structs[s].fields;
                    fields.len() == components.len()
                        && fields.iter().zip(components).all(|(fd, c)| fd.ty == f.expr_type(*c))
                }
                _ => false,
            };
        if !ok {
            self.fail(Some(e), format!("{} built from the wrong components", self.module.type_name(t)));
        }
    }

    fn place_type(&mut self, place: &crate::tir::Place) -> Option<TypeId> {
        let f = self.func;
        let mut t = f.locals.get(place.local)?.ty;
        for (i, a) in place.path.iter().enumerate() {
            t = match (a, self.module.ty(t)) {
                (Access::Field(k), Type::Struct(s)) => self.module.structs[s].fields.get(*k as usize)?.ty,
                (Access::Index(_), Type::Array { base, .. }) => base,
                (Access::Index(_), Type::Vector { scalar, .. }) => self.find_type(Type::Scalar(scalar))?,
                (Access::Index(_), Type::Matrix { size }) => {
                    self.find_type(Type::Vector { size, scalar: Scalar::Float })?
                }
                (Access::Swizzle { pattern, len }, Type::Vector { size, scalar }) if i + 1 == place.path.len() => {
                    let comps = &pattern[..*len as usize];
                    let distinct = (1..comps.len()).all(|j| !comps[..j].contains(&comps[j]));
                    if !distinct || comps.iter().any(|&c| c >= size) {
                        return None;
                    }
                    if *len == 1 {
                        self.find_type(Type::Scalar(scalar))?
                    } else {
                        self.find_type(Type::Vector { size: *len, scalar })?
                    }
                }
                _ => return None,
            };
        }
        Some(t)
    }

    fn find_type(&self, t: Type) -> Option<TypeId> {
        self.module.types.iter().find(|(_, x)| **x == t).map(|(h, _)| h)
    }

    fn block(&mut self, b: &Block, in_loop: bool) {
        let f = self.func;
        for s in &b.stmts {
            match &s.kind {
                Stmt::Init { local, value } => {
                    if f.locals.get(*local).is_none_or(|l| l.ty != f.expr_type(*value)) {
                        self.fail(Some(*value), "initialiser of the wrong type".into());
                    }
                }
                Stmt::Store { place, value } => {
                    if self.place_type(place) != Some(f.expr_type(*value)) {
                        self.fail(Some(*value), "store of the wrong type or to an invalid place".into());
                    }
                    if f.locals.get(place.local).is_some_and(|l| l.kind == crate::tir::LocalKind::Param) {
                        self.fail(Some(*value), "store to a parameter".into());
                    }
                }
                Stmt::If { cond, accept, reject } => {
                    if self.ty(*cond) != Type::Scalar(Scalar::Bool) {
                        self.fail(Some(*cond), "condition is not bool".into());
                    }
                    self.block(accept, in_loop);
                    self.block(reject, in_loop);
                }
                Stmt::For { index, start, end, max_iterations, body } => {
                    let it = f.locals.get(*index).map(|l| l.ty);
                    let int_like =
                        it.is_some_and(|t| matches!(self.module.ty(t), Type::Scalar(Scalar::Int | Scalar::Uint)));
                    if !int_like || Some(f.expr_type(*start)) != it || Some(f.expr_type(*end)) != it {
                        self.fail(Some(*end), "loop bounds and index disagree in type".into());
                    }
                    let constant = consteval::eval(self.module, f, *start).is_ok()
                        && consteval::eval(self.module, f, *end).is_ok();
                    if max_iterations.is_none() && !constant {
                        self.fail(Some(*end), "runtime loop bound without a cap".into());
                    }
                    self.block(body, true);
                }
                Stmt::Break | Stmt::Continue => {
                    if !in_loop {
                        self.fail(None, "`break` or `continue` outside a loop".into());
                    }
                }
                Stmt::Return(v) => {
                    if f.expr_type(*v) != f.ret {
                        self.fail(Some(*v), "return value of the wrong type".into());
                    }
                }
            }
        }
    }
}

/// Validates every function of `module`, returning one internal-error
/// diagnostic per function that breaks an invariant.
pub fn validate(module: &Module) -> Vec<Diagnostic> {
    let mut out = Vec::new();
    for (_, func) in module.functions.iter() {
        let mut v = Validator { module, func, errors: Vec::new() };
        if func.expr_types.len() != func.exprs.len() {
            v.fail(None, "type table and expression arena differ in length".into());
        } else if !func.expr_types.iter().all(|t| v.type_ok(*t)) {
            v.fail(None, "expression type handle out of range".into());
        } else {
            for e in func.exprs.handles() {
                v.expr(e);
            }
            v.block(&func.body, false);
        }
        if let Some(first) = v.errors.first() {
            let mut d = Diagnostic::new(
                Code::Internal,
                func.file,
                func.span,
                format!("internal compiler error: invalid typed IR in `{}`: {first}", func.name),
            )
            .with_label("while compiling this function");
            if v.errors.len() > 1 {
                d = d.with_note(format!("{} more problems in the same function", v.errors.len() - 1));
            }
            out.push(d.with_note("this is a bug in the Patina compiler; please report it with this source"));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]

    use super::validate;
    use crate::diagnostic::Code;
    use crate::intrinsics::Intrinsic;
    use crate::tir::Expr;
    use crate::{check, NoModules};

    /// A scalar that applies to every component reaches the typed IR as a
    /// splat; the scalar itself where the IR needs a vector is a compiler bug.
    #[test]
    fn an_unwidened_scalar_argument_is_an_internal_error() {
        let src = "texture t() -> vec3 { clamp(mix(vec3(0.0), vec3(uv, 1.0), 0.5), 0.25, 0.75) }";
        let mut c = check("t.ptn", src, &mut NoModules);
        assert!(!c.has_errors(), "{}", c.render());
        assert!(validate(&c.module).is_empty());
        let f = c.module.entry_points[0].function;
        let func = &mut c.module.functions[f];
        let (call, splat) = func
            .exprs
            .handles()
            .find_map(|e| match &func.exprs[e] {
                Expr::Intrinsic { fun: Intrinsic::Mix, args } => Some((e, args[2])),
                _ => None,
            })
            .expect("a call to mix");
        let Expr::Splat { value, .. } = func.exprs[splat] else { panic!("mix's scalar argument is not widened") };
        if let Expr::Intrinsic { args, .. } = &mut func.exprs[call] {
            args[2] = value;
        }
        let errors = validate(&c.module);
        assert_eq!(errors.len(), 1);
        assert_eq!(errors[0].code, Code::Internal);
        assert!(errors[0].message.contains("`mix` with operands that match no overload"), "{}", errors[0].message);
    }
}
