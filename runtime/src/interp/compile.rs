//! Compiling typed-IR functions into register programs.
//!
//! Each statement becomes a [`Code`] carrying the [`Inst`]ructions that compute
//! the expressions it reads, in dependency order, each into a register (a word
//! offset in the call's frame). Registers are reused after their last use;
//! expressions invariant over a call are hoisted into a prologue; common
//! operations are decoded into [`Fast`] forms that need no type lookups.

use super::semantics::{clamp_index, index_info, scalar_of};
use super::{const_words, words, Program};
use patina_compiler::intrinsics::Intrinsic;
use patina_compiler::tir::{
    self, Access, BinaryOp, Expr, ExprId, Literal, LocalId, Module, Scalar, Stmt, Type, TypeId, UnaryOp,
};
use std::collections::HashMap;

/// A statement with the instructions it runs first and the registers (word
/// offset and size) it then reads.
#[derive(Debug)]
pub(super) enum Code {
    Init { local: LocalId, value: (u32, u32), code: Vec<Inst> },
    Store { place: tir::Place, value: (u32, u32), indices: Vec<(u32, u32)>, code: Vec<Inst> },
    If { cond: (u32, u32), code: Vec<Inst>, accept: Vec<Code>, reject: Vec<Code> },
    For { index: LocalId, start: (u32, u32), end: (u32, u32), cap: Option<u32>, code: Vec<Inst>, body: Vec<Code> },
    Break,
    Continue,
    Return { value: (u32, u32), code: Vec<Inst> },
}

/// One instruction: computes expression `expr` into the register at word
/// offset `dst`, `words` words long, from its operands' registers.
#[derive(Debug, Clone, Copy)]
pub(super) struct Inst {
    pub(super) fast: Fast,
    pub(super) expr: ExprId,
    pub(super) dst: u32,
    pub(super) words: u32,
    /// This instruction's operand registers in [`Compiled::operands`], in the order of `Expr::operands`.
    pub(super) ops: (u32, u32),
    /// How many instructions from this one on have fast forms (0 for a general one),
    /// so a run of them goes to the vector loop without scanning.
    pub(super) fast_run: u32,
}

/// Fills in `fast_run` over a finished instruction list.
fn mark_fast_runs(code: &mut [Inst]) {
    let mut run = 0;
    for inst in code.iter_mut().rev() {
        run = if matches!(inst.fast, Fast::General) { 0 } else { run + 1 };
        inst.fast_run = run;
    }
}

/// One function compiled for the interpreter.
///
/// The frame holds the locals, then the registers of invariant expressions
/// (those that depend only on literals, constants, parameters of the entry
/// point and built-in inputs, computed once per call by `prologue`), then the
/// temporary registers, then the return value. Temporaries are allocated per
/// statement with reuse after an operand's last use, so the working set of a
/// long straight-line computation stays small enough for the L1 cache.
#[derive(Debug)]
pub(super) struct Compiled {
    /// Word offset and size of each local.
    pub(super) local_slot: Vec<(u32, u32)>,
    /// Operand registers (word offset and size) of all instructions.
    pub(super) operands: Vec<(u32, u32)>,
    pub(super) prologue: Vec<Inst>,
    pub(super) total_words: usize,
    pub(super) body: Vec<Code>,
    /// Per expression: what the bounded mode does for it.
    pub(super) plans: Vec<BoundPlan>,
}

/// What the bounded mode does for an expression's result, decided once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum BoundPlan {
    /// A literal, constant or zero value: exact, and a compile-time constant.
    Constant,
    /// A parameter: exact (the host's value on both sides), and not a constant.
    Uniform,
    /// A value that holds no float, computed by an operation that cannot leave
    /// the bounded state (integer and boolean arithmetic, an integer array's
    /// element): exact, constant where all its operands are.
    Exact,
    /// An operation with lane loops for some of its fast forms
    /// ([`super::bound_lanes`]); `finite`: its result is a float value, which
    /// leaves the bounded state where it is not finite.
    Lanes { finite: bool },
    /// A swizzle, splat or composition of floats: bounds and constness move with the words.
    Move,
    /// Everything else: the rules of the bounded mode.
    General,
}

/// Whether a value of type `ty` holds a float anywhere.
fn holds_float(module: &Module, ty: tir::TypeId) -> bool {
    match module.ty(ty) {
        Type::Scalar(s) | Type::Vector { scalar: s, .. } => s == tir::Scalar::Float,
        Type::Matrix { .. } => true,
        Type::Array { base, .. } => holds_float(module, base),
        Type::Struct(st) => module.structs[st].fields.iter().any(|fd| holds_float(module, fd.ty)),
        Type::Texture(_) => false,
    }
}

/// The bounded mode's plan for each expression of `f`.
fn bound_plans(module: &Module, f: &tir::Function) -> Vec<BoundPlan> {
    f.exprs
        .iter()
        .map(|(e, x)| {
            let float_in = |o: &ExprId| holds_float(module, f.expr_type(*o));
            match x {
                Expr::Literal(_) | Expr::Const(_) | Expr::ZeroValue(_) => BoundPlan::Constant,
                Expr::Uniform(_) => BoundPlan::Uniform,
                Expr::Swizzle { .. } | Expr::Splat { .. } | Expr::Compose { .. }
                    if holds_float(module, f.expr_type(e)) =>
                {
                    BoundPlan::Move
                }
                Expr::Binary { .. } | Expr::Unary { .. } | Expr::Intrinsic { .. } | Expr::Convert { .. }
                    if holds_float(module, f.expr_type(e)) || x.operands().iter().any(float_in) =>
                {
                    let finite = matches!(
                        module.ty(f.expr_type(e)),
                        Type::Scalar(Scalar::Float) | Type::Vector { scalar: Scalar::Float, .. } | Type::Matrix { .. }
                    );
                    BoundPlan::Lanes { finite }
                }
                _ if holds_float(module, f.expr_type(e)) => BoundPlan::General,
                // A comparison of floats, a conversion or bitcast from one may jump.
                Expr::Binary { left, .. } if !float_in(left) => BoundPlan::Exact,
                Expr::Unary { arg: expr, .. } | Expr::Convert { value: expr, .. } if !float_in(expr) => {
                    BoundPlan::Exact
                }
                Expr::Intrinsic { args, .. } if !args.iter().any(float_in) => BoundPlan::Exact,
                Expr::Index { .. } | Expr::Splat { .. } => BoundPlan::Exact,
                _ => BoundPlan::General,
            }
        })
        .collect()
}

/// An operation decoded once, so evaluating it needs no type lookups. Fields are
/// the word offsets of operand registers.
#[derive(Debug, Clone, Copy)]
pub(super) enum Fast {
    /// Evaluated by the general path.
    General,
    /// Component-wise float arithmetic and comparisons of two registers of one shape.
    FAdd(u32, u32),
    FSub(u32, u32),
    FMul(u32, u32),
    FDiv(u32, u32),
    FLt(u32, u32),
    FLe(u32, u32),
    FGt(u32, u32),
    FGe(u32, u32),
    /// Wrapping integer arithmetic and bitwise logic on `int`/`uint` (or `bool`) registers of one shape.
    IAdd(u32, u32),
    ISub(u32, u32),
    IMul(u32, u32),
    And(u32, u32),
    Or(u32, u32),
    Xor(u32, u32),
    Shl(u32, u32),
    /// Integer division and remainder, with the language's answers for a zero
    /// divisor and `i32::MIN / -1` (see [`int_div`](super::semantics::int_div)).
    SDiv(u32, u32),
    SRem(u32, u32),
    UDiv(u32, u32),
    URem(u32, u32),
    /// Logical shift right (`uint`).
    Shr(u32, u32),
    /// Arithmetic shift right (`int`).
    Sar(u32, u32),
    /// Comparisons of words: equality for any scalar but float, order signed (`S`) or unsigned (`U`).
    Eq(u32, u32),
    Ne(u32, u32),
    SLt(u32, u32),
    SLe(u32, u32),
    SGt(u32, u32),
    SGe(u32, u32),
    ULt(u32, u32),
    ULe(u32, u32),
    UGt(u32, u32),
    UGe(u32, u32),
    /// A literal: every lane gets the word.
    Broadcast(u32),
    /// A swizzle of a register: component indices.
    Swizzle(u32, [u8; 4], u8),
    /// A scalar register repeated for each component.
    Splat(u32),
    /// `mix(a, b, t)` with all three of one shape.
    Mix(u32, u32, u32),
    /// `select(f, t, c)` with a condition of the same shape.
    Select(u32, u32, u32),
    /// `select(f, t, c)` of vectors with one `bool` for all components.
    SelectAll(u32, u32, u32),
    /// `floor(x)`.
    Floor(u32),
    /// `fract(x)` and `sqrt(x)` on floats.
    Fract(u32),
    Sqrt(u32),
    /// `min`, `max` and `clamp` of operands of one shape: float (IEEE minNum and
    /// maxNum for `min`/`max`), signed and unsigned integers.
    FMin(u32, u32),
    FMax(u32, u32),
    FClamp(u32, u32, u32),
    SMin(u32, u32),
    SMax(u32, u32),
    UMin(u32, u32),
    UMax(u32, u32),
    /// `dot(a, b)` and `length(a)` of float vectors with this many components.
    Dot(u32, u32, u8),
    Length(u32, u8),
    /// Float negation.
    Neg(u32),
    /// Float `abs(x)`.
    Abs(u32),
    /// Conversions between `float` and `int`/`uint` of one shape.
    IntToFloat(u32),
    UintToFloat(u32),
    FloatToInt(u32),
    FloatToUint(u32),
    /// A register copied unchanged: `int` <-> `uint` conversions keep the bits.
    Copy(u32),
    /// Indexing a table of scalars (a module constant) by a scalar index: the
    /// constant's number, the index register, the table length, whether the index is signed.
    Table(u32, u32, u32, bool),
    /// Gathering components into a vector from scalar registers.
    Compose2(u32, u32),
    Compose3(u32, u32, u32),
    Compose4(u32, u32, u32, u32),
}

/// Decodes expression `e` into a fast form where one applies; `slot` gives its operands' registers.
fn decode(module: &Module, f: &tir::Function, slot: &dyn Fn(ExprId) -> (u32, u32), e: ExprId) -> Fast {
    let is_float =
        |t: TypeId| matches!(module.ty(t), Type::Scalar(Scalar::Float) | Type::Vector { scalar: Scalar::Float, .. });
    let ty = f.expr_type(e);
    match &f.exprs[e] {
        Expr::Binary { .. } => decode_binary(module, f, slot, e),
        Expr::Literal(lit) => Fast::Broadcast(match *lit {
            Literal::Bool(v) => u32::from(v),
            Literal::Int(v) => v as u32,
            Literal::Uint(v) => v,
            Literal::Float(v) => v.to_bits(),
        }),
        Expr::Swizzle { vector, pattern, len } => Fast::Swizzle(slot(*vector).0, *pattern, *len),
        Expr::Splat { value, .. } => Fast::Splat(slot(*value).0),
        Expr::Unary { op: UnaryOp::Neg, arg } if is_float(ty) => Fast::Neg(slot(*arg).0),
        Expr::Intrinsic { fun, args } => {
            let at = |k: usize| slot(args[k]).0;
            let same = args.iter().all(|a| f.expr_type(*a) == ty);
            match fun {
                Intrinsic::Mix if same && args.len() == 3 => Fast::Mix(at(0), at(1), at(2)),
                Intrinsic::Select if args.len() == 3 && slot(args[2]).1 == slot(e).1 => {
                    Fast::Select(at(0), at(1), at(2))
                }
                Intrinsic::Select if args.len() == 3 && slot(args[2]).1 == 1 => Fast::SelectAll(at(0), at(1), at(2)),
                Intrinsic::Floor => Fast::Floor(at(0)),
                Intrinsic::Fract => Fast::Fract(at(0)),
                Intrinsic::Sqrt => Fast::Sqrt(at(0)),
                Intrinsic::Abs if is_float(ty) => Fast::Abs(at(0)),
                Intrinsic::Min | Intrinsic::Max if same && args.len() == 2 => {
                    let min = *fun == Intrinsic::Min;
                    match scalar_of(module, ty) {
                        Scalar::Float if min => Fast::FMin(at(0), at(1)),
                        Scalar::Float => Fast::FMax(at(0), at(1)),
                        Scalar::Int if min => Fast::SMin(at(0), at(1)),
                        Scalar::Int => Fast::SMax(at(0), at(1)),
                        Scalar::Uint if min => Fast::UMin(at(0), at(1)),
                        Scalar::Uint => Fast::UMax(at(0), at(1)),
                        Scalar::Bool => Fast::General,
                    }
                }
                Intrinsic::Clamp if same && args.len() == 3 && is_float(ty) => Fast::FClamp(at(0), at(1), at(2)),
                Intrinsic::Dot | Intrinsic::Length if is_float(f.expr_type(args[0])) => {
                    let n = match module.ty(f.expr_type(args[0])) {
                        Type::Vector { size, .. } => size,
                        _ => 1,
                    };
                    if *fun == Intrinsic::Dot {
                        Fast::Dot(at(0), at(1), n)
                    } else {
                        Fast::Length(at(0), n)
                    }
                }
                _ => Fast::General,
            }
        }
        Expr::Convert { value, to } => {
            let from = module.ty(f.expr_type(*value)).scalar().unwrap_or(Scalar::Float);
            let x = slot(*value).0;
            match (from, *to) {
                (Scalar::Int, Scalar::Float) => Fast::IntToFloat(x),
                (Scalar::Uint, Scalar::Float) => Fast::UintToFloat(x),
                (Scalar::Float, Scalar::Int) => Fast::FloatToInt(x),
                (Scalar::Float, Scalar::Uint) => Fast::FloatToUint(x),
                (Scalar::Int, Scalar::Uint) | (Scalar::Uint, Scalar::Int) => Fast::Copy(x),
                _ => Fast::General,
            }
        }
        Expr::Index { base, index } => {
            let (len, elem) = index_info(module, f.expr_type(*base));
            let known = match f.exprs[*index] {
                Expr::Literal(Literal::Int(k)) => Some(clamp_index(k as u32, true, len)),
                Expr::Literal(Literal::Uint(k)) => Some(clamp_index(k, false, len)),
                _ => None,
            };
            if let (Type::Vector { .. }, Some(k)) = (module.ty(f.expr_type(*base)), known) {
                // A component at a known index (after unrolling): a one-component swizzle,
                // clamped as every index is.
                return Fast::Swizzle(slot(*base).0, [k as u8, 0, 0, 0], 1);
            }
            match &f.exprs[*base] {
                Expr::Const(c) if words(module, elem) == 1 && len > 0 => Fast::Table(
                    c.index() as u32,
                    slot(*index).0,
                    len,
                    scalar_of(module, f.expr_type(*index)) == Scalar::Int,
                ),
                _ => Fast::General,
            }
        }
        Expr::Compose { components, .. } if components.iter().all(|c| slot(*c).1 == 1) => match components[..] {
            [a, b] => Fast::Compose2(slot(a).0, slot(b).0),
            [a, b, c] => Fast::Compose3(slot(a).0, slot(b).0, slot(c).0),
            [a, b, c, d] => Fast::Compose4(slot(a).0, slot(b).0, slot(c).0, slot(d).0),
            _ => Fast::General,
        },
        _ => Fast::General,
    }
}

/// Fast forms of a binary operation, when its operands share one shape.
fn decode_binary(module: &Module, f: &tir::Function, slot: &dyn Fn(ExprId) -> (u32, u32), e: ExprId) -> Fast {
    let Expr::Binary { op, left, right } = &f.exprs[e] else { return Fast::General };
    let (lt, rt) = (f.expr_type(*left), f.expr_type(*right));
    // Shifts may take an `int` amount for a `uint` value and the reverse: words of one shape.
    let shift_shapes = matches!(op, BinaryOp::Shl | BinaryOp::Shr) && words(module, lt) == words(module, rt);
    if (lt != rt && !shift_shapes) || !matches!(module.ty(lt), Type::Scalar(_) | Type::Vector { .. }) {
        return Fast::General;
    }
    let (l, r) = (slot(*left).0, slot(*right).0);
    let Some(s) = module.ty(lt).scalar() else { return Fast::General };
    let (int, signed) = (s != Scalar::Bool, s == Scalar::Int);
    let make: fn(u32, u32) -> Fast = match (s, op) {
        (Scalar::Float, BinaryOp::Add) => Fast::FAdd,
        (Scalar::Float, BinaryOp::Sub) => Fast::FSub,
        (Scalar::Float, BinaryOp::Mul) => Fast::FMul,
        (Scalar::Float, BinaryOp::Div) => Fast::FDiv,
        (Scalar::Float, BinaryOp::Lt) => Fast::FLt,
        (Scalar::Float, BinaryOp::Le) => Fast::FLe,
        (Scalar::Float, BinaryOp::Gt) => Fast::FGt,
        (Scalar::Float, BinaryOp::Ge) => Fast::FGe,
        (Scalar::Float, _) => return Fast::General,
        (_, BinaryOp::Eq) => Fast::Eq,
        (_, BinaryOp::Ne) => Fast::Ne,
        (_, BinaryOp::Lt) if signed => Fast::SLt,
        (_, BinaryOp::Le) if signed => Fast::SLe,
        (_, BinaryOp::Gt) if signed => Fast::SGt,
        (_, BinaryOp::Ge) if signed => Fast::SGe,
        (_, BinaryOp::Lt) => Fast::ULt,
        (_, BinaryOp::Le) => Fast::ULe,
        (_, BinaryOp::Gt) => Fast::UGt,
        (_, BinaryOp::Ge) => Fast::UGe,
        (_, BinaryOp::Add) if int => Fast::IAdd,
        (_, BinaryOp::Sub) if int => Fast::ISub,
        (_, BinaryOp::Mul) if int => Fast::IMul,
        (_, BinaryOp::Div) if signed => Fast::SDiv,
        (_, BinaryOp::Rem) if signed => Fast::SRem,
        (_, BinaryOp::Div) if int => Fast::UDiv,
        (_, BinaryOp::Rem) if int => Fast::URem,
        (_, BinaryOp::Shl) if int => Fast::Shl,
        (_, BinaryOp::Shr) if signed => Fast::Sar,
        (_, BinaryOp::Shr) if int => Fast::Shr,
        // Booleans are the words 0 and 1, so the bitwise forms are the logical ones.
        (_, BinaryOp::BitAnd | BinaryOp::And) => Fast::And,
        (_, BinaryOp::BitOr | BinaryOp::Or) => Fast::Or,
        (_, BinaryOp::BitXor) => Fast::Xor,
        _ => return Fast::General,
    };
    make(l, r)
}

/// The expressions statements use directly: values, conditions, loop bounds, store indices.
fn statement_roots(b: &tir::Block, out: &mut Vec<ExprId>) {
    roots_of(b, true, out);
}

/// [`statement_roots`], leaving out the blocks of `if` statements.
fn unconditional_roots(b: &tir::Block, out: &mut Vec<ExprId>) {
    roots_of(b, false, out);
}

fn roots_of(b: &tir::Block, into_ifs: bool, out: &mut Vec<ExprId>) {
    for s in &b.stmts {
        match &s.kind {
            Stmt::Init { value, .. } | Stmt::Return(value) => out.push(*value),
            Stmt::Store { place, value } => {
                out.push(*value);
                out.extend(store_indices(place));
            }
            Stmt::If { cond, accept, reject } => {
                out.push(*cond);
                if into_ifs {
                    roots_of(accept, into_ifs, out);
                    roots_of(reject, into_ifs, out);
                }
            }
            Stmt::For { start, end, body, .. } => {
                out.extend([*start, *end]);
                roots_of(body, into_ifs, out);
            }
            Stmt::Break | Stmt::Continue => {}
        }
    }
}

fn store_indices(place: &tir::Place) -> impl Iterator<Item = ExprId> + '_ {
    place.path.iter().filter_map(|a| if let Access::Index(i) = a { Some(*i) } else { None })
}

/// Constants that are only ever indexed (`PERM[i]`): their registers are never
/// filled, and indexing reads the constant's words directly, so a table is not
/// copied to every lane at every use.
fn indexed_constants(f: &tir::Function) -> Vec<bool> {
    let mut only_indexed: Vec<bool> = f.exprs.iter().map(|(_, e)| matches!(e, Expr::Const(_))).collect();
    for (_, e) in f.exprs.iter() {
        for op in e.operands() {
            let as_base = matches!(e, Expr::Index { base, index } if *base == op && *index != op);
            if !as_base {
                only_indexed[op.index()] = false;
            }
        }
    }
    // A constant a statement uses directly (a loop bound, a stored value) is needed whole.
    let mut direct = Vec::new();
    statement_roots(&f.body, &mut direct);
    for r in direct {
        only_indexed[r.index()] = false;
    }
    only_indexed
}

/// Whether `e` reads words of another register unchanged (a contiguous
/// swizzle such as `.x` or `.yz`, a struct field, a vector component at a known
/// index): then it needs no instruction, only a register inside its operand's.
/// Returns the operand, the word offset and the number of words.
fn view_of(module: &Module, f: &tir::Function, e: ExprId) -> Option<(ExprId, u32, u32)> {
    match &f.exprs[e] {
        Expr::Swizzle { vector, pattern, len } => {
            let p = &pattern[..*len as usize];
            p.windows(2).all(|w| w[1] == w[0] + 1).then(|| (*vector, u32::from(p[0]), u32::from(*len)))
        }
        Expr::Field { base, index } => {
            let Type::Struct(s) = module.ty(f.expr_type(*base)) else { return None };
            let fields = &module.structs[s].fields;
            let skip: u32 = fields[..*index as usize].iter().map(|fd| words(module, fd.ty)).sum();
            Some((*base, skip, words(module, fields[*index as usize].ty)))
        }
        Expr::Index { base, index } => {
            let Type::Vector { size, .. } = module.ty(f.expr_type(*base)) else { return None };
            let k = match f.exprs[*index] {
                Expr::Literal(Literal::Int(k)) => clamp_index(k as u32, true, u32::from(size)),
                Expr::Literal(Literal::Uint(k)) => clamp_index(k, false, u32::from(size)),
                _ => return None,
            };
            Some((*base, k, 1))
        }
        _ => None,
    }
}

/// The expressions `roots` need, operands before users, each once, not
/// descending into expressions for which `external` holds (they have registers already).
fn schedule(f: &tir::Function, roots: &[ExprId], external: &dyn Fn(ExprId) -> bool) -> Vec<ExprId> {
    let mut out = Vec::new();
    let mut seen = vec![false; f.exprs.len()];
    for &r in roots {
        // Iterative post-order.
        let mut stack = vec![(r, false)];
        while let Some((e, expanded)) = stack.pop() {
            if seen[e.index()] || external(e) {
                continue;
            }
            if expanded {
                seen[e.index()] = true;
                out.push(e);
            } else {
                stack.push((e, true));
                for op in f.exprs[e].operands().into_iter().rev() {
                    if !seen[op.index()] {
                        stack.push((op, false));
                    }
                }
            }
        }
    }
    out
}

/// Compiles the statements of one function: schedules each statement's
/// expressions and allocates their registers.
struct FunctionCompiler<'a> {
    module: &'a Module,
    f: &'a tir::Function,
    /// Registers that outlive statements: locals (read in place), invariant
    /// expressions, and indexed-only constants (which have none: `(u32::MAX, 0)`).
    fixed: Vec<Option<(u32, u32)>>,
    /// Where temporaries start, and the most words any statement needs above it.
    base: u32,
    peak: u32,
    operands: Vec<(u32, u32)>,
    local_slot: Vec<(u32, u32)>,
}

impl FunctionCompiler<'_> {
    fn inst(&mut self, e: ExprId, dst: (u32, u32), slot: &dyn Fn(ExprId) -> (u32, u32)) -> Inst {
        let start = self.operands.len() as u32;
        let ops = self.f.exprs[e].operands();
        self.operands.extend(ops.iter().map(|o| slot(*o)));
        let fast = decode(self.module, self.f, slot, e);
        Inst { fast, expr: e, dst: dst.0, words: dst.1, ops: (start, ops.len() as u32), fast_run: 0 }
    }

    /// The instructions computing `roots`, and the registers holding them.
    fn list(&mut self, roots: &[ExprId]) -> (Vec<Inst>, Vec<(u32, u32)>) {
        self.list_pinned(roots, &HashMap::new())
    }

    /// [`Self::list`], computing the expressions in `pinned` straight into the
    /// registers given there, which are never reused for temporaries.
    fn list_pinned(&mut self, roots: &[ExprId], pinned: &HashMap<ExprId, (u32, u32)>) -> (Vec<Inst>, Vec<(u32, u32)>) {
        let (f, module) = (self.f, self.module);
        let fixed = std::mem::take(&mut self.fixed);
        let order = schedule(f, roots, &|e| fixed[e.index()].is_some());
        // A view keeps the register it reads alive: uses of views count as uses of that register.
        let mut owner: HashMap<ExprId, ExprId> = HashMap::new();
        for &e in &order {
            if let Some((src, _, _)) = view_of(module, f, e) {
                owner.insert(e, owner.get(&src).copied().unwrap_or(src));
            }
        }
        let own = |x: ExprId| owner.get(&x).copied().unwrap_or(x);
        let mut last_use: HashMap<ExprId, usize> = HashMap::new();
        for (i, e) in order.iter().enumerate() {
            for op in f.exprs[*e].operands() {
                last_use.insert(own(op), i);
            }
        }
        for r in roots {
            last_use.insert(own(*r), usize::MAX);
        }
        let mut slots: HashMap<ExprId, (u32, u32)> = HashMap::new();
        let mut free: HashMap<u32, Vec<u32>> = HashMap::new();
        let mut top = self.base;
        let mut code = Vec::with_capacity(order.len());
        for (i, &e) in order.iter().enumerate() {
            let w = words(module, f.expr_type(e));
            if let Some((src, off, n)) = view_of(module, f, e).filter(|_| !pinned.contains_key(&e)) {
                let at = fixed[src.index()].or_else(|| slots.get(&src).copied());
                if let Some((base, _)) = at.filter(|a| a.0 != u32::MAX) {
                    slots.insert(e, (base + off, n));
                    continue;
                }
            }
            let target = pinned.get(&e).filter(|t| t.1 == w);
            let off = target.map(|t| t.0).or_else(|| free.get_mut(&w).and_then(Vec::pop)).unwrap_or_else(|| {
                top += w;
                top - w
            });
            // The result is allocated before the operands it consumes are freed, so it never overlaps them.
            slots.insert(e, (off, w));
            let slot = |x: ExprId| fixed[x.index()].unwrap_or_else(|| slots[&x]);
            let inst = self.inst(e, (off, w), &slot);
            code.push(inst);
            let mut ops: Vec<ExprId> = f.exprs[e].operands().into_iter().map(own).collect();
            ops.sort_unstable_by_key(|x| x.index());
            ops.dedup();
            for op in ops {
                if fixed[op.index()].is_none() && last_use.get(&op) == Some(&i) && !pinned.contains_key(&op) {
                    let (o, ow) = slots[&op];
                    free.entry(ow).or_default().push(o);
                }
            }
        }
        mark_fast_runs(&mut code);
        self.peak = self.peak.max(top - self.base);
        let root_slots = roots.iter().map(|r| fixed[r.index()].unwrap_or_else(|| slots[r])).collect();
        self.fixed = fixed;
        (code, root_slots)
    }

    fn fixed_local(&self, local: LocalId) -> (u32, u32) {
        self.local_slot[local.index()]
    }

    fn block(&mut self, b: &tir::Block) -> Vec<Code> {
        b.stmts
            .iter()
            .map(|s| match &s.kind {
                Stmt::Init { local, value } => {
                    // A local's initializer is computed in the local's own register,
                    // all lanes: a lane inactive here never reads this local in its scope.
                    let slot = self.fixed_local(*local);
                    let (code, r) = self.list_pinned(&[*value], &HashMap::from([(*value, slot)]));
                    Code::Init { local: *local, value: r[0], code }
                }
                Stmt::Store { place, value } => {
                    let mut roots = vec![*value];
                    roots.extend(store_indices(place));
                    let (code, r) = self.list(&roots);
                    Code::Store { place: place.clone(), value: r[0], indices: r[1..].to_vec(), code }
                }
                Stmt::If { cond, accept, reject } => {
                    let (code, r) = self.list(&[*cond]);
                    Code::If { cond: r[0], code, accept: self.block(accept), reject: self.block(reject) }
                }
                Stmt::For { index, start, end, max_iterations, body } => {
                    let (code, r) = self.list(&[*start, *end]);
                    Code::For {
                        index: *index,
                        start: r[0],
                        end: r[1],
                        cap: *max_iterations,
                        code,
                        body: self.block(body),
                    }
                }
                Stmt::Break => Code::Break,
                Stmt::Continue => Code::Continue,
                Stmt::Return(v) => {
                    let (code, r) = self.list(&[*v]);
                    Code::Return { value: r[0], code }
                }
            })
            .collect()
    }
}

/// With `hoist`, invariant expressions go to the prologue; the bounded mode
/// turns it off, so every expression is evaluated (and its lanes marked) only
/// where its statement runs: a prologue runs for lanes that return early too.
fn compile_function(module: &Module, f: &tir::Function, hoist: bool) -> Compiled {
    let n = f.exprs.len();
    let skip = indexed_constants(f);
    // Invariant expressions: operands precede users, so one pass in arena order decides them.
    // A parameter that is never assigned holds one value for the whole call (the
    // prologue runs after the arguments are copied in).
    fn stored(b: &tir::Block, out: &mut Vec<LocalId>) {
        for s in &b.stmts {
            match &s.kind {
                Stmt::Store { place, .. } => out.push(place.local),
                Stmt::If { accept, reject, .. } => {
                    stored(accept, out);
                    stored(reject, out);
                }
                Stmt::For { index, body, .. } => {
                    out.push(*index);
                    stored(body, out);
                }
                _ => {}
            }
        }
    }
    let mut assigned = Vec::new();
    stored(&f.body, &mut assigned);
    let fixed_param = |l: LocalId| f.params.contains(&l) && !assigned.contains(&l);
    let mut invariant = vec![false; n];
    for (e, x) in f.exprs.iter() {
        invariant[e.index()] = match x {
            Expr::Literal(_) | Expr::Const(_) | Expr::Uniform(_) | Expr::Builtin(_) | Expr::ZeroValue(_) => true,
            Expr::Local(l) => fixed_param(*l),
            Expr::Call { .. } => false,
            other => other.operands().iter().all(|o| invariant[o.index()]),
        };
    }
    let mut top = 0u32;
    let local_slot: Vec<(u32, u32)> = f
        .locals
        .iter()
        .map(|(_, l)| {
            let w = words(module, l.ty);
            top += w;
            (top - w, w)
        })
        .collect();
    let mut fixed: Vec<Option<(u32, u32)>> = vec![None; n];
    for (e, x) in f.exprs.iter() {
        if skip[e.index()] {
            fixed[e.index()] = Some((u32::MAX, 0));
        } else if let Expr::Local(l) = x {
            fixed[e.index()] = Some(local_slot[l.index()]);
        }
    }
    // The invariant expressions statements reach, outermost first. Those only
    // inside an `if` stay there: hoisting them would do the work of untaken branches.
    let mut roots = Vec::new();
    if hoist {
        unconditional_roots(&f.body, &mut roots);
    }
    let mut hoisted = Vec::new();
    let mut visited = vec![false; n];
    while let Some(e) = roots.pop() {
        if std::mem::replace(&mut visited[e.index()], true) || fixed[e.index()].is_some() {
            continue;
        }
        if invariant[e.index()] {
            hoisted.push(e);
        } else {
            roots.extend(f.exprs[e].operands());
        }
    }
    hoisted.sort_unstable_by_key(|e| e.index());
    // Only the hoisted roots (the values statements read) keep registers for
    // the whole call; the prologue's intermediate values are temporaries reused
    // like a statement's, which keeps the frame small enough for the L1 cache.
    let mut pinned = HashMap::new();
    for e in &hoisted {
        let w = words(module, f.expr_type(*e));
        pinned.insert(*e, (top, w));
        top += w;
    }
    let mut c =
        FunctionCompiler { module, f, fixed, base: top, peak: 0, operands: Vec::new(), local_slot: local_slot.clone() };
    let (prologue, _) = c.list_pinned(&hoisted, &pinned);
    for (e, at) in &pinned {
        c.fixed[e.index()] = Some(*at);
    }
    let body = c.block(&f.body);
    let plans = bound_plans(module, f);
    Compiled { local_slot, operands: c.operands, prologue, total_words: (c.base + c.peak) as usize, body, plans }
}

impl<'m> Program<'m> {
    /// Compiles every function of a checked module.
    pub fn new(module: &'m Module) -> Program<'m> {
        let kernels: Vec<Option<super::native::Kernel>> = if super::native::native_enabled() {
            module.functions.iter().map(|(_, f)| super::native::kernel_for(module, f)).collect()
        } else {
            Vec::new()
        };
        // The inliner leaves calls to functions with kernels in place.
        let has_kernel = |f: tir::FunctionId| kernels.get(f.index()).is_some_and(Option::is_some);
        let inlined = crate::inline::inline_module(module, &has_kernel);
        let mut p = Program::build(module, inlined.functions, inlined.origins, true);
        for (i, k) in kernels.into_iter().enumerate() {
            p.kernels[i] = k.map(|k| (k, instruction_count(&p.functions[i])));
        }
        p
    }

    /// Compiles every function for the bounded mode: inlined, but without
    /// hoisting, so that each expression is evaluated (and its lanes marked)
    /// only where its statement runs.
    pub fn bounded(module: &'m Module) -> Program<'m> {
        let inlined = crate::inline::inline_module(module, &|_| false);
        Program::build(module, inlined.functions, inlined.origins, false)
    }

    /// Function `i` as this program runs it.
    pub fn function(&self, i: usize) -> &tir::Function {
        &self.ir[i]
    }

    /// The function of the module that expression `e` of function `i` (as
    /// this program runs it) was written in, whose file its span is in.
    pub fn origin(&self, i: usize, e: ExprId) -> tir::FunctionId {
        self.origins.get(i).and_then(|o| o.get(e.index()).copied()).unwrap_or(tir::FunctionId::from_index(i))
    }

    fn build(
        module: &'m Module,
        ir: Vec<tir::Function>,
        origins: Vec<Vec<tir::FunctionId>>,
        hoist: bool,
    ) -> Program<'m> {
        let functions = ir.iter().map(|f| compile_function(module, f, hoist)).collect();
        let consts = module
            .consts
            .iter()
            .map(|(_, c)| {
                let mut ws = Vec::new();
                const_words(&c.value, &mut ws);
                ws
            })
            .collect();
        let kernels = vec![None; ir.len()];
        Program { module, ir, functions, consts, origins, kernels }
    }

    /// The native kernel calls to function `i` run, and the steps they count.
    pub(super) fn kernel(&self, i: usize) -> Option<&(super::native::Kernel, u64)> {
        self.kernels.get(i).and_then(Option::as_ref)
    }
}

/// The instructions a compiled function runs once through (a straight-line
/// function's steps; loops are counted once).
fn instruction_count(c: &Compiled) -> u64 {
    fn codes(cs: &[Code]) -> u64 {
        cs.iter()
            .map(|c| match c {
                Code::Init { code, .. } | Code::Store { code, .. } | Code::Return { code, .. } => code.len() as u64,
                Code::If { code, accept, reject, .. } => code.len() as u64 + codes(accept) + codes(reject),
                Code::For { code, body, .. } => code.len() as u64 + codes(body),
                Code::Break | Code::Continue => 0,
            })
            .sum()
    }
    c.prologue.len() as u64 + codes(&c.body)
}
