//! Evaluation of constant expressions at compile time.
//!
//! Array sizes, loop bounds without a cap, parameter defaults and ranges, and
//! module `const`s must be constants. A constant expression is checked like
//! any other (into a scratch function of the typed IR) and then evaluated here.
//! It may use literals, other constants, operators, constructors, swizzles,
//! field access and indexing; calls are not constant. Integer arithmetic wraps
//! as at run time, but a constant division by zero is an error.

use crate::ast::{BinaryOp, UnaryOp};
use crate::tir::{ConstValue, Expr, ExprId, Function, Literal, Module, Scalar, Type, TypeId};

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConstError {
    /// The expression reads something only known at run time.
    NotConstant(ExprId),
    DivisionByZero(ExprId),
    /// A float result that is infinite or NaN, which shaders cannot write as a constant.
    NotFinite(ExprId),
}

/// The zero value of a type, or `None` for textures.
pub fn zero_value(module: &Module, ty: TypeId) -> Option<ConstValue> {
    Some(match module.ty(ty) {
        Type::Scalar(s) => scalar_zero(s),
        Type::Vector { size, scalar } => ConstValue::Composite(ty, vec![scalar_zero(scalar); size as usize]),
        Type::Matrix { size } => {
            let col = module_lookup_vector(module, size)?;
            ConstValue::Composite(
                ty,
                vec![ConstValue::Composite(col, vec![ConstValue::Float(0.0); size as usize]); size as usize],
            )
        }
        Type::Array { base, len } => ConstValue::Composite(ty, vec![zero_value(module, base)?; len as usize]),
        Type::Struct(s) => {
            let fields =
                module.structs[s].fields.iter().map(|f| zero_value(module, f.ty)).collect::<Option<Vec<_>>>()?;
            ConstValue::Composite(ty, fields)
        }
        Type::Texture(_) => return None,
    })
}

fn module_lookup_vector(module: &Module, size: u8) -> Option<TypeId> {
    module.types.iter().find(|(_, t)| **t == Type::Vector { size, scalar: Scalar::Float }).map(|(h, _)| h)
}

fn scalar_zero(s: Scalar) -> ConstValue {
    match s {
        Scalar::Bool => ConstValue::Bool(false),
        Scalar::Int => ConstValue::Int(0),
        Scalar::Uint => ConstValue::Uint(0),
        Scalar::Float => ConstValue::Float(0.0),
    }
}

/// Evaluates `e`, an expression of `func`, as a constant.
pub fn eval(module: &Module, func: &Function, e: ExprId) -> Result<ConstValue, ConstError> {
    let not_const = Err(ConstError::NotConstant(e));
    let ty = func.expr_type(e);
    match &func.exprs[e] {
        Expr::Literal(l) => Ok(match *l {
            Literal::Bool(b) => ConstValue::Bool(b),
            Literal::Int(v) => ConstValue::Int(v),
            Literal::Uint(v) => ConstValue::Uint(v),
            Literal::Float(v) => ConstValue::Float(v),
        }),
        Expr::Const(c) => Ok(module.consts[*c].value.clone()),
        Expr::ZeroValue(t) => zero_value(module, *t).ok_or(ConstError::NotConstant(e)),
        Expr::Unary { op, arg } => {
            let v = eval(module, func, *arg)?;
            map1(&v, &|s| unary(*op, s)).ok_or(ConstError::NotConstant(e))
        }
        Expr::Binary { op, left, right } => {
            let l = eval(module, func, *left)?;
            let r = eval(module, func, *right)?;
            let v = binary_const(module, *op, &l, &r, ty).map_err(|err| match err {
                BinErr::DivZero => ConstError::DivisionByZero(e),
                BinErr::Unsupported => ConstError::NotConstant(e),
            })?;
            if is_finite(&v) {
                Ok(v)
            } else {
                Err(ConstError::NotFinite(e))
            }
        }
        Expr::Compose { ty, components } => {
            let mut values = Vec::new();
            for c in components {
                let v = eval(module, func, *c)?;
                // Vectors built from smaller vectors are flattened into components.
                match (module.ty(*ty), &v) {
                    (Type::Vector { .. }, ConstValue::Composite(_, parts)) => values.extend(parts.iter().cloned()),
                    _ => values.push(v),
                }
            }
            Ok(ConstValue::Composite(*ty, values))
        }
        Expr::Splat { size, value } => {
            let v = eval(module, func, *value)?;
            Ok(ConstValue::Composite(ty, vec![v; *size as usize]))
        }
        Expr::Convert { value, to } => {
            let v = eval(module, func, *value)?;
            let to = *to;
            match v {
                ConstValue::Composite(_, parts) => {
                    let parts = parts.iter().map(|p| convert(p, to)).collect::<Option<Vec<_>>>();
                    parts.map(|p| ConstValue::Composite(ty, p)).ok_or(ConstError::NotConstant(e))
                }
                scalar => convert(&scalar, to).ok_or(ConstError::NotConstant(e)),
            }
        }
        Expr::Swizzle { vector, pattern, len } => match eval(module, func, *vector)? {
            ConstValue::Composite(_, parts) => {
                let picked: Option<Vec<ConstValue>> =
                    pattern[..*len as usize].iter().map(|&i| parts.get(i as usize).cloned()).collect();
                let picked = picked.ok_or(ConstError::NotConstant(e))?;
                if *len == 1 {
                    picked.into_iter().next().ok_or(ConstError::NotConstant(e))
                } else {
                    Ok(ConstValue::Composite(ty, picked))
                }
            }
            _ => not_const,
        },
        Expr::Field { base, index } => match eval(module, func, *base)? {
            ConstValue::Composite(_, parts) => parts.get(*index as usize).cloned().ok_or(ConstError::NotConstant(e)),
            _ => not_const,
        },
        Expr::Index { base, index } => {
            let b = eval(module, func, *base)?;
            let i = eval(module, func, *index)?;
            let i = match i {
                ConstValue::Int(v) => i64::from(v),
                ConstValue::Uint(v) => i64::from(v),
                _ => return not_const,
            };
            match b {
                ConstValue::Composite(_, parts) if !parts.is_empty() => {
                    // Indices are clamped into range, as at run time.
                    let i = i.clamp(0, parts.len() as i64 - 1) as usize;
                    Ok(parts[i].clone())
                }
                _ => not_const,
            }
        }
        Expr::Local(_) | Expr::Uniform(_) | Expr::Builtin(_) | Expr::Call { .. } | Expr::Intrinsic { .. } => not_const,
    }
}

fn is_finite(v: &ConstValue) -> bool {
    match v {
        ConstValue::Float(f) => f.is_finite(),
        ConstValue::Composite(_, parts) => parts.iter().all(is_finite),
        _ => true,
    }
}

fn convert(v: &ConstValue, to: Scalar) -> Option<ConstValue> {
    let f = match *v {
        ConstValue::Bool(b) => {
            return Some(match to {
                Scalar::Bool => ConstValue::Bool(b),
                Scalar::Int => ConstValue::Int(i32::from(b)),
                Scalar::Uint => ConstValue::Uint(u32::from(b)),
                Scalar::Float => ConstValue::Float(if b { 1.0 } else { 0.0 }),
            })
        }
        ConstValue::Int(i) => {
            return Some(match to {
                Scalar::Bool => ConstValue::Bool(i != 0),
                Scalar::Int => ConstValue::Int(i),
                Scalar::Uint => ConstValue::Uint(i as u32),
                Scalar::Float => ConstValue::Float(i as f32),
            })
        }
        ConstValue::Uint(u) => {
            return Some(match to {
                Scalar::Bool => ConstValue::Bool(u != 0),
                Scalar::Int => ConstValue::Int(u as i32),
                Scalar::Uint => ConstValue::Uint(u),
                Scalar::Float => ConstValue::Float(u as f32),
            })
        }
        ConstValue::Float(f) => f,
        ConstValue::Composite(..) => return None,
    };
    Some(match to {
        Scalar::Bool => ConstValue::Bool(f != 0.0),
        // Float to integer conversion saturates at f32-representable limits, as WGSL defines it.
        Scalar::Int => ConstValue::Int(float_to_int(f)),
        Scalar::Uint => ConstValue::Uint(float_to_uint(f)),
        Scalar::Float => ConstValue::Float(f),
    })
}

fn map1(v: &ConstValue, f: &dyn Fn(&ConstValue) -> Option<ConstValue>) -> Option<ConstValue> {
    match v {
        ConstValue::Composite(t, parts) => {
            Some(ConstValue::Composite(*t, parts.iter().map(|p| map1(p, f)).collect::<Option<Vec<_>>>()?))
        }
        s => f(s),
    }
}

fn unary(op: UnaryOp, v: &ConstValue) -> Option<ConstValue> {
    Some(match (op, v) {
        (UnaryOp::Neg, &ConstValue::Int(i)) => ConstValue::Int(i.wrapping_neg()),
        (UnaryOp::Neg, &ConstValue::Float(f)) => ConstValue::Float(-f),
        (UnaryOp::Not, &ConstValue::Bool(b)) => ConstValue::Bool(!b),
        (UnaryOp::BitNot, &ConstValue::Int(i)) => ConstValue::Int(!i),
        (UnaryOp::BitNot, &ConstValue::Uint(u)) => ConstValue::Uint(!u),
        _ => return None,
    })
}

enum BinErr {
    DivZero,
    Unsupported,
}

fn binary_const(
    module: &Module,
    op: BinaryOp,
    l: &ConstValue,
    r: &ConstValue,
    ty: TypeId,
) -> Result<ConstValue, BinErr> {
    use ConstValue as C;
    match (l, r) {
        (C::Composite(_, a), C::Composite(_, b)) => {
            if matches!(module.ty(ty), Type::Matrix { .. } | Type::Vector { .. } | Type::Scalar(_))
                && a.len() == b.len()
            {
                // Only component-wise operations are folded; matrix products are not constant.
                if let (Type::Matrix { .. }, BinaryOp::Mul) = (module.ty(ty), op) {
                    return Err(BinErr::Unsupported);
                }
                let parts = a.iter().zip(b).map(|(x, y)| scalar_binary(op, x, y)).collect::<Result<Vec<_>, _>>()?;
                // Comparisons of vectors give bool vectors: the result type is `ty`.
                Ok(C::Composite(ty, parts))
            } else {
                Err(BinErr::Unsupported)
            }
        }
        (C::Composite(..), _) | (_, C::Composite(..)) => Err(BinErr::Unsupported),
        _ => scalar_binary(op, l, r),
    }
}

fn scalar_binary(op: BinaryOp, l: &ConstValue, r: &ConstValue) -> Result<ConstValue, BinErr> {
    use BinaryOp as B;
    use ConstValue as C;
    let cmp = |o: std::cmp::Ordering| -> bool {
        match op {
            B::Eq => o.is_eq(),
            B::Ne => o.is_ne(),
            B::Lt => o.is_lt(),
            B::Le => o.is_le(),
            B::Gt => o.is_gt(),
            _ => o.is_ge(),
        }
    };
    let is_cmp = matches!(op, B::Eq | B::Ne | B::Lt | B::Le | B::Gt | B::Ge);
    Ok(match (l, r) {
        (&C::Int(a), &C::Int(b)) => {
            if is_cmp {
                return Ok(C::Bool(cmp(a.cmp(&b))));
            }
            C::Int(match op {
                B::Add => a.wrapping_add(b),
                B::Sub => a.wrapping_sub(b),
                B::Mul => a.wrapping_mul(b),
                B::Div | B::Rem if b == 0 => return Err(BinErr::DivZero),
                B::Div => a.wrapping_div(b),
                B::Rem => a.wrapping_rem(b),
                B::BitAnd => a & b,
                B::BitOr => a | b,
                B::BitXor => a ^ b,
                B::Shl => a.wrapping_shl(b as u32),
                B::Shr => a.wrapping_shr(b as u32),
                _ => return Err(BinErr::Unsupported),
            })
        }
        (&C::Uint(a), &C::Int(b)) => match op {
            B::Shl => C::Uint(a.wrapping_shl(b as u32)),
            B::Shr => C::Uint(a.wrapping_shr(b as u32)),
            _ => return Err(BinErr::Unsupported),
        },
        (&C::Uint(a), &C::Uint(b)) => {
            if is_cmp {
                return Ok(C::Bool(cmp(a.cmp(&b))));
            }
            C::Uint(match op {
                B::Add => a.wrapping_add(b),
                B::Sub => a.wrapping_sub(b),
                B::Mul => a.wrapping_mul(b),
                B::Div | B::Rem if b == 0 => return Err(BinErr::DivZero),
                B::Div => a / b,
                B::Rem => a % b,
                B::BitAnd => a & b,
                B::BitOr => a | b,
                B::BitXor => a ^ b,
                B::Shl => a.wrapping_shl(b),
                B::Shr => a.wrapping_shr(b),
                _ => return Err(BinErr::Unsupported),
            })
        }
        (&C::Int(a), &C::Uint(b)) => match op {
            B::Shl => C::Int(a.wrapping_shl(b)),
            B::Shr => C::Int(a.wrapping_shr(b)),
            _ => return Err(BinErr::Unsupported),
        },
        (&C::Float(a), &C::Float(b)) => {
            if is_cmp {
                return Ok(C::Bool(match a.partial_cmp(&b) {
                    Some(o) => cmp(o),
                    None => op == B::Ne,
                }));
            }
            C::Float(match op {
                B::Add => a + b,
                B::Sub => a - b,
                B::Mul => a * b,
                B::Div => a / b,
                B::Rem => float_rem(a, b),
                _ => return Err(BinErr::Unsupported),
            })
        }
        (&C::Bool(a), &C::Bool(b)) => C::Bool(match op {
            B::And | B::BitAnd => a && b,
            B::Or | B::BitOr => a || b,
            B::Eq => a == b,
            B::Ne => a != b,
            _ => return Err(BinErr::Unsupported),
        }),
        _ => return Err(BinErr::Unsupported),
    })
}

/// The float remainder `x % y` as Patina and WGSL define it: `x - y * trunc(x / y)`,
/// each operation rounded to f32. It is not the exact remainder (`fmod`): near a
/// multiple of `y` the quotient rounds, so `5.6 % 0.2` is 0, not 0.19999982. The
/// interpreter, the constant evaluator and the GPU lowering all use this formula.
#[inline]
pub fn float_rem(x: f32, y: f32) -> f32 {
    x - y * (x / y).trunc()
}

/// The largest f32 below 2^31: the top of WGSL's float-to-`int` conversion.
const I32_TOP: f32 = 2_147_483_520.0;
/// The largest f32 below 2^32: the top of WGSL's float-to-`uint` conversion.
const U32_TOP: f32 = 4_294_967_040.0;

/// `int(x)` by WGSL's conversion rule: the value closest to `trunc(x)` that is
/// both an `i32` and exactly representable in f32, so it saturates at
/// -2147483648 and 2147483520 (not 2147483647). NaN's result is indeterminate
/// in WGSL; Patina gives 0 and the bounded interpreter marks the pixel.
#[inline]
pub fn float_to_int(x: f32) -> i32 {
    x.clamp(-2_147_483_648.0, I32_TOP) as i32
}

/// `uint(x)` by WGSL's conversion rule: saturates at 0 and 4294967040, the
/// largest f32 below 2^32. NaN gives 0 (indeterminate in WGSL).
#[inline]
pub fn float_to_uint(x: f32) -> u32 {
    x.clamp(0.0, U32_TOP) as u32
}
