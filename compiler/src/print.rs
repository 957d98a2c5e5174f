//! A readable text form of the typed IR, for snapshots and `patina check --emit tir`.
//!
//! Expressions print as nested trees with their types where they are not
//! obvious; locals print as `name#index`.

use crate::tir::{Access, Block, ConstValue, Expr, ExprId, Function, Literal, Module, Stmt};
use std::fmt::Write;

/// Prints the functions of `module` that belong to `modules` (all when empty).
pub fn module_to_string(module: &Module, only_module: Option<&str>) -> String {
    let mut out = String::new();
    for (_, c) in module.consts.iter() {
        if only_module.is_none_or(|m| m == c.module) {
            let _ = writeln!(out, "const {}: {} = {}", c.name, module.type_name(c.ty), const_text(module, &c.value));
        }
    }
    for ep in &module.entry_points {
        let kind = match ep.kind {
            crate::ast::EntryKind::Texture => "texture",
            crate::ast::EntryKind::Volume => "volume",
            crate::ast::EntryKind::Material => "material",
        };
        let params: Vec<String> = ep
            .params
            .iter()
            .map(|p| {
                let mut s = format!("{}: {}", p.name, module.type_name(p.ty));
                if let Some(d) = &p.default {
                    let _ = write!(s, " = {}", const_text(module, d));
                }
                if let Some((lo, hi)) = p.range {
                    let _ = write!(s, " in {}..{}", lo as f32, hi as f32);
                }
                if matches!(module.ty(p.ty), crate::tir::Type::Texture(_)) {
                    let _ = write!(s, " in {}", p.color_space.name());
                }
                s
            })
            .collect();
        let color = if ep.output_is_color { " (color)" } else { "" };
        let _ = writeln!(
            out,
            "{kind} {}({}) -> {}{color} = fn#{}",
            ep.name,
            params.join(", "),
            module.type_name(ep.output),
            ep.function.index()
        );
    }
    for (h, f) in module.functions.iter() {
        if only_module.is_some_and(|m| m != f.module) {
            continue;
        }
        let params: Vec<String> = f
            .params
            .iter()
            .map(|l| format!("{}#{}: {}", f.locals[*l].name, l.index(), module.type_name(f.locals[*l].ty)))
            .collect();
        let _ = writeln!(
            out,
            "fn#{} {}::{}({}) -> {} {{",
            h.index(),
            f.module,
            f.name,
            params.join(", "),
            module.type_name(f.ret)
        );
        block(module, f, &f.body, 1, &mut out);
        out.push_str("}\n");
    }
    out
}

/// A compile-time value as Patina source would write it.
pub fn const_text(module: &Module, v: &ConstValue) -> String {
    match v {
        ConstValue::Bool(b) => b.to_string(),
        ConstValue::Int(i) => i.to_string(),
        ConstValue::Uint(u) => format!("{u}u"),
        ConstValue::Float(f) => format!("{f:?}"),
        ConstValue::Composite(t, parts) => {
            let p: Vec<String> = parts.iter().map(|p| const_text(module, p)).collect();
            format!("{}({})", module.type_name(*t), p.join(", "))
        }
    }
}

fn local(f: &Function, l: crate::tir::LocalId) -> String {
    format!("{}#{}", f.locals[l].name, l.index())
}

fn block(m: &Module, f: &Function, b: &Block, depth: usize, out: &mut String) {
    let pad = "    ".repeat(depth);
    for s in &b.stmts {
        match &s.kind {
            Stmt::Init { local: l, value } => {
                let _ = writeln!(
                    out,
                    "{pad}init {}: {} = {}",
                    local(f, *l),
                    m.type_name(f.locals[*l].ty),
                    expr(m, f, *value)
                );
            }
            Stmt::Store { place, value } => {
                let mut target = local(f, place.local);
                for a in &place.path {
                    match a {
                        Access::Field(i) => {
                            let _ = write!(target, ".{i}");
                        }
                        Access::Index(e) => {
                            let _ = write!(target, "[{}]", expr(m, f, *e));
                        }
                        Access::Swizzle { pattern, len } => {
                            target.push('.');
                            for &c in &pattern[..*len as usize] {
                                target.push(b"xyzw"[c as usize] as char);
                            }
                        }
                    }
                }
                let _ = writeln!(out, "{pad}store {target} = {}", expr(m, f, *value));
            }
            Stmt::If { cond, accept, reject } => {
                let _ = writeln!(out, "{pad}if {} {{", expr(m, f, *cond));
                block(m, f, accept, depth + 1, out);
                if !reject.stmts.is_empty() {
                    let _ = writeln!(out, "{pad}}} else {{");
                    block(m, f, reject, depth + 1, out);
                }
                let _ = writeln!(out, "{pad}}}");
            }
            Stmt::For { index, start, end, max_iterations, body } => {
                let cap = max_iterations.map(|c| format!(" max {c}")).unwrap_or_default();
                let _ = writeln!(
                    out,
                    "{pad}for {} in {}..{}{cap} {{",
                    local(f, *index),
                    expr(m, f, *start),
                    expr(m, f, *end)
                );
                block(m, f, body, depth + 1, out);
                let _ = writeln!(out, "{pad}}}");
            }
            Stmt::Break => {
                let _ = writeln!(out, "{pad}break");
            }
            Stmt::Continue => {
                let _ = writeln!(out, "{pad}continue");
            }
            Stmt::Return(v) => {
                let _ = writeln!(out, "{pad}return {}", expr(m, f, *v));
            }
        }
    }
}

/// One expression as a nested tree.
pub fn expr(m: &Module, f: &Function, e: ExprId) -> String {
    let list = |ids: &[ExprId]| ids.iter().map(|&i| expr(m, f, i)).collect::<Vec<_>>().join(", ");
    match &f.exprs[e] {
        Expr::Literal(l) => match l {
            Literal::Bool(b) => b.to_string(),
            Literal::Int(i) => format!("{i}i"),
            Literal::Uint(u) => format!("{u}u"),
            Literal::Float(x) => format!("{x:?}f"),
        },
        Expr::Const(c) => format!("const {}", m.consts[*c].name),
        Expr::ZeroValue(t) => format!("zero<{}>", m.type_name(*t)),
        Expr::Local(l) => local(f, *l),
        Expr::Uniform(i) => {
            let name = f
                .entry_point
                .and_then(|ep| m.entry_points.get(ep))
                .and_then(|ep| ep.params.get(*i as usize))
                .map_or("?", |p| p.name.as_str());
            format!("uniform {name}")
        }
        Expr::Builtin(b) => b.name().to_string(),
        Expr::Unary { op, arg } => format!("({}{})", op.symbol(), expr(m, f, *arg)),
        Expr::Binary { op, left, right } => format!("({} {} {})", expr(m, f, *left), op.symbol(), expr(m, f, *right)),
        Expr::Call { function, args, inputs } => {
            let callee = &m.functions[*function];
            let with: String =
                inputs.iter().map(|(b, e)| format!(" {} = {}", b.name(), expr(m, f, *e))).collect::<Vec<_>>().join(",");
            let with = if with.is_empty() { String::new() } else { format!(" with{with}") };
            format!("{}::{}#{}({}){with}", callee.module, callee.name, function.index(), list(args))
        }
        Expr::Intrinsic { fun, args } => format!("{}({})", fun.name(), list(args)),
        Expr::Compose { ty, components } => format!("{}({})", m.type_name(*ty), list(components)),
        Expr::Splat { size, value } => format!("splat{size}({})", expr(m, f, *value)),
        Expr::Convert { value, to } => format!("{}({})", to.name(), expr(m, f, *value)),
        Expr::Swizzle { vector, pattern, len } => {
            let comps: String = pattern[..*len as usize].iter().map(|&c| b"xyzw"[c as usize] as char).collect();
            format!("{}.{comps}", expr(m, f, *vector))
        }
        Expr::Field { base, index } => {
            let name = match m.ty(f.expr_type(*base)) {
                crate::tir::Type::Struct(s) => {
                    m.structs[s].fields.get(*index as usize).map_or("?".to_string(), |fd| fd.name.clone())
                }
                _ => index.to_string(),
            };
            format!("{}.{name}", expr(m, f, *base))
        }
        Expr::Index { base, index } => format!("{}[{}]", expr(m, f, *base), expr(m, f, *index)),
    }
}
