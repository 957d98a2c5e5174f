//! Checking expressions: literals, names, operators, calls and constructors.

use super::{suggest, Abstract, Binding, Checker, ConstState, Def, LocalRef, Typed};
use crate::ast::{self, BinaryOp, ExprKind, UnaryOp};
use crate::diagnostic::{Code, Diagnostic};
use crate::intrinsics::{self, Intrinsic, Pat};
use crate::span::Span;
use crate::tir::{BuiltinInput, ConstValue, Expr, ExprId, FunctionId, Literal, Scalar, StructId, Type, TypeId};

/// How well an argument fits a parameter: lower is better.
const EXACT: u32 = 0;
const ABSTRACT_SAME_KIND: u32 = 1;
const ABSTRACT_INT_TO_FLOAT: u32 = 2;

impl Checker {
    pub(crate) fn expr(&mut self, e: &ast::Expr) -> Option<Typed> {
        let span = e.span;
        match &e.kind {
            ExprKind::Error => None,
            ExprKind::Int(text) => self.int_literal(text, span),
            ExprKind::Float(text) => match text.parse::<f64>() {
                Ok(v) if v.is_finite() && v.abs() <= f64::from(f32::MAX) => {
                    let id = self.push_expr(Expr::Literal(Literal::Float(v as f32)), self.t.float, span);
                    Some(Typed { id, ty: self.t.float, abs: Some(Abstract::Float(v)), span })
                }
                _ => {
                    self.error(
                        Diagnostic::new(Code::InvalidLiteral, self.cur_file(), span, "float literal is out of range")
                            .with_label("too large for float"),
                    );
                    None
                }
            },
            ExprKind::Bool(b) => {
                let id = self.push_expr(Expr::Literal(Literal::Bool(*b)), self.t.bool_, span);
                Some(Typed { id, ty: self.t.bool_, abs: None, span })
            }
            ExprKind::Color(text) => self.color_literal(text, span),
            ExprKind::Path(path) => self.path_value(path, span),
            ExprKind::Paren(inner) => self.expr(inner).map(|t| Typed { span, ..t }),
            ExprKind::Unary(op, arg) => {
                let arg = self.expr(arg)?;
                self.unary(*op, arg, span)
            }
            ExprKind::Binary(op, l, r) => {
                let l = self.expr(l);
                let r = self.expr(r);
                self.binary(*op, l?, r?, span)
            }
            ExprKind::Call { callee, args } => self.call(callee, args, span),
            ExprKind::Field(base, field) => {
                let base = self.expr(base)?;
                self.field(base, field, span)
            }
            ExprKind::Index(base, index) => {
                let base = self.expr(base);
                let index = self.expr(index);
                self.index(base?, index?, span)
            }
            ExprKind::Array(items) => self.array_literal(items, span),
            ExprKind::If { cond, then, else_ } => self.if_value(cond, then, else_.as_deref(), span),
            ExprKind::Block(b) => self.block_value(b),
        }
    }

    fn int_literal(&mut self, text: &str, span: Span) -> Option<Typed> {
        let (digits, unsigned) = match text.strip_suffix('u') {
            Some(d) => (d, true),
            None => (text, false),
        };
        let parsed = match digits.strip_prefix("0x").or_else(|| digits.strip_prefix("0X")) {
            Some(hex) => i64::from_str_radix(hex, 16),
            None => digits.parse::<i64>(),
        };
        let file = self.cur_file();
        let Ok(v) = parsed else {
            self.error(
                Diagnostic::new(Code::InvalidLiteral, file, span, "integer literal is out of range")
                    .with_label("too large"),
            );
            return None;
        };
        if unsigned {
            let Ok(u) = u32::try_from(v) else {
                self.error(
                    Diagnostic::new(Code::InvalidLiteral, file, span, format!("{v} is out of range for `uint`"))
                        .with_label("too large for uint"),
                );
                return None;
            };
            let id = self.push_expr(Expr::Literal(Literal::Uint(u)), self.t.uint, span);
            return Some(Typed { id, ty: self.t.uint, abs: None, span });
        }
        let id = self.push_expr(Expr::Literal(Literal::Int(v as i32)), self.t.int, span);
        Some(Typed { id, ty: self.t.int, abs: Some(Abstract::Int(v)), span })
    }

    fn color_literal(&mut self, text: &str, span: Span) -> Option<Typed> {
        let hex = text.trim_start_matches('#');
        let valid = (hex.len() == 6 || hex.len() == 8) && hex.chars().all(|c| c.is_ascii_hexdigit());
        if !valid {
            self.error(
                Diagnostic::new(Code::InvalidLiteral, self.cur_file(), span, "colour literal needs 6 or 8 hex digits")
                    .with_label("malformed colour")
                    .with_note("write `#rrggbb` for a `color` or `#rrggbbaa` for a `vec4`"),
            );
            return None;
        }
        let mut comps = Vec::new();
        for i in 0..hex.len() / 2 {
            let byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap_or(0);
            let v = f32::from(byte) / 255.0;
            // Red, green and blue are sRGB-encoded in the literal and decoded to linear; alpha is linear.
            let linear = if i < 3 { crate::color::srgb_to_linear(v) } else { v };
            comps.push(self.push_expr(Expr::Literal(Literal::Float(linear)), self.t.float, span));
        }
        let ty = self.intern(Type::Vector { size: comps.len() as u8, scalar: Scalar::Float });
        let id = self.push_expr(Expr::Compose { ty, components: comps }, ty, span);
        Some(Typed { id, ty, abs: None, span })
    }

    /// Names a value: a local, a uniform, a constant or a built-in input.
    fn path_value(&mut self, path: &ast::Path, span: Span) -> Option<Typed> {
        let file = self.cur_file();
        if path.segments.len() == 1 {
            let name = &path.segments[0].name;
            if let Some((r, _)) = self.lookup_local(name) {
                if let LocalRef::Local(l) = r {
                    if self.cur.poisoned.contains(&l) {
                        return None;
                    }
                }
                return Some(self.local_ref_value(r, span));
            }
            let binding = self.modules[self.cur.module].scope.get(name).cloned();
            if let Some(b) = binding {
                return self.binding_value(&b, name, span);
            }
            if let Some(b) = BuiltinInput::from_name(name) {
                let ty = self.intern(b.ty());
                let id = self.push_expr(Expr::Builtin(b), ty, span);
                return Some(Typed { id, ty, abs: None, span });
            }
            if builtin_type_or_intrinsic(name) {
                self.error(
                    Diagnostic::new(
                        Code::NotAValue,
                        file,
                        span,
                        format!("`{name}` is a built-in function or type, not a value"),
                    )
                    .with_label("call it with arguments"),
                );
                return None;
            }
            self.unknown_name(name, span);
            return None;
        }
        let (target, item) = self.qualified(path)?;
        let found = self.modules[target].items.get(&item).cloned();
        match found {
            Some((def, def_span, true)) => {
                let b = Binding { def, span: def_span, imported_from: None, from_glob: false };
                self.binding_value(&b, &item, span)
            }
            Some((_, _, false)) => {
                let mname = self.modules[target].name.clone();
                self.error(
                    Diagnostic::new(Code::PrivateItem, file, span, format!("`{item}` is private to module `{mname}`"))
                        .with_label("not public"),
                );
                None
            }
            None => {
                let mname = self.modules[target].name.clone();
                self.error(
                    Diagnostic::new(Code::UnknownName, file, span, format!("module `{mname}` has no item `{item}`"))
                        .with_label("not found"),
                );
                None
            }
        }
    }

    /// Splits `module::item`, reporting a first segment that is not an imported module.
    fn qualified(&mut self, path: &ast::Path) -> Option<(usize, String)> {
        let file = self.cur_file();
        let first = &path.segments[0];
        if path.segments.len() != 2 {
            self.error(
                Diagnostic::new(Code::UnknownName, file, path.span, format!("`{}` is not a name", path.to_text()))
                    .with_label("paths have the form `module::item`"),
            );
            return None;
        }
        match self.modules[self.cur.module].scope.get(&first.name) {
            Some(Binding { def: Def::Module(m), .. }) => Some((*m, path.segments[1].name.clone())),
            Some(Binding { def: Def::Unresolved, .. }) => None,
            _ => {
                self.error(
                    Diagnostic::new(
                        Code::UnknownModule,
                        file,
                        first.span,
                        format!("`{}` is not an imported module", first.name),
                    )
                    .with_label("not a module")
                    .with_note(format!("import it with `use {};`", first.name)),
                );
                None
            }
        }
    }

    fn binding_value(&mut self, b: &Binding, name: &str, span: Span) -> Option<Typed> {
        let file = self.cur_file();
        match &b.def {
            Def::Const(idx) => self.const_value(*idx, span),
            Def::Functions(_) => {
                self.error(
                    Diagnostic::new(Code::NotAValue, file, span, format!("`{name}` is a function, not a value"))
                        .with_label("call it with arguments"),
                );
                None
            }
            Def::Struct(_) => {
                self.error(
                    Diagnostic::new(Code::NotAValue, file, span, format!("`{name}` is a struct type, not a value"))
                        .with_label("construct it with `(...)`"),
                );
                None
            }
            Def::Module(_) => {
                self.error(
                    Diagnostic::new(Code::NotAValue, file, span, format!("`{name}` is a module, not a value"))
                        .with_label("name an item with `module::item`"),
                );
                None
            }
            Def::Unresolved => None,
            Def::Ambiguous(from) => {
                self.error(
                    Diagnostic::new(
                        Code::DuplicateDefinition,
                        file,
                        span,
                        format!("`{name}` is ambiguous: glob imports bring it from {}", from.join(" and ")),
                    )
                    .with_label("ambiguous name")
                    .with_note("import it by name to choose one"),
                );
                None
            }
        }
    }

    fn const_value(&mut self, idx: usize, span: Span) -> Option<Typed> {
        if matches!(self.consts[idx], ConstState::Pending { .. }) {
            let saved = std::mem::replace(&mut self.cur, super::FnState::empty(&self.t));
            self.resolve_const(idx);
            self.cur = saved;
        }
        match &self.consts[idx] {
            ConstState::InProgress => {
                self.error(
                    Diagnostic::new(Code::ConstEvalError, self.cur_file(), span, "constant depends on itself")
                        .with_label("cycle through this constant"),
                );
                None
            }
            ConstState::Pending { .. } => None,
            ConstState::Done { abstract_value: Some(a), .. } => {
                let a = *a;
                Some(self.abstract_literal(a, span))
            }
            ConstState::Done { id: Some(c), value: Some((_, ty)), .. } => {
                let (c, ty) = (*c, *ty);
                let id = self.push_expr(Expr::Const(c), ty, span);
                Some(Typed { id, ty, abs: None, span })
            }
            ConstState::Done { .. } => None,
        }
    }

    fn abstract_literal(&mut self, a: Abstract, span: Span) -> Typed {
        let (lit, ty) = match a {
            Abstract::Int(v) => (Literal::Int(v as i32), self.t.int),
            Abstract::Float(v) => (Literal::Float(v as f32), self.t.float),
        };
        let id = self.push_expr(Expr::Literal(lit), ty, span);
        Typed { id, ty, abs: Some(a), span }
    }

    pub(crate) fn local_ref_value(&mut self, r: LocalRef, span: Span) -> Typed {
        match r {
            LocalRef::Local(l) => {
                self.cur.reads[l.index()] += 1;
                let ty = self.cur.func.locals[l].ty;
                let id = self.push_expr(Expr::Local(l), ty, span);
                Typed { id, ty, abs: None, span }
            }
            LocalRef::Uniform(i, ty) => {
                let id = self.push_expr(Expr::Uniform(i), ty, span);
                Typed { id, ty, abs: None, span }
            }
        }
    }

    fn unknown_name(&mut self, name: &str, span: Span) {
        // Names from other shading languages, and what Patina calls them.
        const FOREIGN: &[(&str, &str)] = &[
            ("mod", "Patina writes it `x % y` (`x - y * trunc(x / y)`); GLSL's `mod` is `x - y * floor(x / y)`, and `fract(x)` for y = 1"),
            ("fmod", "Patina writes it `x % y` (`x - y * trunc(x / y)`)"),
            ("lerp", "Patina calls it `mix(a, b, t)`"),
            ("frac", "Patina calls it `fract(x)`"),
            ("rsqrt", "Patina calls it `inverseSqrt(x)`"),
            ("inversesqrt", "Patina calls it `inverseSqrt(x)`"),
            ("atan2f", "Patina calls it `atan2(y, x)`"),
            ("ddx", "Patina calls it `dx(x)`"),
            ("ddy", "Patina calls it `dy(x)`"),
            ("dFdx", "Patina calls it `dx(x)`"),
            ("dFdy", "Patina calls it `dy(x)`"),
            ("dpdx", "Patina calls it `dx(x)`"),
            ("dpdy", "Patina calls it `dy(x)`"),
            ("texture2D", "sample images with `tex::sample(img, uv)` (`use tex::*;`)"),
        ];
        if let Some((_, hint)) = FOREIGN.iter().find(|(n, _)| *n == name) {
            let d = Diagnostic::new(Code::UnknownName, self.cur_file(), span, format!("unknown name `{name}`"))
                .with_label("not found in this scope")
                .with_note(hint.to_string());
            self.error(d);
            return;
        }
        let mut candidates: Vec<String> = self.cur.scopes.iter().flatten().map(|(n, _, _)| n.clone()).collect();
        candidates.extend(self.modules[self.cur.module].scope.keys().cloned());
        candidates.extend(BuiltinInput::ALL.iter().map(|b| b.name().to_string()));
        candidates.extend(intrinsics::TABLE.iter().map(|d| d.name.to_string()));
        let mut d = Diagnostic::new(Code::UnknownName, self.cur_file(), span, format!("unknown name `{name}`"))
            .with_label("not found in this scope");
        if let Some(s) = suggest(name, candidates.iter().map(String::as_str)) {
            d = d.with_note(format!("did you mean `{s}`?"));
        } else if let Some((module, _)) = patina_stdlib::MODULES.iter().find(|(_, src)| defines_pub_fn(src, name)) {
            d = d.with_note(format!("the standard library has it: `use {module}::{{{name}}};`"));
        }
        self.error(d);
    }

    /// Gives an abstract literal its default type: `int` or `float`.
    pub(crate) fn concretize(&mut self, t: Typed) -> Typed {
        match t.abs {
            Some(Abstract::Int(v)) => {
                if i32::try_from(v).is_err() {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidLiteral,
                            self.cur_file(),
                            t.span,
                            format!("{v} is out of range for `int`"),
                        )
                        .with_label("too large for int")
                        .with_note("write it with a `u` suffix for a `uint`"),
                    );
                }
                Typed { abs: None, ..t }
            }
            _ => Typed { abs: None, ..t },
        }
    }

    /// How an abstract literal can become `target`, if at all.
    fn abstract_fit(&self, a: Abstract, target: TypeId) -> Option<(u32, Literal)> {
        match (a, self.tir.ty(target)) {
            (Abstract::Int(v), Type::Scalar(Scalar::Int)) => {
                i32::try_from(v).ok().map(|i| (ABSTRACT_SAME_KIND, Literal::Int(i)))
            }
            (Abstract::Int(v), Type::Scalar(Scalar::Uint)) => {
                u32::try_from(v).ok().map(|u| (ABSTRACT_SAME_KIND, Literal::Uint(u)))
            }
            (Abstract::Int(v), Type::Scalar(Scalar::Float)) => Some((ABSTRACT_INT_TO_FLOAT, Literal::Float(v as f32))),
            (Abstract::Float(v), Type::Scalar(Scalar::Float)) => Some((ABSTRACT_SAME_KIND, Literal::Float(v as f32))),
            _ => None,
        }
    }

    /// How an array of untyped literals fits an array type, if it does.
    fn abstract_array_fit(&self, t: &Typed, target: TypeId) -> Option<(u32, Vec<Literal>)> {
        let values = self.cur.abstract_arrays.get(&t.id)?;
        let Type::Array { base, len } = self.tir.ty(target) else { return None };
        if len as usize != values.len() {
            return None;
        }
        let fits: Option<Vec<(u32, Literal)>> = values.iter().map(|v| self.abstract_fit(*v, base)).collect();
        let fits = fits?;
        let cost = fits.iter().map(|f| f.0).max().unwrap_or(EXACT);
        Some((cost, fits.into_iter().map(|f| f.1).collect()))
    }

    /// The cost of passing `t` where `target` is expected, or `None` if it does not fit.
    pub(crate) fn fit_cost(&self, t: &Typed, target: TypeId) -> Option<u32> {
        if t.ty != target {
            if let Some((cost, _)) = self.abstract_array_fit(t, target) {
                return Some(cost);
            }
        }
        if let Some(a) = t.abs {
            if let Some((cost, _)) = self.abstract_fit(a, target) {
                return Some(cost);
            }
        }
        (t.ty == target).then_some(EXACT)
    }

    /// Converts `t` to `target` (fixing an abstract literal's type), or reports a mismatch.
    pub(crate) fn coerce(&mut self, t: Typed, target: TypeId, context: &str) -> Option<ExprId> {
        if let Some(a) = t.abs {
            if let Some((_, lit)) = self.abstract_fit(a, target) {
                self.cur.func.exprs[t.id] = Expr::Literal(lit);
                self.cur.func.expr_types[t.id.index()] = target;
                return Some(t.id);
            }
        }
        if t.ty == target {
            let _ = self.concretize(t);
            return Some(t.id);
        }
        if let Some((_, literals)) = self.abstract_array_fit(&t, target) {
            if let (Expr::Compose { components, .. }, Type::Array { base, .. }) =
                (self.cur.func.exprs[t.id].clone(), self.tir.ty(target))
            {
                for (c, lit) in components.iter().zip(literals) {
                    self.cur.func.exprs[*c] = Expr::Literal(lit);
                    self.cur.func.expr_types[c.index()] = base;
                }
                self.cur.func.exprs[t.id] = Expr::Compose { ty: target, components };
                self.cur.func.expr_types[t.id.index()] = target;
                return Some(t.id);
            }
        }
        let (want, found) = (self.type_name(target), self.type_name(t.ty));
        let mut d =
            Diagnostic::new(Code::TypeMismatch, self.cur_file(), t.span, format!("expected `{want}`, found `{found}`"))
                .with_label(format!("this is `{found}`"));
        if !context.is_empty() {
            d = d.with_note(context.to_string());
        }
        if let (Some(ws), Some(fs)) = (self.tir.ty(target).scalar(), self.tir.ty(t.ty).scalar()) {
            if self.tir.ty(target).components() == self.tir.ty(t.ty).components() && ws != fs {
                d = d.with_note(format!("convert it explicitly with `{want}(...)`"));
            }
        }
        match (self.tir.ty(target), self.tir.ty(t.ty)) {
            (Type::Vector { size: 3, scalar: Scalar::Float }, Type::Scalar(Scalar::Float)) => {
                d = d.with_note("`color` is `vec3`: a grey of that value is `color(x)` (or `vec3(x)`)");
            }
            (Type::Vector { size, scalar }, Type::Scalar(s)) if scalar == s => {
                d = d.with_note(format!("a `{want}` with every component equal to it is `{want}(x)`; size {size}"));
            }
            _ => {}
        }
        self.error(d);
        None
    }

    fn unary(&mut self, op: UnaryOp, arg: Typed, span: Span) -> Option<Typed> {
        if let Some(a) = arg.abs {
            let folded = match (op, a) {
                (UnaryOp::Neg, Abstract::Int(v)) => Some(Abstract::Int(v.wrapping_neg())),
                (UnaryOp::Neg, Abstract::Float(v)) => Some(Abstract::Float(-v)),
                (UnaryOp::BitNot, Abstract::Int(v)) => Some(Abstract::Int(!v)),
                _ => None,
            };
            if let Some(f) = folded {
                return Some(self.abstract_literal(f, span));
            }
        }
        let arg = self.concretize(arg);
        let t = self.tir.ty(arg.ty);
        let ok = match op {
            UnaryOp::Neg => {
                matches!(t.scalar(), Some(Scalar::Int | Scalar::Float)) && !matches!(t, Type::Matrix { .. })
            }
            UnaryOp::Not => t.scalar() == Some(Scalar::Bool),
            UnaryOp::BitNot => matches!(t.scalar(), Some(Scalar::Int | Scalar::Uint)),
        };
        if !ok {
            let tn = self.type_name(arg.ty);
            let what = match op {
                UnaryOp::Neg => "int, float or their vectors",
                UnaryOp::Not => "bool or a bool vector",
                UnaryOp::BitNot => "int, uint or their vectors",
            };
            self.error(
                Diagnostic::new(
                    Code::InvalidUnaryOperand,
                    self.cur_file(),
                    span,
                    format!("cannot apply `{}` to `{tn}`", op.symbol()),
                )
                .with_secondary(self.cur_file(), arg.span, format!("this is `{tn}`"))
                .with_note(format!("`{}` takes {what}", op.symbol())),
            );
            return None;
        }
        let id = self.push_expr(Expr::Unary { op, arg: arg.id }, arg.ty, span);
        Some(Typed { id, ty: arg.ty, abs: None, span })
    }

    fn fold_abstract(&mut self, op: BinaryOp, a: Abstract, b: Abstract, span: Span) -> Option<Option<Typed>> {
        use Abstract::{Float as F, Int as I};
        let cmp = matches!(op, BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge);
        if cmp {
            return None;
        }
        let r = match (a, b) {
            (I(x), I(y)) => I(match op {
                BinaryOp::Add => x.checked_add(y)?,
                BinaryOp::Sub => x.checked_sub(y)?,
                BinaryOp::Mul => x.checked_mul(y)?,
                BinaryOp::Div | BinaryOp::Rem if y == 0 => {
                    self.error(
                        Diagnostic::new(
                            Code::ConstEvalError,
                            self.cur_file(),
                            span,
                            "division by zero in a constant expression",
                        )
                        .with_label("divides by zero"),
                    );
                    return Some(None);
                }
                BinaryOp::Div => x.checked_div(y)?,
                BinaryOp::Rem => x.checked_rem(y)?,
                BinaryOp::BitAnd => x & y,
                BinaryOp::BitOr => x | y,
                BinaryOp::BitXor => x ^ y,
                BinaryOp::Shl if (0..32).contains(&y) => x.checked_shl(y as u32)?,
                BinaryOp::Shr if (0..32).contains(&y) => x >> y,
                _ => return None,
            }),
            (F(_), _) | (_, F(_)) => {
                let to_f = |v: Abstract| match v {
                    I(i) => i as f64,
                    F(f) => f,
                };
                let (x, y) = (to_f(a), to_f(b));
                let r = match op {
                    BinaryOp::Add => x + y,
                    BinaryOp::Sub => x - y,
                    BinaryOp::Mul => x * y,
                    BinaryOp::Div => x / y,
                    // The float remainder's definition (see `consteval::float_rem`), at the
                    // precision of untyped literals, as WGSL's abstract floats.
                    BinaryOp::Rem => x - y * (x / y).trunc(),
                    _ => return None,
                };
                if !r.is_finite() || r.abs() > f64::from(f32::MAX) {
                    self.error(
                        Diagnostic::new(
                            Code::ConstEvalError,
                            self.cur_file(),
                            span,
                            "constant expression is not a finite float",
                        )
                        .with_label("gives infinity or NaN"),
                    );
                    return Some(None);
                }
                F(r)
            }
        };
        Some(Some(self.abstract_literal(r, span)))
    }

    pub(crate) fn binary(&mut self, op: BinaryOp, l: Typed, r: Typed, span: Span) -> Option<Typed> {
        if let (Some(a), Some(b)) = (l.abs, r.abs) {
            if let Some(folded) = self.fold_abstract(op, a, b, span) {
                return folded;
            }
        }
        // An abstract operand takes the scalar type of the other one.
        let is_shift = matches!(op, BinaryOp::Shl | BinaryOp::Shr);
        let (l, r) = match (l.abs, r.abs) {
            (Some(_), None) if !is_shift => (self.adapt(l, r.ty), r),
            (None, Some(_)) if is_shift => {
                let shape = self.tir.ty(l.ty);
                let target = match shape {
                    Type::Vector { size, .. } => self.intern(Type::Vector { size, scalar: Scalar::Uint }),
                    _ => self.t.uint,
                };
                let r = self.adapt(r, target);
                (l, r)
            }
            (None, Some(_)) => (l, self.adapt(r, l.ty)),
            _ => (self.concretize(l), self.concretize(r)),
        };
        let (l, r) = (self.concretize(l), self.concretize(r));
        let (lt, rt) = (self.tir.ty(l.ty), self.tir.ty(r.ty));
        let file = self.cur_file();
        let fail = |c: &mut Checker, note: &str| {
            let (ln, rn) = (c.type_name(l.ty), c.type_name(r.ty));
            let mut d = Diagnostic::new(
                Code::InvalidBinaryOperands,
                file,
                span,
                format!("cannot apply `{}` to `{ln}` and `{rn}`", op.symbol()),
            )
            .with_secondary(file, l.span, format!("`{ln}`"))
            .with_secondary(file, r.span, format!("`{rn}`"));
            if !note.is_empty() {
                d = d.with_note(note.to_string());
            }
            c.error(d);
            None
        };
        let bool_shape = |c: &mut Checker, t: Type| -> TypeId {
            match t {
                Type::Vector { size, .. } => c.intern(Type::Vector { size, scalar: Scalar::Bool }),
                _ => c.t.bool_,
            }
        };
        let sv = |t: Type| matches!(t, Type::Scalar(_) | Type::Vector { .. });
        match op {
            BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul | BinaryOp::Div | BinaryOp::Rem => {
                let numeric = |t: Type| sv(t) && t.scalar().is_some_and(Scalar::is_numeric);
                if numeric(lt) && numeric(rt) && lt.scalar() == rt.scalar() {
                    let (a, b, ty) = match (lt, rt) {
                        (Type::Vector { size, .. }, Type::Scalar(_)) => (l.id, self.splat(r, size), l.ty),
                        (Type::Scalar(_), Type::Vector { size, .. }) => (self.splat(l, size), r.id, r.ty),
                        _ if l.ty == r.ty => (l.id, r.id, l.ty),
                        _ => return fail(self, "vector operands must have the same size"),
                    };
                    let id = self.push_expr(Expr::Binary { op, left: a, right: b }, ty, span);
                    return Some(Typed { id, ty, abs: None, span });
                }
                let float = Some(Scalar::Float);
                let result = match (op, lt, rt) {
                    (BinaryOp::Mul, Type::Matrix { size: a }, Type::Matrix { size: b }) if a == b => Some(l.ty),
                    (BinaryOp::Add | BinaryOp::Sub, Type::Matrix { size: a }, Type::Matrix { size: b }) if a == b => {
                        Some(l.ty)
                    }
                    (BinaryOp::Mul, Type::Matrix { size: a }, Type::Vector { size: b, scalar: Scalar::Float })
                        if a == b =>
                    {
                        Some(r.ty)
                    }
                    (BinaryOp::Mul, Type::Vector { size: a, scalar: Scalar::Float }, Type::Matrix { size: b })
                        if a == b =>
                    {
                        Some(l.ty)
                    }
                    (BinaryOp::Mul, Type::Matrix { .. }, Type::Scalar(_)) if rt.scalar() == float => Some(l.ty),
                    (BinaryOp::Mul, Type::Scalar(_), Type::Matrix { .. }) if lt.scalar() == float => Some(r.ty),
                    _ => None,
                };
                match result {
                    Some(ty) => {
                        let id = self.push_expr(Expr::Binary { op, left: l.id, right: r.id }, ty, span);
                        Some(Typed { id, ty, abs: None, span })
                    }
                    None => {
                        let note = if lt.scalar() != rt.scalar() && numeric(lt) && numeric(rt) {
                            "operands must have the same scalar type; convert one with a constructor such as `float(...)`"
                        } else {
                            ""
                        };
                        fail(self, note)
                    }
                }
            }
            BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge => {
                let ordered = !matches!(op, BinaryOp::Eq | BinaryOp::Ne);
                if l.ty != r.ty || !sv(lt) || (ordered && lt.scalar() == Some(Scalar::Bool)) {
                    return fail(self, "comparison needs two scalars or vectors of the same type");
                }
                let ty = bool_shape(self, lt);
                let id = self.push_expr(Expr::Binary { op, left: l.id, right: r.id }, ty, span);
                Some(Typed { id, ty, abs: None, span })
            }
            BinaryOp::And | BinaryOp::Or => {
                if lt != Type::Scalar(Scalar::Bool) || rt != Type::Scalar(Scalar::Bool) {
                    return fail(self, "`&&` and `||` take two `bool`s");
                }
                let id = self.push_expr(Expr::Binary { op, left: l.id, right: r.id }, self.t.bool_, span);
                Some(Typed { id, ty: self.t.bool_, abs: None, span })
            }
            BinaryOp::BitAnd | BinaryOp::BitOr | BinaryOp::BitXor => {
                let ok_scalar = match lt.scalar() {
                    Some(Scalar::Int | Scalar::Uint) => true,
                    Some(Scalar::Bool) => op != BinaryOp::BitXor,
                    _ => false,
                };
                if l.ty != r.ty || !sv(lt) || !ok_scalar {
                    return fail(self, "bitwise operators take two ints or two uints of the same shape");
                }
                let id = self.push_expr(Expr::Binary { op, left: l.id, right: r.id }, l.ty, span);
                Some(Typed { id, ty: l.ty, abs: None, span })
            }
            BinaryOp::Shl | BinaryOp::Shr => {
                let int_sv = |t: Type| sv(t) && matches!(t.scalar(), Some(Scalar::Int | Scalar::Uint));
                if !int_sv(lt) || !int_sv(rt) || lt.components() != rt.components() {
                    return fail(self, "shifts take an int or uint, and a shift amount of the same shape");
                }
                let id = self.push_expr(Expr::Binary { op, left: l.id, right: r.id }, l.ty, span);
                Some(Typed { id, ty: l.ty, abs: None, span })
            }
        }
    }

    /// Fixes an abstract operand to the scalar type of `other` when it fits.
    fn adapt(&mut self, t: Typed, other: TypeId) -> Typed {
        let Some(a) = t.abs else { return t };
        let scalar = self.tir.ty(other).scalar();
        let target = match scalar {
            Some(s) => self.intern(Type::Scalar(s)),
            None => return self.concretize(t),
        };
        if let Some((_, lit)) = self.abstract_fit(a, target) {
            self.cur.func.exprs[t.id] = Expr::Literal(lit);
            self.cur.func.expr_types[t.id.index()] = target;
            return Typed { ty: target, abs: None, ..t };
        }
        self.concretize(t)
    }

    fn splat(&mut self, t: Typed, size: u8) -> ExprId {
        let ty = self.intern(Type::Vector { size, scalar: self.tir.ty(t.ty).scalar().unwrap_or(Scalar::Float) });
        self.push_expr(Expr::Splat { size, value: t.id }, ty, t.span)
    }

    pub(crate) fn field(&mut self, base: Typed, field: &ast::Ident, span: Span) -> Option<Typed> {
        let file = self.cur_file();
        let bt = self.tir.ty(base.ty);
        match bt {
            Type::Vector { size, scalar } => {
                let pattern = match parse_swizzle(&field.name, size) {
                    Ok(p) => p,
                    Err(msg) => {
                        let tn = self.type_name(base.ty);
                        self.error(
                            Diagnostic::new(
                                Code::NoSuchField,
                                file,
                                field.span,
                                format!("invalid swizzle `{}` on `{tn}`: {msg}", field.name),
                            )
                            .with_label("not a swizzle of this vector"),
                        );
                        return None;
                    }
                };
                let len = pattern.len() as u8;
                let mut pat = [0u8; 4];
                pat[..pattern.len()].copy_from_slice(&pattern);
                let ty = if len == 1 {
                    self.intern(Type::Scalar(scalar))
                } else {
                    self.intern(Type::Vector { size: len, scalar })
                };
                let id = self.push_expr(Expr::Swizzle { vector: base.id, pattern: pat, len }, ty, span);
                Some(Typed { id, ty, abs: None, span })
            }
            Type::Struct(s) => {
                let def = &self.tir.structs[s];
                match def.fields.iter().position(|f| f.name == field.name) {
                    Some(i) => {
                        let ty = def.fields[i].ty;
                        let id = self.push_expr(Expr::Field { base: base.id, index: i as u32 }, ty, span);
                        Some(Typed { id, ty, abs: None, span })
                    }
                    None => {
                        let name = def.name.clone();
                        let names: Vec<String> = def.fields.iter().map(|f| f.name.clone()).collect();
                        let mut d = Diagnostic::new(
                            Code::NoSuchField,
                            file,
                            field.span,
                            format!("struct `{name}` has no field `{}`", field.name),
                        )
                        .with_label("unknown field");
                        if let Some(sg) = suggest(&field.name, names.iter().map(String::as_str)) {
                            d = d.with_note(format!("did you mean `{sg}`?"));
                        } else {
                            d = d.with_note(format!("its fields are: {}", names.join(", ")));
                        }
                        self.error(d);
                        None
                    }
                }
            }
            _ => {
                let tn = self.type_name(base.ty);
                self.error(
                    Diagnostic::new(Code::NoSuchField, file, field.span, format!("`{tn}` has no fields"))
                        .with_secondary(file, base.span, format!("this is `{tn}`")),
                );
                None
            }
        }
    }

    pub(crate) fn index(&mut self, base: Typed, index: Typed, span: Span) -> Option<Typed> {
        let file = self.cur_file();
        let base = self.concretize(base);
        let elem = match self.tir.ty(base.ty) {
            Type::Array { base: b, .. } => b,
            Type::Vector { scalar, .. } => self.intern(Type::Scalar(scalar)),
            Type::Matrix { size } => self.intern(Type::Vector { size, scalar: Scalar::Float }),
            _ => {
                let tn = self.type_name(base.ty);
                self.error(
                    Diagnostic::new(Code::NotIndexable, file, span, format!("cannot index a value of type `{tn}`"))
                        .with_secondary(file, base.span, format!("this is `{tn}`")),
                );
                return None;
            }
        };
        let index = if index.abs.is_some() { self.adapt(index, self.t.int) } else { index };
        if !matches!(self.tir.ty(index.ty), Type::Scalar(Scalar::Int | Scalar::Uint)) {
            let tn = self.type_name(index.ty);
            self.error(
                Diagnostic::new(
                    Code::TypeMismatch,
                    file,
                    index.span,
                    format!("index must be `int` or `uint`, found `{tn}`"),
                )
                .with_label(format!("this is `{tn}`")),
            );
            return None;
        }
        // A constant index must be in range, as in WGSL; a run-time index is clamped.
        let len = match self.tir.ty(base.ty) {
            Type::Array { len, .. } => Some(len),
            Type::Vector { size, .. } | Type::Matrix { size } => Some(u32::from(size)),
            _ => None,
        };
        let known = match crate::consteval::eval(&self.tir, &self.cur.func, index.id) {
            Ok(ConstValue::Int(i)) => Some(i64::from(i)),
            Ok(ConstValue::Uint(u)) => Some(i64::from(u)),
            _ => None,
        };
        if let (Some(len), Some(k)) = (len, known) {
            if k < 0 || k >= i64::from(len) {
                let tn = self.type_name(base.ty);
                self.error(
                    Diagnostic::new(
                        Code::IndexOutOfBounds,
                        file,
                        index.span,
                        format!("index {k} is out of bounds for `{tn}`"),
                    )
                    .with_label(format!("the valid indices are 0 to {}", i64::from(len) - 1))
                    .with_secondary(file, base.span, format!("this is `{tn}`")),
                );
                return None;
            }
        }
        let id = self.push_expr(Expr::Index { base: base.id, index: index.id }, elem, span);
        Some(Typed { id, ty: elem, abs: None, span })
    }

    fn array_literal(&mut self, items: &[ast::Expr], span: Span) -> Option<Typed> {
        let file = self.cur_file();
        let checked: Vec<Option<Typed>> = items.iter().map(|e| self.expr(e)).collect();
        let checked: Vec<Typed> = checked.into_iter().collect::<Option<_>>()?;
        let abstract_values: Option<Vec<Abstract>> = checked.iter().map(|t| t.abs).collect();
        if checked.is_empty() {
            self.error(
                Diagnostic::new(Code::InvalidConstructor, file, span, "cannot infer the type of an empty array")
                    .with_label("empty array")
                    .with_note("arrays have at least one element"),
            );
            return None;
        }
        if checked.len() as u32 > super::MAX_ARRAY_LEN {
            self.error(
                Diagnostic::new(Code::InvalidArraySize, file, span, "array literal is too long")
                    .with_label("too many elements"),
            );
            return None;
        }
        // The element type is the first non-abstract element's, else the first's default.
        let elem = match checked.iter().find(|t| t.abs.is_none()) {
            Some(t) => t.ty,
            None => {
                if checked.iter().any(|t| matches!(t.abs, Some(Abstract::Float(_)))) {
                    self.t.float
                } else {
                    self.t.int
                }
            }
        };
        if matches!(self.tir.ty(elem), Type::Texture(_)) {
            self.error(
                Diagnostic::new(Code::InvalidTypeUse, file, span, "arrays of textures are not allowed")
                    .with_label("texture elements"),
            );
            return None;
        }
        let mut comps = Vec::new();
        for t in checked {
            comps.push(self.coerce(t, elem, "array elements must all have the same type")?);
        }
        let ty = self.intern(Type::Array { base: elem, len: comps.len() as u32 });
        let id = self.push_expr(Expr::Compose { ty, components: comps }, ty, span);
        if let Some(values) = abstract_values {
            self.cur.abstract_arrays.insert(id, values);
        }
        Some(Typed { id, ty, abs: None, span })
    }

    /// Builds an expression for a compile-time value.
    pub(crate) fn const_to_expr(&mut self, v: &ConstValue, ty: TypeId, span: Span) -> ExprId {
        match v {
            ConstValue::Bool(b) => self.push_expr(Expr::Literal(Literal::Bool(*b)), ty, span),
            ConstValue::Int(i) => self.push_expr(Expr::Literal(Literal::Int(*i)), ty, span),
            ConstValue::Uint(u) => self.push_expr(Expr::Literal(Literal::Uint(*u)), ty, span),
            ConstValue::Float(f) => self.push_expr(Expr::Literal(Literal::Float(*f)), ty, span),
            ConstValue::Composite(t, parts) => {
                let part_types: Vec<TypeId> = match self.tir.ty(*t) {
                    Type::Vector { scalar, .. } => vec![self.intern(Type::Scalar(scalar)); parts.len()],
                    Type::Matrix { size } => {
                        vec![self.intern(Type::Vector { size, scalar: Scalar::Float }); parts.len()]
                    }
                    Type::Array { base, .. } => vec![base; parts.len()],
                    Type::Struct(s) => self.tir.structs[s].fields.iter().map(|f| f.ty).collect(),
                    _ => vec![self.t.float; parts.len()],
                };
                let comps = parts.iter().zip(part_types).map(|(p, pt)| self.const_to_expr(p, pt, span)).collect();
                self.push_expr(Expr::Compose { ty: *t, components: comps }, *t, span)
            }
        }
    }

    fn call(&mut self, callee: &ast::Path, args: &[ast::Arg], span: Span) -> Option<Typed> {
        let file = self.cur_file();
        // Resolve what is being called before checking arguments, so an unknown callee gives one error.
        enum Callee {
            Functions(Vec<FunctionId>),
            Struct(StructId),
            Type(Type),
            Intrinsic(Intrinsic),
        }
        let name = callee.last().name.clone();
        let target = if callee.segments.len() == 1 {
            if let Some((r, _)) = self.lookup_local(&name) {
                if let LocalRef::Local(l) = r {
                    self.cur.reads[l.index()] += 1;
                }
                self.error(
                    Diagnostic::new(
                        Code::NotAValue,
                        file,
                        callee.span,
                        format!("`{name}` is a local value, not a function"),
                    )
                    .with_label("not callable"),
                );
                return None;
            }
            match self.modules[self.cur.module].scope.get(&name).map(|b| b.def.clone()) {
                Some(Def::Functions(f)) => Callee::Functions(f),
                Some(Def::Unresolved) => return None,
                Some(Def::Struct(s)) => Callee::Struct(s),
                Some(Def::Ambiguous(from)) => {
                    self.error(
                        Diagnostic::new(
                            Code::DuplicateDefinition,
                            file,
                            callee.span,
                            format!("`{name}` is ambiguous: glob imports bring it from {}", from.join(" and ")),
                        )
                        .with_label("ambiguous name")
                        .with_note("import it by name to choose one"),
                    );
                    return None;
                }
                Some(Def::Const(_) | Def::Module(_)) => {
                    self.error(
                        Diagnostic::new(Code::NotAValue, file, callee.span, format!("`{name}` is not a function"))
                            .with_label("not callable"),
                    );
                    return None;
                }
                None => {
                    if let Some(t) = super::builtin_type(&name) {
                        Callee::Type(t)
                    } else if let Some(i) = Intrinsic::from_name(&name) {
                        Callee::Intrinsic(i)
                    } else {
                        self.unknown_name(&name, callee.span);
                        return None;
                    }
                }
            }
        } else {
            let (m, item) = self.qualified(callee)?;
            match self.modules[m].items.get(&item).cloned() {
                Some((Def::Functions(f), _, true)) => {
                    Callee::Functions(f.into_iter().filter(|f| self.sigs[f.index()].is_pub).collect())
                }
                Some((Def::Struct(s), _, true)) => Callee::Struct(s),
                Some((_, _, false)) => {
                    let mname = self.modules[m].name.clone();
                    self.error(
                        Diagnostic::new(
                            Code::PrivateItem,
                            file,
                            callee.span,
                            format!("`{item}` is private to module `{mname}`"),
                        )
                        .with_label("not public"),
                    );
                    return None;
                }
                Some(_) => {
                    self.error(
                        Diagnostic::new(Code::NotAValue, file, callee.span, format!("`{item}` is not a function"))
                            .with_label("not callable"),
                    );
                    return None;
                }
                None => {
                    let mname = self.modules[m].name.clone();
                    let names: Vec<String> = self.modules[m].items.keys().cloned().collect();
                    let mut d = Diagnostic::new(
                        Code::UnknownName,
                        file,
                        callee.span,
                        format!("module `{mname}` has no item `{item}`"),
                    )
                    .with_label("not found");
                    if let Some(s) = suggest(&item, names.iter().map(String::as_str)) {
                        d = d.with_note(format!("did you mean `{s}`?"));
                    }
                    self.error(d);
                    return None;
                }
            }
        };
        if self.cur.is_const && matches!(target, Callee::Functions(_) | Callee::Intrinsic(_)) {
            self.error(
                Diagnostic::new(Code::NotConstant, file, span, "calls are not allowed in a constant expression")
                    .with_label("called at compile time")
                    .with_note(
                        "constants may use literals, other constants, operators, constructors, swizzles and indexing",
                    ),
            );
            return None;
        }
        // Positional arguments come first.
        let mut seen_named: Option<Span> = None;
        for a in args {
            match &a.name {
                Some(n) => {
                    seen_named.get_or_insert(n.span);
                }
                None => {
                    if let Some(first) = seen_named {
                        self.error(
                            Diagnostic::new(
                                Code::BadNamedArgument,
                                file,
                                a.value.span,
                                "positional argument after a named argument",
                            )
                            .with_label("positional")
                            .with_secondary(file, first, "first named argument"),
                        );
                        return None;
                    }
                }
            }
        }
        let mut checked = Vec::new();
        let mut failed = false;
        for a in args {
            match self.expr(&a.value) {
                Some(t) => checked.push((a.name.clone(), t)),
                None => failed = true,
            }
        }
        if failed {
            return None;
        }
        match target {
            Callee::Functions(set) => self.user_call(&name, &set, checked, span),
            Callee::Intrinsic(i) => self.intrinsic_call(i, checked, span),
            Callee::Type(t) => {
                if let Some((Some(n), _)) = checked.iter().find(|(n, _)| n.is_some()) {
                    self.error(
                        Diagnostic::new(
                            Code::BadNamedArgument,
                            file,
                            n.span,
                            "constructors of built-in types take positional arguments only",
                        )
                        .with_label("named argument"),
                    );
                    return None;
                }
                let ty = self.intern(t);
                let args: Vec<Typed> = checked.into_iter().map(|(_, t)| t).collect();
                self.construct(ty, &name, args, span)
            }
            Callee::Struct(s) => self.struct_construct(s, checked, span),
        }
    }

    fn signature_text(&self, f: FunctionId) -> String {
        let sig = &self.sigs[f.index()];
        let params: Vec<String> = sig
            .params
            .iter()
            .zip(&sig.defaults)
            .map(|((n, t), d)| match d {
                Some(d) => format!("{n}: {} = {}", self.type_name(*t), crate::print::const_text(&self.tir, d)),
                None => format!("{n}: {}", self.type_name(*t)),
            })
            .collect();
        format!("{}({}) -> {}", sig.name, params.join(", "), self.type_name(sig.ret))
    }

    /// Matches arguments to one candidate's parameters: the argument for each
    /// parameter (by index), and the cost, or why it does not apply.
    fn match_args(
        &self,
        f: FunctionId,
        args: &[(Option<ast::Ident>, Typed)],
    ) -> Result<(Vec<Option<usize>>, u32), ArgMismatch> {
        let sig = &self.sigs[f.index()];
        let mut slots: Vec<Option<usize>> = vec![None; sig.params.len()];
        for (i, (name, _)) in args.iter().enumerate() {
            let p = match name {
                None => {
                    if i >= slots.len() {
                        return Err(ArgMismatch::Count);
                    }
                    i
                }
                Some(n) => match sig.params.iter().position(|(pn, _)| *pn == n.name) {
                    Some(p) => p,
                    None => return Err(ArgMismatch::UnknownName(i)),
                },
            };
            if slots[p].is_some() {
                return Err(ArgMismatch::Repeated(i));
            }
            slots[p] = Some(i);
        }
        for (p, slot) in slots.iter().enumerate() {
            if slot.is_none() && sig.defaults[p].is_none() && !sig.failed_defaults.get(p).copied().unwrap_or(false) {
                return Err(ArgMismatch::Missing(p));
            }
        }
        let mut cost = 0;
        for (p, slot) in slots.iter().enumerate() {
            if let Some(a) = slot {
                match self.fit_cost(&args[*a].1, sig.params[p].1) {
                    Some(c) => cost += c,
                    None => return Err(ArgMismatch::Type(*a, p)),
                }
            }
        }
        Ok((slots, cost))
    }

    fn user_call(
        &mut self,
        name: &str,
        set: &[FunctionId],
        args: Vec<(Option<ast::Ident>, Typed)>,
        span: Span,
    ) -> Option<Typed> {
        let file = self.cur_file();
        let set: Vec<FunctionId> = set.iter().copied().filter(|f| !self.sigs[f.index()].name.is_empty()).collect();
        if set.is_empty() {
            return None;
        }
        let mut viable: Vec<(FunctionId, Vec<Option<usize>>, u32)> = Vec::new();
        let mut mismatches = Vec::new();
        for &f in &set {
            match self.match_args(f, &args) {
                Ok((slots, cost)) => viable.push((f, slots, cost)),
                Err(m) => mismatches.push((f, m)),
            }
        }
        let best_cost = viable.iter().map(|v| v.2).min();
        let best: Vec<&(FunctionId, Vec<Option<usize>>, u32)> =
            viable.iter().filter(|v| Some(v.2) == best_cost).collect();
        let arg_types: Vec<String> = args.iter().map(|(_, t)| self.type_name(t.ty)).collect();
        if best.len() > 1 {
            let mut d = Diagnostic::new(Code::AmbiguousCall, file, span, format!("call to `{name}` is ambiguous"))
                .with_label(format!("arguments are ({})", arg_types.join(", ")));
            for v in &best {
                d = d.with_note(format!("candidate: {}", self.signature_text(v.0)));
            }
            if args.iter().any(|(_, t)| t.abs.is_some()) {
                d = d.with_note("give a literal a decimal point or a `u` suffix to choose");
            }
            self.error(d);
            return None;
        }
        let Some((f, slots, _)) = best.first().map(|v| (*v).clone()) else {
            // When every overload rejects the same named argument, say so rather than listing overloads.
            let same_name_problem = match mismatches.first() {
                Some((_, ArgMismatch::UnknownName(a))) => {
                    mismatches.iter().all(|(_, m)| matches!(m, ArgMismatch::UnknownName(b) if b == a))
                }
                Some((_, ArgMismatch::Repeated(a))) => {
                    mismatches.iter().all(|(_, m)| matches!(m, ArgMismatch::Repeated(b) if b == a))
                }
                _ => false,
            };
            if set.len() == 1 || same_name_problem {
                let (f, m) = &mismatches[0];
                let sig = self.sigs[f.index()].clone();
                let text = self.signature_text(*f);
                let d = match m {
                    ArgMismatch::Count => Diagnostic::new(
                        Code::WrongArgumentCount,
                        file,
                        span,
                        format!(
                            "`{name}` takes at most {}, {} given",
                            plural(sig.params.len(), "argument"),
                            args.len()
                        ),
                    )
                    .with_label("too many arguments"),
                    ArgMismatch::Missing(p) => Diagnostic::new(
                        Code::WrongArgumentCount,
                        file,
                        span,
                        format!("missing argument `{}` in call to `{name}`", sig.params[*p].0),
                    )
                    .with_label("argument missing"),
                    ArgMismatch::UnknownName(a) => {
                        let n = args[*a].0.clone().map(|n| (n.name, n.span)).unwrap_or_default();
                        let mut d = Diagnostic::new(
                            Code::BadNamedArgument,
                            file,
                            n.1,
                            format!("`{name}` has no parameter `{}`", n.0),
                        )
                        .with_label("unknown parameter");
                        if let Some(s) = suggest(&n.0, sig.params.iter().map(|p| p.0.as_str())) {
                            d = d.with_note(format!("did you mean `{s}`?"));
                        }
                        d
                    }
                    ArgMismatch::Repeated(a) => {
                        let sp = args[*a].0.as_ref().map_or(args[*a].1.span, |n| n.span);
                        Diagnostic::new(Code::BadNamedArgument, file, sp, "parameter is given more than once")
                            .with_label("given again here")
                    }
                    ArgMismatch::Type(a, p) => {
                        let (want, found) = (self.type_name(sig.params[*p].1), self.type_name(args[*a].1.ty));
                        Diagnostic::new(
                            Code::TypeMismatch,
                            file,
                            args[*a].1.span,
                            format!("expected `{want}`, found `{found}`"),
                        )
                        .with_label(format!("argument `{}` is `{found}`", sig.params[*p].0))
                        .with_secondary(sig.file, sig.name_span, "function defined here")
                    }
                };
                self.error(d.with_note(format!("signature: {text}")));
            } else {
                let mut d = Diagnostic::new(
                    Code::NoMatchingOverload,
                    file,
                    span,
                    format!("no overload of `{name}` takes ({})", arg_types.join(", ")),
                )
                .with_label("no matching overload");
                for f in &set {
                    d = d.with_note(format!("candidate: {}", self.signature_text(*f)));
                }
                self.error(d);
            }
            return None;
        };
        let sig = self.sigs[f.index()].clone();
        let mut final_args = Vec::new();
        for (p, slot) in slots.iter().enumerate() {
            let id = match slot {
                Some(a) => self.coerce(args[*a].1, sig.params[p].1, "")?,
                None => {
                    let d = sig.defaults[p].clone()?;
                    self.const_to_expr(&d, sig.params[p].1, span)
                }
            };
            final_args.push(id);
        }
        let id = self.push_expr(Expr::Call { function: f, args: final_args, inputs: Vec::new() }, sig.ret, span);
        Some(Typed { id, ty: sig.ret, abs: None, span })
    }

    fn intrinsic_call(&mut self, fun: Intrinsic, args: Vec<(Option<ast::Ident>, Typed)>, span: Span) -> Option<Typed> {
        let file = self.cur_file();
        let def = fun.def();
        if let Some((Some(n), _)) = args.iter().find(|(n, _)| n.is_some()) {
            self.error(
                Diagnostic::new(
                    Code::BadNamedArgument,
                    file,
                    n.span,
                    format!("built-in function `{}` takes positional arguments only", def.name),
                )
                .with_label("named argument"),
            );
            return None;
        }
        let args: Vec<Typed> = args.into_iter().map(|(_, t)| t).collect();
        for ov in def.overloads {
            if ov.params.len() != args.len() {
                continue;
            }
            // Bind T from the first non-abstract argument in a T position, else from an abstract one.
            let mut t_bound: Option<Type> = None;
            for (p, a) in ov.params.iter().zip(&args) {
                if *p == Pat::T && a.abs.is_none() {
                    t_bound = Some(self.tir.ty(a.ty));
                    break;
                }
            }
            if t_bound.is_none() {
                let int_ok = ov.class.contains(Type::Scalar(Scalar::Int));
                for (p, a) in ov.params.iter().zip(&args) {
                    if *p == Pat::T {
                        t_bound = Some(match a.abs {
                            Some(Abstract::Int(_)) if int_ok => Type::Scalar(Scalar::Int),
                            _ => Type::Scalar(Scalar::Float),
                        });
                        break;
                    }
                }
            }
            let Some(t) = t_bound else { continue };
            if !ov.class.contains(t) {
                continue;
            }
            let expected: Vec<TypeId> =
                ov.params.iter().map(|p| intrinsics::instantiate(*p, t)).map(|ty| self.intern(ty)).collect();
            if !args.iter().zip(&expected).all(|(a, e)| self.fit_cost(a, *e).is_some()) {
                continue;
            }
            let mut ids = Vec::new();
            for ((a, e), p) in args.iter().zip(&expected).zip(ov.params) {
                let id = self.coerce(*a, *e, "")?;
                // A scalar that applies to every component is widened here, once for
                // every backend: in the typed IR each argument has the type `instantiate_arg` gives.
                ids.push(match (p, t) {
                    (Pat::Each, Type::Vector { size, .. }) => {
                        let arg = Typed { id, ty: *e, abs: None, span: a.span };
                        self.splat(arg, size)
                    }
                    _ => id,
                });
            }
            let ret = self.intern(intrinsics::instantiate(ov.ret, t));
            let id = self.push_expr(Expr::Intrinsic { fun, args: ids }, ret, span);
            return Some(Typed { id, ty: ret, abs: None, span });
        }
        let mut arities: Vec<usize> = def.overloads.iter().map(|o| o.params.len()).collect();
        arities.dedup();
        let arg_types: Vec<String> = args.iter().map(|t| self.type_name(t.ty)).collect();
        let mut d = if !arities.contains(&args.len()) {
            Diagnostic::new(
                Code::WrongArgumentCount,
                file,
                span,
                format!(
                    "`{}` takes {} arguments, {} given",
                    def.name,
                    arities.iter().map(ToString::to_string).collect::<Vec<_>>().join(" or "),
                    args.len()
                ),
            )
            .with_label("wrong number of arguments")
        } else {
            Diagnostic::new(
                Code::NoMatchingOverload,
                file,
                span,
                format!("no overload of `{}` takes ({})", def.name, arg_types.join(", ")),
            )
            .with_label("no matching overload")
        };
        if fun == Intrinsic::Atan && args.len() == 2 {
            d = d.with_note("the angle of the point (x, y) is `atan2(y, x)`");
        }
        for ov in def.overloads {
            let params: Vec<&str> = ov.params.iter().map(|p| pat_name(*p)).collect();
            d = d.with_note(format!(
                "overload: {}({}) -> {} where T is {}",
                def.name,
                params.join(", "),
                pat_name(ov.ret),
                ov.class.describe()
            ));
        }
        self.error(d);
        None
    }

    fn constructor_error(&mut self, ty: TypeId, span: Span, args: &[Typed], note: &str) -> Option<Typed> {
        let tn = self.written_name.take().unwrap_or_else(|| self.type_name(ty));
        let arg_types: Vec<String> = args.iter().map(|t| self.type_name(t.ty)).collect();
        self.error(
            Diagnostic::new(
                Code::InvalidConstructor,
                self.cur_file(),
                span,
                format!("cannot construct `{tn}` from ({})", arg_types.join(", ")),
            )
            .with_label("invalid constructor arguments")
            .with_note(note.to_string()),
        );
        None
    }

    fn construct(&mut self, ty: TypeId, written: &str, args: Vec<Typed>, span: Span) -> Option<Typed> {
        let t = self.tir.ty(ty);
        self.written_name = Some(written.to_string());
        let result = self.construct_inner(ty, t, written, args, span);
        self.written_name = None;
        result
    }

    fn construct_inner(&mut self, ty: TypeId, t: Type, written: &str, args: Vec<Typed>, span: Span) -> Option<Typed> {
        let done = |c: &mut Checker, e: Expr| {
            let id = c.push_expr(e, ty, span);
            Some(Typed { id, ty, abs: None, span })
        };
        if args.is_empty() {
            if matches!(t, Type::Texture(_)) {
                return self.constructor_error(ty, span, &args, "textures are bound at run time, not constructed");
            }
            return done(self, Expr::ZeroValue(ty));
        }
        match t {
            Type::Scalar(s) => {
                if args.len() != 1 {
                    return self.constructor_error(ty, span, &args, &format!("`{written}(x)` converts one scalar"));
                }
                let a = args[0];
                if let Some(id) = a.abs.and_then(|ab| self.abstract_fit(ab, ty)).map(|_| self.coerce(a, ty, "")) {
                    return id.map(|id| Typed { id, ty, abs: None, span });
                }
                let a = self.concretize(a);
                match self.tir.ty(a.ty) {
                    Type::Scalar(from) if from == s => Some(Typed { span, ..a }),
                    Type::Scalar(_) => done(self, Expr::Convert { value: a.id, to: s }),
                    _ => self.constructor_error(ty, span, &args, &format!("`{written}(x)` converts one scalar")),
                }
            }
            Type::Vector { size, scalar } => {
                let scalar_ty = self.intern(Type::Scalar(scalar));
                if args.len() == 1 {
                    let a = args[0];
                    if a.abs.is_some() {
                        let id = self.coerce(a, scalar_ty, "")?;
                        let v = Typed { id, ty: scalar_ty, abs: None, span: a.span };
                        return done(self, Expr::Splat { size, value: v.id });
                    }
                    match self.tir.ty(a.ty) {
                        Type::Scalar(from) => {
                            let value = if from == scalar {
                                a.id
                            } else {
                                self.push_expr(Expr::Convert { value: a.id, to: scalar }, scalar_ty, a.span)
                            };
                            return done(self, Expr::Splat { size, value });
                        }
                        Type::Vector { size: n, scalar: from } if n == size => {
                            if from == scalar {
                                return Some(Typed { span, ..a });
                            }
                            return done(self, Expr::Convert { value: a.id, to: scalar });
                        }
                        _ => {}
                    }
                }
                let mut comps = Vec::new();
                let mut total = 0u32;
                for a in &args {
                    if a.abs.is_some() {
                        comps.push(self.coerce(*a, scalar_ty, "")?);
                        total += 1;
                        continue;
                    }
                    match self.tir.ty(a.ty) {
                        Type::Scalar(s) if s == scalar => total += 1,
                        Type::Vector { size: n, scalar: s } if s == scalar => total += u32::from(n),
                        _ => {
                            return self.constructor_error(
                                ty,
                                span,
                                &args,
                                &format!("components of `{written}` must be `{}` scalars or vectors", scalar.name()),
                            )
                        }
                    }
                    comps.push(a.id);
                }
                if total != u32::from(size) {
                    return self.constructor_error(
                        ty,
                        span,
                        &args,
                        &format!("the components add up to {total}, but `{written}` has {size}"),
                    );
                }
                done(self, Expr::Compose { ty, components: comps })
            }
            Type::Matrix { size } => {
                let col = self.intern(Type::Vector { size, scalar: Scalar::Float });
                let n = usize::from(size);
                if args.len() == 1 && args[0].ty == ty {
                    return Some(Typed { span, ..args[0] });
                }
                if args.len() == n && args.iter().all(|a| a.ty == col && a.abs.is_none()) {
                    let comps = args.iter().map(|a| a.id).collect();
                    return done(self, Expr::Compose { ty, components: comps });
                }
                if args.len() == n * n {
                    let mut scalars = Vec::new();
                    for a in &args {
                        if self.fit_cost(a, self.t.float).is_none() {
                            return self.constructor_error(
                                ty,
                                span,
                                &args,
                                &format!("`{written}` takes {n} `vec{n}` columns or {} floats", n * n),
                            );
                        }
                        scalars.push(self.coerce(*a, self.t.float, "")?);
                    }
                    let mut cols = Vec::new();
                    for c in scalars.chunks(n) {
                        cols.push(self.push_expr(Expr::Compose { ty: col, components: c.to_vec() }, col, span));
                    }
                    return done(self, Expr::Compose { ty, components: cols });
                }
                self.constructor_error(
                    ty,
                    span,
                    &args,
                    &format!("`{written}` takes {n} `vec{n}` columns or {} floats, in column order", n * n),
                )
            }
            _ => self.constructor_error(ty, span, &args, "this type has no constructor"),
        }
    }

    fn struct_construct(&mut self, s: StructId, args: Vec<(Option<ast::Ident>, Typed)>, span: Span) -> Option<Typed> {
        let file = self.cur_file();
        let ty = self.intern(Type::Struct(s));
        let def = self.tir.structs[s].clone();
        let mut slots: Vec<Option<Typed>> = vec![None; def.fields.len()];
        for (i, (name, t)) in args.iter().enumerate() {
            let idx = match name {
                None if i < slots.len() => i,
                None => {
                    self.error(
                        Diagnostic::new(
                            Code::WrongArgumentCount,
                            file,
                            span,
                            format!("struct `{}` has {} fields, {} given", def.name, def.fields.len(), args.len()),
                        )
                        .with_label("too many values"),
                    );
                    return None;
                }
                Some(n) => match def.fields.iter().position(|f| f.name == n.name) {
                    Some(idx) => idx,
                    None => {
                        self.error(
                            Diagnostic::new(
                                Code::BadNamedArgument,
                                file,
                                n.span,
                                format!("struct `{}` has no field `{}`", def.name, n.name),
                            )
                            .with_label("unknown field"),
                        );
                        return None;
                    }
                },
            };
            if slots[idx].is_some() {
                self.error(
                    Diagnostic::new(
                        Code::BadNamedArgument,
                        file,
                        t.span,
                        format!("field `{}` is given more than once", def.fields[idx].name),
                    )
                    .with_label("given again here"),
                );
                return None;
            }
            slots[idx] = Some(*t);
        }
        let mut comps = Vec::new();
        for (f, slot) in def.fields.iter().zip(slots) {
            match slot {
                Some(t) => comps.push(self.coerce(t, f.ty, &format!("field `{}` of `{}`", f.name, def.name))?),
                None => {
                    self.error(
                        Diagnostic::new(
                            Code::WrongArgumentCount,
                            file,
                            span,
                            format!("missing field `{}` in constructor of `{}`", f.name, def.name),
                        )
                        .with_label("field missing"),
                    );
                    return None;
                }
            }
        }
        let id = self.push_expr(Expr::Compose { ty, components: comps }, ty, span);
        Some(Typed { id, ty, abs: None, span })
    }
}

#[derive(Clone, Debug)]
enum ArgMismatch {
    Count,
    Missing(usize),
    UnknownName(usize),
    Repeated(usize),
    /// Argument index, parameter index.
    Type(usize, usize),
}

/// `1 argument`, `2 arguments`.
fn plural(n: usize, word: &str) -> String {
    if n == 1 {
        format!("1 {word}")
    } else {
        format!("{n} {word}s")
    }
}

fn pat_name(p: Pat) -> &'static str {
    match p {
        Pat::T => "T",
        Pat::S | Pat::Each => "scalar of T",
        Pat::B => "bool shaped like T",
        Pat::Bool => "bool",
        Pat::Float => "float",
        Pat::Shape(Scalar::Float) => "float shaped like T",
        Pat::Shape(Scalar::Int) => "int shaped like T",
        Pat::Shape(Scalar::Uint) => "uint shaped like T",
        Pat::Shape(Scalar::Bool) => "bool shaped like T",
        Pat::Of(Type::Scalar(Scalar::Int)) => "int",
        Pat::Of(Type::Vector { size: 2, scalar: Scalar::Int }) => "ivec2",
        Pat::Of(Type::Vector { size: 3, scalar: Scalar::Int }) => "ivec3",
        Pat::Of(Type::Vector { size: 4, scalar: Scalar::Float }) => "vec4",
        Pat::Of(_) => "a fixed type",
    }
}

fn builtin_type_or_intrinsic(name: &str) -> bool {
    super::builtin_type(name).is_some() || Intrinsic::from_name(name).is_some()
}

/// Whether a stdlib source defines `pub fn name(`.
fn defines_pub_fn(src: &str, name: &str) -> bool {
    src.contains(&format!("pub fn {name}("))
}

/// Component indices of a swizzle such as `xyz` or `rgba`.
fn parse_swizzle(name: &str, size: u8) -> Result<Vec<u8>, String> {
    if name.is_empty() || name.len() > 4 {
        return Err("a swizzle has 1 to 4 components".into());
    }
    let sets = ["xyzw", "rgba"];
    for set in sets {
        if name.chars().all(|c| set.contains(c)) {
            let idx: Vec<u8> = name.chars().map(|c| set.find(c).unwrap_or(0) as u8).collect();
            if let Some(&bad) = idx.iter().find(|&&i| i >= size) {
                return Err(format!(
                    "component `{}` is past the end of a {size}-component vector",
                    set.as_bytes()[bad as usize] as char
                ));
            }
            return Ok(idx);
        }
    }
    match name.chars().find(|c| !"xyzwrgba".contains(*c)) {
        Some(c) => Err(format!("`{c}` is not a component; use the letters `xyzw` or `rgba`")),
        None => Err("use the letters `xyzw` or `rgba`, not a mix".into()),
    }
}
