//! The CPU interpreter: the reference semantics of Patina.
//!
//! It runs the typed IR directly, independently of the naga lowering, so that
//! comparing its results with the GPU's checks the lowering, naga and the
//! driver at once.
//!
//! **Batches.** Every operation runs over a batch of [`LANES`] pixels at once.
//! Values are flattened into 32-bit words (floats as their bits, booleans as 0
//! or 1; a `vec3` is 3 words, a `mat3` 9, an array or struct the sum of its
//! parts) and stored structure-of-arrays: word `w` of a value holds one entry
//! per lane, contiguously, so each operation is a tight loop the compiler
//! vectorizes. Each function is compiled once into a register program: every
//! statement carries the instructions computing the expressions it needs, in
//! dependency order, each writing one register. Registers are allocated per
//! statement and reused after their last use, so a long computation touches
//! a few kilobytes; locals are read in place; expressions that depend only on
//! literals, constants, parameters and built-in inputs are computed once per
//! call (the prologue). Common operations are decoded into fast forms whose
//! lane loops are compiled twice, portably and for AVX2 (chosen at run time;
//! both give the same bits, as no operation is contracted into a fused
//! multiply-add). The rest go through a general path that looks at types.
//!
//! **Control flow** uses lane masks (a `u64`, one bit per lane): `if` runs both
//! branches under complementary masks, loops run while any lane is still in
//! them, and `break`, `continue` and `return` retire lanes. Only stores and
//! returns look at masks; expressions have no side effects, so they are
//! evaluated for every lane.
//!
//! **Derivatives.** Lanes form 2x2 quads (lanes 4k..4k+3 are the pixels (x, y),
//! (x+1, y), (x, y+1), (x+1, y+1)), and `dx`/`dy` are fine derivatives within a
//! quad, as a GPU computes them for a full-screen pass. In a volume each slice is
//! rendered as a 2D image, so derivatives are taken along the slice's x and y.
//!
//! **Semantics** follow `docs/LANGUAGE.md`: IEEE single-precision floats,
//! wrapping integers, WGSL's integer division rules, shift amounts modulo 32,
//! clamped indices, saturating float-to-integer conversion. Transcendental
//! functions use `libm`, so results are bit-identical on every platform.

// Lane loops index several structure-of-arrays buffers by the same lane.
#![allow(clippy::needless_range_loop)]

use crate::texture::Texture;
use patina_compiler::intrinsics::Intrinsic;
use patina_compiler::tir::{
    self, Access, BinaryOp, BuiltinInput, ConstValue, Expr, ExprId, FunctionId, Literal, LocalId, Module, Scalar, Stmt,
    Type, TypeId, UnaryOp,
};
use std::collections::HashMap;

/// Pixels evaluated together.
pub const LANES: usize = 64;
/// Most expression evaluations one batch may perform before it is stopped.
pub const STEP_BUDGET: u64 = 2_000_000;

/// Why an evaluation stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EvalError {
    /// The program ran longer than its step budget (by default [`STEP_BUDGET`]) for one batch.
    StepBudget(u64),
    /// The module has no entry point of that name.
    NoEntry(String),
}

impl std::fmt::Display for EvalError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EvalError::StepBudget(n) => write!(
                f,
                "evaluation stopped after {n} steps for one batch of {LANES} pixels; the program's loops run too long"
            ),
            EvalError::NoEntry(n) => write!(f, "no entry point `{n}`"),
        }
    }
}

impl std::error::Error for EvalError {}

/// A statement with the instructions it runs first and the registers (word
/// offset and size) it then reads.
#[derive(Debug)]
enum Code {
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
struct Inst {
    fast: Fast,
    expr: ExprId,
    dst: u32,
    words: u32,
    /// This instruction's operand registers in [`Compiled::operands`], in the order of `Expr::operands`.
    ops: (u32, u32),
    /// How many instructions from this one on have fast forms (0 for a general one),
    /// so a run of them goes to the vector loop without scanning.
    fast_run: u32,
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
struct Compiled {
    /// Word offset and size of each local.
    local_slot: Vec<(u32, u32)>,
    /// Operand registers (word offset and size) of all instructions.
    operands: Vec<(u32, u32)>,
    prologue: Vec<Inst>,
    total_words: usize,
    body: Vec<Code>,
}

/// An operation decoded once, so evaluating it needs no type lookups. Fields are
/// the word offsets of operand registers.
#[derive(Debug, Clone, Copy)]
enum Fast {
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
    /// divisor and `i32::MIN / -1` (see [`int_div`]).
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

/// A module ready to evaluate.
#[derive(Debug)]
pub struct Program<'m> {
    module: &'m Module,
    /// The module's functions with straight-line callees inlined (see [`crate::inline`]).
    ir: Vec<tir::Function>,
    functions: Vec<Compiled>,
    /// Flattened words of each module constant.
    consts: Vec<Vec<u32>>,
}

/// Number of 32-bit words a value of `ty` flattens to.
pub fn words(module: &Module, ty: TypeId) -> u32 {
    match module.ty(ty) {
        Type::Scalar(_) => 1,
        Type::Vector { size, .. } => u32::from(size),
        Type::Matrix { size } => u32::from(size) * u32::from(size),
        Type::Array { base, len } => words(module, base) * len,
        Type::Struct(s) => module.structs[s].fields.iter().map(|f| words(module, f.ty)).sum(),
        // A texture value is the index of the entry point parameter it is bound to.
        Type::Texture(_) => 1,
    }
}

/// Flattens a constant into words.
pub fn const_words(v: &ConstValue, out: &mut Vec<u32>) {
    match v {
        ConstValue::Bool(b) => out.push(u32::from(*b)),
        ConstValue::Int(i) => out.push(*i as u32),
        ConstValue::Uint(u) => out.push(*u),
        ConstValue::Float(f) => out.push(f.to_bits()),
        ConstValue::Composite(_, parts) => parts.iter().for_each(|p| const_words(p, out)),
    }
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

fn compile_function(module: &Module, f: &tir::Function) -> Compiled {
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
    unconditional_roots(&f.body, &mut roots);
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
    Compiled { local_slot, operands: c.operands, prologue, total_words: (c.base + c.peak) as usize, body }
}

impl<'m> Program<'m> {
    /// Compiles every function of a checked module.
    pub fn new(module: &'m Module) -> Program<'m> {
        let ir = crate::inline::inline_module(module);
        let functions = ir.iter().map(|f| compile_function(module, f)).collect();
        let consts = module
            .consts
            .iter()
            .map(|(_, c)| {
                let mut ws = Vec::new();
                const_words(&c.value, &mut ws);
                ws
            })
            .collect();
        Program { module, ir, functions, consts }
    }

    pub fn module(&self) -> &'m Module {
        self.module
    }
}
/// Per-batch inputs: the built-in inputs of each lane and the uniforms.
#[derive(Debug, Clone)]
pub struct Inputs {
    /// `uv`, `position`, `normal` per lane: 2 + 3 + 3 words of [`LANES`] each.
    pub uv: [[f32; LANES]; 2],
    pub position: [[f32; LANES]; 3],
    pub normal: [[f32; LANES]; 3],
    pub time: f32,
    /// `tangent`, `bitangent`, `view` and `light` per lane.
    pub tangent: [[f32; LANES]; 3],
    pub bitangent: [[f32; LANES]; 3],
    pub view: [[f32; LANES]; 3],
    pub light: [[f32; LANES]; 3],
}

impl Default for Inputs {
    /// Zero `uv` and `position`, and the fixed frame of a flat render.
    fn default() -> Inputs {
        let flat = |b: BuiltinInput| b.flat_value().unwrap_or_default().map(|c| [c; LANES]);
        Inputs {
            uv: [[0.0; LANES]; 2],
            position: [[0.0; LANES]; 3],
            normal: flat(BuiltinInput::Normal),
            time: 0.0,
            tangent: flat(BuiltinInput::Tangent),
            bitangent: flat(BuiltinInput::Bitangent),
            view: flat(BuiltinInput::View),
            light: flat(BuiltinInput::Light),
        }
    }
}

impl Inputs {
    /// The per-lane components of a built-in input; empty for `time`.
    fn lanes(&self, b: BuiltinInput) -> &[[f32; LANES]] {
        match b {
            BuiltinInput::Uv => &self.uv,
            BuiltinInput::Position => &self.position,
            BuiltinInput::Normal => &self.normal,
            BuiltinInput::Tangent => &self.tangent,
            BuiltinInput::Bitangent => &self.bitangent,
            BuiltinInput::View => &self.view,
            BuiltinInput::Light => &self.light,
            BuiltinInput::Time => &[],
        }
    }

    fn lanes_mut(&mut self, b: BuiltinInput) -> &mut [[f32; LANES]] {
        match b {
            BuiltinInput::Uv => &mut self.uv,
            BuiltinInput::Position => &mut self.position,
            BuiltinInput::Normal => &mut self.normal,
            BuiltinInput::Tangent => &mut self.tangent,
            BuiltinInput::Bitangent => &mut self.bitangent,
            BuiltinInput::View => &mut self.view,
            BuiltinInput::Light => &mut self.light,
            BuiltinInput::Time => &mut [],
        }
    }
}

/// Interpreter state for one batch.
struct Machine<'p, 'm> {
    program: &'p Program<'m>,
    /// The caller's inputs, or those a call replaced them with.
    inputs: std::borrow::Cow<'p, Inputs>,
    /// Flattened words of each entry point parameter.
    uniforms: &'p [Vec<u32>],
    /// The texture bound to each entry point parameter, by index.
    textures: &'p [Option<&'p Texture>],
    steps: u64,
    budget: u64,
    /// Frame buffers of finished calls, reused to avoid allocating per call.
    pool: Vec<Vec<u32>>,
    /// A reusable buffer for computing one register.
    scratch: Vec<u32>,
}

/// One call's registers and locals.
struct Frame {
    words: Vec<u32>,
    returned: u64,
    ret_slot: (u32, u32),
    loop_breaks: Vec<u64>,
}

impl Frame {
    fn slice(&self, (off, n): (u32, u32)) -> &[u32] {
        &self.words[off as usize * LANES..(off + n) as usize * LANES]
    }
    fn slice_mut(&mut self, (off, n): (u32, u32)) -> &mut [u32] {
        &mut self.words[off as usize * LANES..(off + n) as usize * LANES]
    }
}

/// The registers of a frame around one destination register, which is
/// borrowed mutably while the others are read.
struct Regs<'a> {
    lo: &'a [u32],
    hi: &'a [u32],
    /// Start and end of the destination, in frame words times lanes.
    at: usize,
    end: usize,
}

impl<'a> Regs<'a> {
    /// Splits `words` at the destination register `dst` of `n` words.
    #[inline(always)]
    fn split(words: &'a mut [u32], dst: u32, n: u32) -> (&'a mut [u32], Regs<'a>) {
        let (at, len) = (dst as usize * LANES, n as usize * LANES);
        let (lo, rest) = words.split_at_mut(at);
        let (out, hi) = rest.split_at_mut(len);
        (out, Regs { lo, hi, at, end: at + len })
    }

    /// The register at word offset `off`, `len` frame words long (a multiple of the lanes).
    #[inline(always)]
    fn get(&self, off: u32, len: usize) -> &'a [u32] {
        let off = off as usize * LANES;
        if off < self.at {
            &self.lo[off..off + len]
        } else {
            &self.hi[off - self.end..off - self.end + len]
        }
    }
}

#[inline]
fn f(x: u32) -> f32 {
    f32::from_bits(x)
}
#[inline]
fn b(x: f32) -> u32 {
    x.to_bits()
}

fn scalar_of(module: &Module, t: TypeId) -> Scalar {
    module.ty(t).scalar().unwrap_or(Scalar::Float)
}

#[inline(always)]
fn map1(out: &mut [u32], x: &[u32], op: impl Fn(u32) -> u32) {
    for (o, x) in out.iter_mut().zip(x) {
        *o = op(*x);
    }
}

#[inline(always)]
fn map2(out: &mut [u32], x: &[u32], y: &[u32], op: impl Fn(u32, u32) -> u32) {
    for ((o, x), y) in out.iter_mut().zip(x).zip(y) {
        *o = op(*x, *y);
    }
}

#[inline(always)]
fn map3(out: &mut [u32], x: &[u32], y: &[u32], z: &[u32], op: impl Fn(u32, u32, u32) -> u32) {
    for (((o, x), y), z) in out.iter_mut().zip(x).zip(y).zip(z) {
        *o = op(*x, *y, *z);
    }
}

impl Machine<'_, '_> {
    /// Calls `fid` with arguments taken from `caller`'s registers; the result
    /// is written to `out` (whose length is the result's words times lanes).
    fn call(
        &mut self,
        fid: FunctionId,
        caller: Option<(&Frame, &[(u32, u32)])>,
        out: &mut [u32],
        mask: u64,
    ) -> Result<(), EvalError> {
        let module = self.program.module;
        let func = &self.program.ir[fid.index()];
        let comp = &self.program.functions[fid.index()];
        let ret_words = words(module, func.ret);
        // Registers are always written before they are read, so a reused buffer needs no clearing.
        let mut buf = self.pool.pop().unwrap_or_default();
        let need = (comp.total_words + ret_words as usize) * LANES;
        if buf.len() < need {
            buf.resize(need, 0);
        }
        let mut frame =
            Frame { words: buf, returned: 0, ret_slot: (comp.total_words as u32, ret_words), loop_breaks: Vec::new() };
        if let Some((caller, slots)) = caller {
            for (p, slot) in func.params.iter().zip(slots) {
                let dst = comp.local_slot[p.index()];
                frame.slice_mut(dst).copy_from_slice(caller.slice(*slot));
            }
        }
        let result =
            self.run(fid, &mut frame, &comp.prologue).and_then(|()| self.block(fid, &comp.body, &mut frame, mask));
        out.copy_from_slice(frame.slice(frame.ret_slot));
        self.pool.push(frame.words);
        result.map(|_| ())
    }

    fn run(&mut self, fid: FunctionId, frame: &mut Frame, code: &[Inst]) -> Result<(), EvalError> {
        self.steps += code.len() as u64;
        if self.steps > self.budget {
            return Err(EvalError::StepBudget(self.budget));
        }
        let mut i = 0;
        while let Some(inst) = code.get(i) {
            // Runs of fast instructions go to one loop compiled for the CPU's vector width.
            let n = inst.fast_run as usize;
            if n == 0 {
                self.general(fid, frame, inst)?;
                i += 1;
            } else {
                run_fast(&self.program.consts, &mut frame.words, &code[i..i + n]);
                i += n;
            }
        }
        Ok(())
    }

    /// Runs a block for the lanes in `mask`; returns the lanes that reach its end.
    fn block(&mut self, fid: FunctionId, code: &[Code], frame: &mut Frame, mut mask: u64) -> Result<u64, EvalError> {
        for c in code {
            if mask == 0 {
                break;
            }
            mask = self.stmt(fid, c, frame, mask)?;
        }
        Ok(mask)
    }

    fn masked_copy(dst: &mut [u32], src: &[u32], mask: u64) {
        if mask == u64::MAX {
            dst.copy_from_slice(src);
            return;
        }
        for (d, s) in dst.chunks_mut(LANES).zip(src.chunks(LANES)) {
            for l in 0..LANES {
                if mask >> l & 1 == 1 {
                    d[l] = s[l];
                }
            }
        }
    }

    fn cond_mask(words: &[u32]) -> u64 {
        let mut m = 0u64;
        for (l, w) in words.iter().take(LANES).enumerate() {
            m |= u64::from(*w != 0) << l;
        }
        m
    }

    fn stmt(&mut self, fid: FunctionId, c: &Code, frame: &mut Frame, mask: u64) -> Result<u64, EvalError> {
        let comp = &self.program.functions[fid.index()];
        let module = self.program.module;
        let func = &self.program.ir[fid.index()];
        match c {
            Code::Init { local, value, code } => {
                self.run(fid, frame, code)?;
                let dst = comp.local_slot[local.index()];
                if *value == dst {
                    return Ok(mask);
                }
                if mask == u64::MAX {
                    let (src, dst) = ((value.0 as usize * LANES), dst.0 as usize * LANES);
                    frame.words.copy_within(src..src + value.1 as usize * LANES, dst);
                } else {
                    let src = frame.slice(*value).to_vec();
                    Self::masked_copy(frame.slice_mut(dst), &src, mask);
                }
                Ok(mask)
            }
            Code::Store { place, value, indices, code } => {
                self.run(fid, frame, code)?;
                let (base_off, _) = comp.local_slot[place.local.index()];
                if place.path.is_empty() && mask == u64::MAX {
                    let (src, dst) = ((value.0 as usize * LANES), base_off as usize * LANES);
                    frame.words.copy_within(src..src + value.1 as usize * LANES, dst);
                    return Ok(mask);
                }
                let src = frame.slice(*value).to_vec();
                let mut ty = func.locals[place.local].ty;
                // Word offset within the local, per lane when an index is dynamic.
                let mut lane_off = [0u32; LANES];
                let mut indices = indices.iter();
                for a in &place.path {
                    match a {
                        Access::Field(k) => {
                            let Type::Struct(s) = module.ty(ty) else { break };
                            let fields = &module.structs[s].fields;
                            let skip: u32 = fields[..*k as usize].iter().map(|fd| words(module, fd.ty)).sum();
                            lane_off.iter_mut().for_each(|o| *o += skip);
                            ty = fields[*k as usize].ty;
                        }
                        Access::Index(i) => {
                            let (len, elem) = index_info(module, ty);
                            let ew = words(module, elem);
                            let Some(slot) = indices.next() else { break };
                            let idx = frame.slice(*slot);
                            let signed = scalar_of(module, func.expr_type(*i)) == Scalar::Int;
                            for l in 0..LANES {
                                lane_off[l] += clamp_index(idx[l], signed, len) * ew;
                            }
                            ty = elem;
                        }
                        Access::Swizzle { pattern, len } => {
                            for (k, &c) in pattern[..*len as usize].iter().enumerate() {
                                for l in 0..LANES {
                                    if mask >> l & 1 == 1 {
                                        let w = (base_off + lane_off[l] + u32::from(c)) as usize;
                                        frame.words[w * LANES + l] = src[k * LANES + l];
                                    }
                                }
                            }
                            return Ok(mask);
                        }
                    }
                }
                let n = words(module, ty) as usize;
                for w in 0..n {
                    for l in 0..LANES {
                        if mask >> l & 1 == 1 {
                            let dst = (base_off + lane_off[l]) as usize + w;
                            frame.words[dst * LANES + l] = src[w * LANES + l];
                        }
                    }
                }
                Ok(mask)
            }
            Code::If { cond, code, accept, reject } => {
                self.run(fid, frame, code)?;
                let cm = Self::cond_mask(frame.slice(*cond));
                let a = self.block(fid, accept, frame, mask & cm)?;
                let r = self.block(fid, reject, frame, mask & !cm)?;
                Ok(a | r)
            }
            Code::For { index, start, end, cap, code, body } => {
                self.run(fid, frame, code)?;
                let uint = scalar_of(module, func.locals[*index].ty) == Scalar::Uint;
                let islot = comp.local_slot[index.index()];
                let start_w = frame.slice(*start).to_vec();
                let end_w = frame.slice(*end).to_vec();
                Self::masked_copy(frame.slice_mut(islot), &start_w, mask);
                let mut live = mask;
                let mut count = 0u32;
                frame.loop_breaks.push(0);
                loop {
                    let cap_ok = cap.is_none_or(|c| count < c);
                    let mut run = 0u64;
                    if cap_ok {
                        let iw = frame.slice(islot);
                        for l in 0..LANES {
                            let go = if uint { iw[l] < end_w[l] } else { (iw[l] as i32) < (end_w[l] as i32) };
                            run |= u64::from(go) << l;
                        }
                    }
                    run &= live & !frame.returned;
                    if run == 0 {
                        break;
                    }
                    self.steps += 1;
                    self.block(fid, body, frame, run)?;
                    let broke = frame.loop_breaks.last().copied().unwrap_or(0);
                    live = run & !broke & !frame.returned;
                    let iw = frame.slice_mut(islot);
                    for l in 0..LANES {
                        if live >> l & 1 == 1 {
                            iw[l] = iw[l].wrapping_add(1);
                        }
                    }
                    count += 1;
                }
                frame.loop_breaks.pop();
                Ok(mask & !frame.returned)
            }
            Code::Break => {
                if let Some(b) = frame.loop_breaks.last_mut() {
                    *b |= mask;
                }
                Ok(0)
            }
            Code::Continue => Ok(0),
            Code::Return { value, code } => {
                self.run(fid, frame, code)?;
                let live = mask & !frame.returned;
                let src = frame.slice(*value).to_vec();
                let slot = frame.ret_slot;
                Self::masked_copy(frame.slice_mut(slot), &src, live);
                frame.returned |= live;
                Ok(0)
            }
        }
    }

    /// Runs an instruction by looking at its expression and types.
    fn general(&mut self, fid: FunctionId, frame: &mut Frame, inst: &Inst) -> Result<(), EvalError> {
        let module = self.program.module;
        let func = &self.program.ir[fid.index()];
        let comp = &self.program.functions[fid.index()];
        let e = inst.expr;
        let ty = func.expr_type(e);
        let ops = &comp.operands[inst.ops.0 as usize..(inst.ops.0 + inst.ops.1) as usize];
        // A call needs the whole caller frame for its arguments: it goes through a scratch buffer.
        if let Expr::Call { function, args, inputs } = &func.exprs[e] {
            let n = inst.words as usize * LANES;
            let mut out = std::mem::take(&mut self.scratch);
            out.resize(n, 0);
            // Replaced inputs hold for the callee and everything it calls, then the caller's return.
            let saved = if inputs.is_empty() {
                None
            } else {
                let mut replaced = self.inputs.as_ref().clone();
                for ((b, _), slot) in inputs.iter().zip(&ops[args.len()..]) {
                    let words = frame.slice(*slot);
                    for (w, part) in replaced.lanes_mut(*b).iter_mut().enumerate() {
                        for l in 0..LANES {
                            part[l] = f32::from_bits(words[w * LANES + l]);
                        }
                    }
                }
                Some(std::mem::replace(&mut self.inputs, std::borrow::Cow::Owned(replaced)))
            };
            let r = self.call(*function, Some((frame, ops)), &mut out[..n], u64::MAX);
            if let Some(saved) = saved {
                self.inputs = saved;
            }
            frame.slice_mut((inst.dst, inst.words)).copy_from_slice(&out[..n]);
            self.scratch = out;
            return r;
        }
        let (out, regs) = Regs::split(&mut frame.words, inst.dst, inst.words);
        let op = |k: usize| regs.get(ops[k].0, ops[k].1 as usize * LANES);
        match &func.exprs[e] {
            Expr::Literal(lit) => {
                let w = match *lit {
                    Literal::Bool(v) => u32::from(v),
                    Literal::Int(v) => v as u32,
                    Literal::Uint(v) => v,
                    Literal::Float(v) => v.to_bits(),
                };
                out.fill(w);
            }
            Expr::Const(c) => broadcast(&self.program.consts[c.index()], out),
            Expr::ZeroValue(_) => out.fill(0),
            Expr::Local(l) => out.copy_from_slice(regs.get(comp.local_slot[l.index()].0, out.len())),
            Expr::Uniform(i) => {
                if let Some(ws) = self.uniforms.get(*i as usize) {
                    broadcast(ws, out);
                }
            }
            Expr::Builtin(bi) => {
                let parts = self.inputs.lanes(*bi);
                if *bi == BuiltinInput::Time {
                    out.fill(self.inputs.time.to_bits());
                } else {
                    for (w, part) in parts.iter().enumerate() {
                        for l in 0..LANES {
                            out[w * LANES + l] = part[l].to_bits();
                        }
                    }
                }
            }
            Expr::Unary { op: uop, .. } => {
                let a = op(0);
                let s = scalar_of(module, ty);
                for (o, &x) in out.iter_mut().zip(a) {
                    *o = match (uop, s) {
                        (UnaryOp::Neg, Scalar::Float) => b(-f(x)),
                        (UnaryOp::Neg, _) => (x as i32).wrapping_neg() as u32,
                        (UnaryOp::Not, _) => u32::from(x == 0),
                        (UnaryOp::BitNot, _) => !x,
                    };
                }
            }
            Expr::Binary { op: bop, left, right } => {
                let lt = func.expr_type(*left);
                let rt = func.expr_type(*right);
                binary(module, *bop, lt, rt, op(0), op(1), out);
            }
            Expr::Call { .. } => {}
            Expr::Intrinsic { fun, args } if fun.is_texture() => {
                let kind = module.ty(func.expr_type(args[0]));
                let arg = |k: usize| if k < args.len() { op(k) } else { &[][..] };
                texture_op(self.textures, *fun, kind, [arg(0), arg(1), arg(2), arg(3)], out);
            }
            Expr::Intrinsic { fun, args } => {
                // Intrinsics take at most three arguments: no allocation per evaluation.
                let n = args.len().min(3);
                let mut arg_words: [&[u32]; 3] = [&[]; 3];
                let mut arg_types = [ty; 3];
                for (k, a) in args.iter().take(3).enumerate() {
                    arg_words[k] = op(k);
                    arg_types[k] = func.expr_type(*a);
                }
                intrinsic(module, *fun, &arg_types[..n], &arg_words[..n], ty, out);
            }
            Expr::Compose { components, .. } => {
                let mut at = 0;
                for k in 0..components.len() {
                    let src = op(k);
                    out[at..at + src.len()].copy_from_slice(src);
                    at += src.len();
                }
            }
            Expr::Splat { .. } => {
                let src = op(0);
                for chunk in out.chunks_mut(LANES) {
                    chunk.copy_from_slice(src);
                }
            }
            Expr::Convert { value, to } => {
                let from = scalar_of(module, func.expr_type(*value));
                for (o, &x) in out.iter_mut().zip(op(0)) {
                    *o = convert(x, from, *to);
                }
            }
            Expr::Swizzle { pattern, len, .. } => {
                let src = op(0);
                for (k, &c) in pattern[..*len as usize].iter().enumerate() {
                    let c = c as usize;
                    out[k * LANES..(k + 1) * LANES].copy_from_slice(&src[c * LANES..(c + 1) * LANES]);
                }
            }
            Expr::Field { base, index } => {
                let bt = func.expr_type(*base);
                if let Type::Struct(s) = module.ty(bt) {
                    let skip: u32 =
                        module.structs[s].fields[..*index as usize].iter().map(|fd| words(module, fd.ty)).sum();
                    let src = op(0);
                    let n = out.len();
                    out.copy_from_slice(&src[skip as usize * LANES..skip as usize * LANES + n]);
                }
            }
            Expr::Index { base, index } => {
                let bt = func.expr_type(*base);
                let (len, elem) = index_info(module, bt);
                let ew = words(module, elem) as usize;
                let idx = op(1);
                let signed = scalar_of(module, func.expr_type(*index)) == Scalar::Int;
                if let Expr::Const(c) = &func.exprs[*base] {
                    // An indexed table is read from the constant itself.
                    let table = &self.program.consts[c.index()];
                    for l in 0..LANES {
                        let k = clamp_index(idx[l], signed, len) as usize;
                        for w in 0..ew {
                            out[w * LANES + l] = table[k * ew + w];
                        }
                    }
                    return Ok(());
                }
                let src = op(0);
                for l in 0..LANES {
                    let k = clamp_index(idx[l], signed, len) as usize;
                    for w in 0..ew {
                        out[w * LANES + l] = src[(k * ew + w) * LANES + l];
                    }
                }
            }
        }
        Ok(())
    }
}

/// The texture intrinsics, lane by lane: each lane's texture is the bound
/// texture its first argument names (a missing one reads as zero; renders
/// check every texture is bound before they start).
fn texture_op(textures: &[Option<&Texture>], fun: Intrinsic, kind: Type, a: [&[u32]; 4], out: &mut [u32]) {
    use patina_compiler::tir::TextureKind;
    let (is3d, arrayed) = match kind {
        Type::Texture(TextureKind::Texture3d) => (true, false),
        Type::Texture(TextureKind::Texture2dArray) => (false, true),
        _ => (false, false),
    };
    for lane in 0..LANES {
        let tex = textures.get(a[0][lane] as usize).copied().flatten();
        let int = |k: usize, c: usize| a[k].get(c * LANES + lane).map_or(0, |w| *w as i32);
        match fun {
            Intrinsic::TexelFetch => {
                let (x, y) = (int(1, 0), int(1, 1));
                let (z, level) = if is3d {
                    (int(1, 2), int(2, 0))
                } else if arrayed {
                    (int(2, 0), int(3, 0))
                } else {
                    (0, int(2, 0))
                };
                let t = tex.map_or([0.0; 4], |t| t.fetch(level, x, y, z));
                for (c, v) in t.iter().enumerate() {
                    out[c * LANES + lane] = v.to_bits();
                }
            }
            Intrinsic::TextureSize => {
                let size = tex.map_or([0, 0, 0], |t| {
                    let l = &t.levels[int(1, 0).clamp(0, t.levels.len() as i32 - 1) as usize];
                    [l.width, l.height, l.depth]
                });
                let n = if is3d { 3 } else { 2 };
                for (c, v) in size.iter().take(n).enumerate() {
                    out[c * LANES + lane] = *v;
                }
            }
            Intrinsic::TextureLevels => out[lane] = tex.map_or(0, |t| t.levels.len() as u32),
            Intrinsic::TextureLayers => out[lane] = tex.map_or(0, Texture::depth),
            _ => {}
        }
    }
}

static SIMD: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Whether fast instructions may use the CPU's vector extensions (AVX2) when
/// it has them; on by default. Both ways give the same bits: this switch is for
/// tests and measurements.
pub fn set_simd(enabled: bool) {
    SIMD.store(enabled, std::sync::atomic::Ordering::Relaxed);
}

/// Runs instructions that all have fast forms, on the widest vectors the CPU has.
fn run_fast(consts: &[Vec<u32>], words: &mut [u32], code: &[Inst]) {
    #[cfg(target_arch = "x86_64")]
    if SIMD.load(std::sync::atomic::Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, as just checked.
        #[allow(unsafe_code)]
        unsafe {
            run_fast_avx2(consts, words, code);
        }
        return;
    }
    run_fast_portable(consts, words, code);
}

/// [`run_fast`] compiled for AVX2: the lane loops become 8-wide. Rust never
/// contracts `a * b + c` into a fused multiply-add, so results are
/// bit-identical to the portable build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_fast_avx2(consts: &[Vec<u32>], words: &mut [u32], code: &[Inst]) {
    for inst in code {
        fast::<true>(consts, words, inst);
    }
}

fn run_fast_portable(consts: &[Vec<u32>], words: &mut [u32], code: &[Inst]) {
    for inst in code {
        fast::<false>(consts, words, inst);
    }
}

/// Table lookups with AVX2 gathers, eight lanes at a time. `table` is not empty.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_avx2(out: &mut [u32], idx: &[u32], table: &[u32], signed: bool) {
    use std::arch::x86_64::{
        __m256i, _mm256_i32gather_epi32, _mm256_loadu_si256, _mm256_max_epi32, _mm256_min_epi32, _mm256_min_epu32,
        _mm256_set1_epi32, _mm256_setzero_si256, _mm256_storeu_si256,
    };
    let hi = _mm256_set1_epi32((table.len() - 1) as i32);
    for (o, i) in out.chunks_exact_mut(8).zip(idx.chunks_exact(8)) {
        // SAFETY: `i` and `o` hold eight words each, and the clamped indices lie within `table`.
        #[allow(unsafe_code)]
        unsafe {
            let v = _mm256_loadu_si256(i.as_ptr().cast::<__m256i>());
            let k = if signed {
                _mm256_min_epi32(_mm256_max_epi32(v, _mm256_setzero_si256()), hi)
            } else {
                _mm256_min_epu32(v, hi)
            };
            let g = _mm256_i32gather_epi32::<4>(table.as_ptr().cast::<i32>(), k);
            _mm256_storeu_si256(o.as_mut_ptr().cast::<__m256i>(), g);
        }
    }
}

/// Runs an instruction with a fast form; `AVX2` when called from code compiled for it.
#[inline(always)]
fn fast<const AVX2: bool>(consts: &[Vec<u32>], words: &mut [u32], inst: &Inst) {
    let n = inst.words as usize * LANES;
    let (out, regs) = Regs::split(words, inst.dst, inst.words);
    let g = |off: u32| regs.get(off, n);
    let g1 = |off: u32| regs.get(off, LANES);
    match inst.fast {
        Fast::General => {}
        Fast::FAdd(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) + f(y))),
        Fast::FSub(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) - f(y))),
        Fast::FMul(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) * f(y))),
        Fast::FDiv(l, r) => map2(out, g(l), g(r), |x, y| b(f(x) / f(y))),
        Fast::FLt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) < f(y))),
        Fast::FLe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) <= f(y))),
        Fast::FGt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) > f(y))),
        Fast::FGe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(f(x) >= f(y))),
        Fast::IAdd(l, r) => map2(out, g(l), g(r), u32::wrapping_add),
        Fast::ISub(l, r) => map2(out, g(l), g(r), u32::wrapping_sub),
        Fast::IMul(l, r) => map2(out, g(l), g(r), u32::wrapping_mul),
        Fast::And(l, r) => map2(out, g(l), g(r), |x, y| x & y),
        Fast::Or(l, r) => map2(out, g(l), g(r), |x, y| x | y),
        Fast::Xor(l, r) => map2(out, g(l), g(r), |x, y| x ^ y),
        Fast::SDiv(l, r) => map2(out, g(l), g(r), sdiv_lane),
        Fast::SRem(l, r) => {
            map2(out, g(l), g(r), |a, d| a.wrapping_sub(sdiv_lane(a, d).wrapping_mul(d)) & rem_mask(a, d))
        }
        Fast::UDiv(l, r) => map2(out, g(l), g(r), udiv_lane),
        Fast::URem(l, r) => map2(out, g(l), g(r), |a, d| {
            let keep = 0u32.wrapping_sub(u32::from(d != 0));
            a.wrapping_sub(udiv_lane(a, d).wrapping_mul(d)) & keep
        }),
        Fast::Shl(l, r) => map2(out, g(l), g(r), |x, y| x << (y & 31)),
        Fast::Shr(l, r) => map2(out, g(l), g(r), |x, y| x >> (y & 31)),
        Fast::Sar(l, r) => map2(out, g(l), g(r), |x, y| ((x as i32) >> (y & 31)) as u32),
        Fast::Eq(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x == y)),
        Fast::Ne(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x != y)),
        Fast::SLt(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) < (y as i32))),
        Fast::SLe(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) <= (y as i32))),
        Fast::SGt(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) > (y as i32))),
        Fast::SGe(l, r) => map2(out, g(l), g(r), |x, y| u32::from((x as i32) >= (y as i32))),
        Fast::ULt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x < y)),
        Fast::ULe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x <= y)),
        Fast::UGt(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x > y)),
        Fast::UGe(l, r) => map2(out, g(l), g(r), |x, y| u32::from(x >= y)),
        Fast::Mix(x, y, t) => map3(out, g(x), g(y), g(t), |x, y, t| b(f(x) * (1.0 - f(t)) + f(y) * f(t))),
        Fast::Select(fl, tr, c) => map3(out, g(fl), g(tr), g(c), |fl, tr, c| {
            let m = 0u32.wrapping_sub(u32::from(c != 0));
            (tr & m) | (fl & !m)
        }),
        Fast::SelectAll(fl, tr, c) => {
            let c = g1(c);
            for ((o, fl), tr) in
                out.chunks_exact_mut(LANES).zip(g(fl).chunks_exact(LANES)).zip(g(tr).chunks_exact(LANES))
            {
                map3(o, fl, tr, c, |fl, tr, c| {
                    let m = 0u32.wrapping_sub(u32::from(c != 0));
                    (tr & m) | (fl & !m)
                });
            }
        }
        // `floor` is exact, so the standard library's (a single instruction where the CPU has one) matches `libm`.
        Fast::Floor(x) => map1(out, g(x), |x| b(f(x).floor())),
        Fast::Fract(x) => map1(out, g(x), |x| b(f(x) - f(x).floor())),
        Fast::Sqrt(x) => map1(out, g(x), |x| b(f(x).sqrt())),
        Fast::FMin(l, r) => map2(out, g(l), g(r), |x, y| b(f(x).min(f(y)))),
        Fast::FMax(l, r) => map2(out, g(l), g(r), |x, y| b(f(x).max(f(y)))),
        Fast::FClamp(x, lo, hi) => map3(out, g(x), g(lo), g(hi), |x, lo, hi| {
            let t = if f(x) < f(lo) { lo } else { x };
            if f(t) < f(hi) {
                t
            } else {
                hi
            }
        }),
        Fast::SMin(l, r) => map2(out, g(l), g(r), |x, y| (x as i32).min(y as i32) as u32),
        Fast::SMax(l, r) => map2(out, g(l), g(r), |x, y| (x as i32).max(y as i32) as u32),
        Fast::UMin(l, r) => map2(out, g(l), g(r), u32::min),
        Fast::UMax(l, r) => map2(out, g(l), g(r), u32::max),
        Fast::Dot(x, y, n) => {
            let (x, y) = (regs.get(x, usize::from(n) * LANES), regs.get(y, usize::from(n) * LANES));
            dot_lanes(out, x, y, usize::from(n));
        }
        Fast::Length(x, n) => {
            let x = regs.get(x, usize::from(n) * LANES);
            dot_lanes(out, x, x, usize::from(n));
            out.iter_mut().for_each(|o| *o = b(f(*o).sqrt()));
        }
        Fast::Neg(x) => map1(out, g(x), |x| x ^ 0x8000_0000),
        Fast::Abs(x) => map1(out, g(x), |x| x & 0x7fff_ffff),
        Fast::IntToFloat(x) => map1(out, g(x), |x| b(x as i32 as f32)),
        Fast::UintToFloat(x) => map1(out, g(x), |x| b(x as f32)),
        // Rust's float-to-integer casts saturate and send NaN to 0, as the language defines.
        Fast::FloatToInt(x) => map1(out, g(x), |x| f(x) as i32 as u32),
        Fast::FloatToUint(x) => map1(out, g(x), |x| f(x) as u32),
        Fast::Copy(x) => out.copy_from_slice(g(x)),
        Fast::Broadcast(w) => out.fill(w),
        Fast::Swizzle(src, pattern, len) => {
            for (k, &c) in pattern[..len as usize].iter().enumerate() {
                out[k * LANES..(k + 1) * LANES].copy_from_slice(g1(src + u32::from(c)));
            }
        }
        Fast::Splat(src) => {
            let s = g1(src);
            for chunk in out.chunks_exact_mut(LANES) {
                chunk.copy_from_slice(s);
            }
        }
        Fast::Table(c, idx, len, signed) => {
            // Slicing the table to the clamp's range lets the compiler drop the
            // per-lane bounds checks and vectorize the loop into gathers.
            let hi = len.saturating_sub(1);
            let table = &consts[c as usize][..=hi as usize];
            #[cfg(target_arch = "x86_64")]
            if AVX2 {
                // SAFETY: `AVX2` is set only in `run_fast_avx2`, which runs where the CPU has AVX2.
                #[allow(unsafe_code)]
                unsafe {
                    gather_avx2(out, g1(idx), table, signed);
                }
                return;
            }
            if signed {
                map1(out, g1(idx), |i| table[(i as i32).clamp(0, hi as i32) as usize]);
            } else {
                map1(out, g1(idx), |i| table[i.min(hi) as usize]);
            }
        }
        Fast::Compose2(a, c) => {
            out[..LANES].copy_from_slice(g1(a));
            out[LANES..].copy_from_slice(g1(c));
        }
        Fast::Compose3(a, c, d) => {
            out[..LANES].copy_from_slice(g1(a));
            out[LANES..2 * LANES].copy_from_slice(g1(c));
            out[2 * LANES..].copy_from_slice(g1(d));
        }
        Fast::Compose4(a, c, d, e) => {
            out[..LANES].copy_from_slice(g1(a));
            out[LANES..2 * LANES].copy_from_slice(g1(c));
            out[2 * LANES..3 * LANES].copy_from_slice(g1(d));
            out[3 * LANES..].copy_from_slice(g1(e));
        }
    }
}

/// Dot products of the `n`-component float vectors in `x` and `y`, lane by
/// lane, summed in component order from the first product (one definition for
/// the fast and general paths, so they agree to the bit).
#[inline(always)]
fn dot_lanes(out: &mut [u32], x: &[u32], y: &[u32], n: usize) {
    let mut acc = [0f32; LANES];
    for (a, (x, y)) in acc.iter_mut().zip(x[..LANES].iter().zip(&y[..LANES])) {
        *a = f(*x) * f(*y);
    }
    for k in 1..n {
        let (xs, ys) = (&x[k * LANES..(k + 1) * LANES], &y[k * LANES..(k + 1) * LANES]);
        for (a, (x, y)) in acc.iter_mut().zip(xs.iter().zip(ys)) {
            *a += f(*x) * f(*y);
        }
    }
    for (o, a) in out[..LANES].iter_mut().zip(acc) {
        *o = b(a);
    }
}

fn broadcast(ws: &[u32], out: &mut [u32]) {
    for (chunk, w) in out.chunks_mut(LANES).zip(ws) {
        chunk.fill(*w);
    }
}

fn index_info(module: &Module, ty: TypeId) -> (u32, TypeId) {
    let find = |t: Type| module.types.iter().find(|(_, x)| **x == t).map_or(ty, |(h, _)| h);
    match module.ty(ty) {
        Type::Array { base, len } => (len, base),
        Type::Vector { size, scalar } => (u32::from(size), find(Type::Scalar(scalar))),
        Type::Matrix { size } => (u32::from(size), find(Type::Vector { size, scalar: Scalar::Float })),
        _ => (1, ty),
    }
}

/// Clamps an index into `0..len`, as every backend does.
fn clamp_index(raw: u32, signed: bool, len: u32) -> u32 {
    let hi = len.saturating_sub(1);
    if signed {
        (raw as i32).clamp(0, hi as i32) as u32
    } else {
        raw.min(hi)
    }
}

/// Converts one word between scalar types; float to integer saturates and NaN becomes 0.
pub fn convert(x: u32, from: Scalar, to: Scalar) -> u32 {
    match (from, to) {
        (a, b) if a == b => x,
        (Scalar::Bool, Scalar::Float) => b(if x != 0 { 1.0 } else { 0.0 }),
        (Scalar::Bool, _) => u32::from(x != 0),
        (_, Scalar::Bool) => u32::from(if from == Scalar::Float { f(x) != 0.0 } else { x != 0 }),
        (Scalar::Int, Scalar::Float) => b(x as i32 as f32),
        (Scalar::Uint, Scalar::Float) => b(x as f32),
        (Scalar::Float, Scalar::Int) => f(x) as i32 as u32,
        (Scalar::Float, Scalar::Uint) => f(x) as u32,
        // int <-> uint keeps the bits.
        _ => x,
    }
}

fn int_div(a: u32, d: u32, signed: bool) -> u32 {
    if signed {
        let (a, d) = (a as i32, d as i32);
        if d == 0 || (a == i32::MIN && d == -1) {
            a as u32
        } else {
            (a / d) as u32
        }
    } else {
        a.checked_div(d).unwrap_or(a)
    }
}

// Division of 32-bit integers through f64, which vectorizes where integer
// division does not. It is exact: the quotient of integers below 2^32 in
// magnitude lies at least 1/|d| from the next integer when it is not one
// itself, more than the f64 spacing there, so truncation gives the integer
// quotient. A test checks these against `int_div` and `int_rem`.

/// [`int_div`] for `int`, branch-free.
#[inline(always)]
fn sdiv_lane(a: u32, d: u32) -> u32 {
    let (ai, di) = (a as i32, d as i32);
    let q = (f64::from(ai) / f64::from(di)) as i32 as u32;
    let special = di == 0 || (ai == i32::MIN && di == -1);
    if special {
        a
    } else {
        q
    }
}

/// All ones where [`int_rem`] for `int` is `a - (a / d) * d`, zero where it is 0.
#[inline(always)]
fn rem_mask(a: u32, d: u32) -> u32 {
    let special = d == 0 || (a as i32 == i32::MIN && d as i32 == -1);
    0u32.wrapping_sub(u32::from(!special))
}

/// [`int_div`] for `uint`, branch-free.
#[inline(always)]
fn udiv_lane(a: u32, d: u32) -> u32 {
    let q = (f64::from(a) / f64::from(d)) as u32;
    if d == 0 {
        a
    } else {
        q
    }
}

fn int_rem(a: u32, d: u32, signed: bool) -> u32 {
    if signed {
        let (a, d) = (a as i32, d as i32);
        if d == 0 || (a == i32::MIN && d == -1) {
            0
        } else {
            (a % d) as u32
        }
    } else if d == 0 {
        0
    } else {
        a % d
    }
}

fn binary(module: &Module, op: BinaryOp, lt: TypeId, rt: TypeId, l: &[u32], r: &[u32], out: &mut [u32]) {
    let (ltype, rtype) = (module.ty(lt), module.ty(rt));
    // Matrix products.
    match (op, ltype, rtype) {
        (BinaryOp::Mul, Type::Matrix { size }, Type::Matrix { .. }) => {
            let n = size as usize;
            for c in 0..n {
                for row in 0..n {
                    for lane in 0..LANES {
                        let mut acc = 0.0f32;
                        for k in 0..n {
                            acc += f(l[(k * n + row) * LANES + lane]) * f(r[(c * n + k) * LANES + lane]);
                        }
                        out[(c * n + row) * LANES + lane] = b(acc);
                    }
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Matrix { size }, Type::Vector { .. }) => {
            let n = size as usize;
            for row in 0..n {
                for lane in 0..LANES {
                    let mut acc = 0.0f32;
                    for k in 0..n {
                        acc += f(l[(k * n + row) * LANES + lane]) * f(r[k * LANES + lane]);
                    }
                    out[row * LANES + lane] = b(acc);
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Vector { .. }, Type::Matrix { size }) => {
            let n = size as usize;
            for c in 0..n {
                for lane in 0..LANES {
                    let mut acc = 0.0f32;
                    for k in 0..n {
                        acc += f(l[k * LANES + lane]) * f(r[(c * n + k) * LANES + lane]);
                    }
                    out[c * LANES + lane] = b(acc);
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Matrix { .. }, Type::Scalar(_)) => {
            for (w, o) in out.chunks_mut(LANES).enumerate() {
                for lane in 0..LANES {
                    o[lane] = b(f(l[w * LANES + lane]) * f(r[lane]));
                }
            }
            return;
        }
        (BinaryOp::Mul, Type::Scalar(_), Type::Matrix { .. }) => {
            for (w, o) in out.chunks_mut(LANES).enumerate() {
                for lane in 0..LANES {
                    o[lane] = b(f(l[lane]) * f(r[w * LANES + lane]));
                }
            }
            return;
        }
        _ => {}
    }
    let s = ltype.scalar().unwrap_or(Scalar::Float);
    macro_rules! each {
        ($x:ident, $y:ident => $e:expr) => {
            for ((o, &$x), &$y) in out.iter_mut().zip(l).zip(r) {
                *o = $e;
            }
        };
    }
    use BinaryOp as B;
    match (op, s) {
        (B::Add, Scalar::Float) => each!(x, y => b(f(x) + f(y))),
        (B::Sub, Scalar::Float) => each!(x, y => b(f(x) - f(y))),
        (B::Mul, Scalar::Float) => each!(x, y => b(f(x) * f(y))),
        (B::Div, Scalar::Float) => each!(x, y => b(f(x) / f(y))),
        (B::Rem, Scalar::Float) => each!(x, y => b(f(x) % f(y))),
        (B::Add, _) => each!(x, y => x.wrapping_add(y)),
        (B::Sub, _) => each!(x, y => x.wrapping_sub(y)),
        (B::Mul, _) => each!(x, y => x.wrapping_mul(y)),
        (B::Div, Scalar::Int) => each!(x, y => int_div(x, y, true)),
        (B::Div, _) => each!(x, y => int_div(x, y, false)),
        (B::Rem, Scalar::Int) => each!(x, y => int_rem(x, y, true)),
        (B::Rem, _) => each!(x, y => int_rem(x, y, false)),
        (B::Eq, Scalar::Float) => each!(x, y => u32::from(f(x) == f(y))),
        (B::Ne, Scalar::Float) => each!(x, y => u32::from(f(x) != f(y))),
        (B::Lt, Scalar::Float) => each!(x, y => u32::from(f(x) < f(y))),
        (B::Le, Scalar::Float) => each!(x, y => u32::from(f(x) <= f(y))),
        (B::Gt, Scalar::Float) => each!(x, y => u32::from(f(x) > f(y))),
        (B::Ge, Scalar::Float) => each!(x, y => u32::from(f(x) >= f(y))),
        (B::Eq, _) => each!(x, y => u32::from(x == y)),
        (B::Ne, _) => each!(x, y => u32::from(x != y)),
        (B::Lt, Scalar::Int) => each!(x, y => u32::from((x as i32) < (y as i32))),
        (B::Le, Scalar::Int) => each!(x, y => u32::from((x as i32) <= (y as i32))),
        (B::Gt, Scalar::Int) => each!(x, y => u32::from((x as i32) > (y as i32))),
        (B::Ge, Scalar::Int) => each!(x, y => u32::from((x as i32) >= (y as i32))),
        (B::Lt, _) => each!(x, y => u32::from(x < y)),
        (B::Le, _) => each!(x, y => u32::from(x <= y)),
        (B::Gt, _) => each!(x, y => u32::from(x > y)),
        (B::Ge, _) => each!(x, y => u32::from(x >= y)),
        (B::And | B::BitAnd, _) => each!(x, y => x & y),
        (B::Or | B::BitOr, _) => each!(x, y => x | y),
        (B::BitXor, _) => each!(x, y => x ^ y),
        (B::Shl, _) => each!(x, y => x.wrapping_shl(y & 31)),
        (B::Shr, Scalar::Int) => each!(x, y => ((x as i32) >> (y & 31)) as u32),
        (B::Shr, _) => each!(x, y => x >> (y & 31)),
    }
}

fn intrinsic(module: &Module, fun: Intrinsic, types: &[TypeId], a: &[&[u32]], ret: TypeId, out: &mut [u32]) {
    // Scalar arguments of component-wise overloads (`mix(v, w, t)`, `clamp(v, lo, hi)`,
    // `step(edge, v)`) apply to every component: repeat them to the result's size.
    let componentwise = matches!(
        fun,
        Intrinsic::Min | Intrinsic::Max | Intrinsic::Clamp | Intrinsic::Mix | Intrinsic::Step | Intrinsic::Smoothstep
    );
    let expanded: Vec<Vec<u32>>;
    let expanded_refs: Vec<&[u32]>;
    let a: &[&[u32]] = if componentwise && a.iter().any(|x| x.len() < out.len()) {
        expanded = a.iter().map(|x| x.iter().copied().cycle().take(out.len()).collect()).collect();
        expanded_refs = expanded.iter().map(Vec::as_slice).collect();
        &expanded_refs
    } else {
        a
    };
    let s0 = types.first().map_or(Scalar::Float, |t| scalar_of(module, *t));
    let comps = |t: TypeId| module.ty(t).components().unwrap_or(1) as usize;
    macro_rules! map1 {
        ($x:ident => $e:expr) => {
            for (o, &w) in out.iter_mut().zip(a[0]) {
                let $x = f(w);
                *o = b($e);
            }
        };
    }
    macro_rules! map2 {
        ($x:ident, $y:ident => $e:expr) => {
            for ((o, &w), &v) in out.iter_mut().zip(a[0]).zip(a[1]) {
                let ($x, $y) = (f(w), f(v));
                *o = b($e);
            }
        };
    }
    macro_rules! map3 {
        ($x:ident, $y:ident, $z:ident => $e:expr) => {
            for (((o, &w), &v), &u) in out.iter_mut().zip(a[0]).zip(a[1]).zip(a[2]) {
                let ($x, $y, $z) = (f(w), f(v), f(u));
                *o = b($e);
            }
        };
    }
    // Reductions over the components of vector arguments.
    // Summed in component order from the first product, as `dot_lanes` does.
    let dot_lane = |x: &[u32], y: &[u32], n: usize, lane: usize| -> f32 {
        (1..n).fold(f(x[lane]) * f(y[lane]), |acc, k| acc + f(x[k * LANES + lane]) * f(y[k * LANES + lane]))
    };
    match fun {
        Intrinsic::Sin => map1!(x => libm::sinf(x)),
        Intrinsic::Cos => map1!(x => libm::cosf(x)),
        Intrinsic::Tan => map1!(x => libm::tanf(x)),
        Intrinsic::Asin => map1!(x => libm::asinf(x)),
        Intrinsic::Acos => map1!(x => libm::acosf(x)),
        Intrinsic::Atan => map1!(x => libm::atanf(x)),
        Intrinsic::Atan2 => map2!(y, x => libm::atan2f(y, x)),
        Intrinsic::Sinh => map1!(x => libm::sinhf(x)),
        Intrinsic::Cosh => map1!(x => libm::coshf(x)),
        Intrinsic::Tanh => map1!(x => libm::tanhf(x)),
        Intrinsic::Pow => map2!(x, y => libm::powf(x, y)),
        Intrinsic::Exp => map1!(x => libm::expf(x)),
        Intrinsic::Exp2 => map1!(x => libm::exp2f(x)),
        Intrinsic::Log => map1!(x => libm::logf(x)),
        Intrinsic::Log2 => map1!(x => libm::log2f(x)),
        // Square roots are correctly rounded everywhere; `f32::sqrt` vectorizes, as in the fast path.
        Intrinsic::Sqrt => map1!(x => x.sqrt()),
        Intrinsic::InverseSqrt => map1!(x => 1.0 / libm::sqrtf(x)),
        Intrinsic::Floor => map1!(x => libm::floorf(x)),
        Intrinsic::Ceil => map1!(x => libm::ceilf(x)),
        Intrinsic::Round => map1!(x => x.round_ties_even()),
        Intrinsic::Fract => map1!(x => x - libm::floorf(x)),
        Intrinsic::Trunc => map1!(x => libm::truncf(x)),
        Intrinsic::Saturate => map1!(x => x.clamp(0.0, 1.0)),
        Intrinsic::Radians => map1!(x => x * (std::f32::consts::PI / 180.0)),
        Intrinsic::Degrees => map1!(x => x * (180.0 / std::f32::consts::PI)),
        Intrinsic::Mix => map3!(x, y, t => x * (1.0 - t) + y * t),
        Intrinsic::Step => map2!(edge, x => if edge <= x { 1.0 } else { 0.0 }),
        Intrinsic::Smoothstep => map3!(lo, hi, x => {
            let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        }),
        Intrinsic::Fma => map3!(x, y, z => libm::fmaf(x, y, z)),
        Intrinsic::Abs => match s0 {
            Scalar::Float => map1!(x => x.abs()),
            Scalar::Int => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = (w as i32).wrapping_abs() as u32),
            _ => out.copy_from_slice(a[0]),
        },
        Intrinsic::Sign => match s0 {
            Scalar::Float => map1!(x => if x > 0.0 { 1.0 } else if x < 0.0 { -1.0 } else { 0.0 }),
            _ => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = (w as i32).signum() as u32),
        },
        Intrinsic::Min | Intrinsic::Max | Intrinsic::Clamp => {
            let is_min = fun == Intrinsic::Min;
            for (i, o) in out.iter_mut().enumerate() {
                let x = a[0][i];
                let pick = |p: u32, q: u32, want_min: bool| -> u32 {
                    let less = match s0 {
                        Scalar::Float => f(p) < f(q),
                        Scalar::Int => (p as i32) < (q as i32),
                        _ => p < q,
                    };
                    if less == want_min {
                        p
                    } else {
                        q
                    }
                };
                *o = match fun {
                    Intrinsic::Clamp => pick(pick(x, a[1][i], false), a[2][i], true),
                    _ => pick(x, a[1][i], is_min),
                };
            }
            if s0 == Scalar::Float && fun != Intrinsic::Clamp {
                // IEEE minNum/maxNum: a NaN operand yields the other operand.
                for (i, o) in out.iter_mut().enumerate() {
                    let (x, y) = (f(a[0][i]), f(a[1][i]));
                    *o = b(if is_min { x.min(y) } else { x.max(y) });
                }
            }
        }
        Intrinsic::Length | Intrinsic::Distance | Intrinsic::Dot => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let v = match fun {
                    Intrinsic::Dot if s0 != Scalar::Float => {
                        let mut acc = 0u32;
                        for k in 0..n {
                            acc = acc.wrapping_add(a[0][k * LANES + lane].wrapping_mul(a[1][k * LANES + lane]));
                        }
                        out[lane] = acc;
                        continue;
                    }
                    Intrinsic::Dot => dot_lane(a[0], a[1], n, lane),
                    Intrinsic::Length => dot_lane(a[0], a[0], n, lane).sqrt(),
                    _ => {
                        let d: f32 = (0..n)
                            .map(|k| {
                                let t = f(a[0][k * LANES + lane]) - f(a[1][k * LANES + lane]);
                                t * t
                            })
                            .sum();
                        libm::sqrtf(d)
                    }
                };
                out[lane] = b(v);
            }
        }
        Intrinsic::Normalize => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let len = libm::sqrtf(dot_lane(a[0], a[0], n, lane));
                for k in 0..n {
                    out[k * LANES + lane] = b(f(a[0][k * LANES + lane]) / len);
                }
            }
        }
        Intrinsic::Cross => {
            for lane in 0..LANES {
                let g = |v: &[u32], k: usize| f(v[k * LANES + lane]);
                let (x, y) = (a[0], a[1]);
                out[lane] = b(g(x, 1) * g(y, 2) - g(x, 2) * g(y, 1));
                out[LANES + lane] = b(g(x, 2) * g(y, 0) - g(x, 0) * g(y, 2));
                out[2 * LANES + lane] = b(g(x, 0) * g(y, 1) - g(x, 1) * g(y, 0));
            }
        }
        Intrinsic::Reflect => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let d = dot_lane(a[1], a[0], n, lane);
                for k in 0..n {
                    out[k * LANES + lane] = b(f(a[0][k * LANES + lane]) - 2.0 * d * f(a[1][k * LANES + lane]));
                }
            }
        }
        Intrinsic::Refract => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let eta = f(a[2][lane]);
                let d = dot_lane(a[1], a[0], n, lane);
                let k = 1.0 - eta * eta * (1.0 - d * d);
                for c in 0..n {
                    let v = if k < 0.0 {
                        0.0
                    } else {
                        eta * f(a[0][c * LANES + lane]) - (eta * d + libm::sqrtf(k)) * f(a[1][c * LANES + lane])
                    };
                    out[c * LANES + lane] = b(v);
                }
            }
        }
        Intrinsic::FaceForward => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let flip = dot_lane(a[2], a[1], n, lane) < 0.0;
                for c in 0..n {
                    let v = f(a[0][c * LANES + lane]);
                    out[c * LANES + lane] = b(if flip { v } else { -v });
                }
            }
        }
        Intrinsic::Determinant | Intrinsic::Transpose => {
            let size = match module.ty(types[0]) {
                Type::Matrix { size } => size as usize,
                _ => 2,
            };
            for lane in 0..LANES {
                let m = |c: usize, r: usize| f(a[0][(c * size + r) * LANES + lane]);
                if fun == Intrinsic::Transpose {
                    for c in 0..size {
                        for r in 0..size {
                            out[(c * size + r) * LANES + lane] = b(m(r, c));
                        }
                    }
                    continue;
                }
                let det = match size {
                    2 => m(0, 0) * m(1, 1) - m(1, 0) * m(0, 1),
                    3 => {
                        m(0, 0) * (m(1, 1) * m(2, 2) - m(2, 1) * m(1, 2))
                            - m(1, 0) * (m(0, 1) * m(2, 2) - m(2, 1) * m(0, 2))
                            + m(2, 0) * (m(0, 1) * m(1, 2) - m(1, 1) * m(0, 2))
                    }
                    _ => det4(&m),
                };
                out[lane] = b(det);
            }
        }
        Intrinsic::Any | Intrinsic::All => {
            let n = comps(types[0]);
            for lane in 0..LANES {
                let mut acc = fun == Intrinsic::All;
                for k in 0..n {
                    let v = a[0][k * LANES + lane] != 0;
                    acc = if fun == Intrinsic::All { acc && v } else { acc || v };
                }
                out[lane] = u32::from(acc);
            }
        }
        Intrinsic::Select => {
            let scalar_cond = comps(types[2]) == 1 && comps(ret) > 1;
            for (w, o) in out.chunks_mut(LANES).enumerate() {
                let cw = if scalar_cond { 0 } else { w };
                let (c, t, e) = (
                    &a[2][cw * LANES..(cw + 1) * LANES],
                    &a[1][w * LANES..(w + 1) * LANES],
                    &a[0][w * LANES..(w + 1) * LANES],
                );
                for l in 0..LANES {
                    // Branch-free: all ones where the condition holds.
                    let m = 0u32.wrapping_sub(u32::from(c[l] != 0));
                    o[l] = (t[l] & m) | (e[l] & !m);
                }
            }
        }
        Intrinsic::CountOneBits => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = w.count_ones()),
        Intrinsic::ReverseBits => out.iter_mut().zip(a[0]).for_each(|(o, &w)| *o = w.reverse_bits()),
        Intrinsic::BitcastFloat | Intrinsic::BitcastInt | Intrinsic::BitcastUint => out.copy_from_slice(a[0]),
        Intrinsic::Dx | Intrinsic::Dy | Intrinsic::Fwidth => {
            // Fine derivatives within each 2x2 quad: lanes 4k, 4k+1 are the top row, 4k+2, 4k+3 the bottom.
            for (o_word, a_word) in out.chunks_mut(LANES).zip(a[0].chunks(LANES)) {
                for q in (0..LANES).step_by(4) {
                    let v = |i: usize| f(a_word[q + i]);
                    let dx_top = v(1) - v(0);
                    let dx_bottom = v(3) - v(2);
                    let dy_left = v(2) - v(0);
                    let dy_right = v(3) - v(1);
                    let dxs = [dx_top, dx_top, dx_bottom, dx_bottom];
                    let dys = [dy_left, dy_right, dy_left, dy_right];
                    for i in 0..4 {
                        o_word[q + i] = b(match fun {
                            Intrinsic::Dx => dxs[i],
                            Intrinsic::Dy => dys[i],
                            _ => dxs[i].abs() + dys[i].abs(),
                        });
                    }
                }
            }
        }
        // The machine evaluates these with the bound textures (`texture_op`).
        Intrinsic::TexelFetch | Intrinsic::TextureSize | Intrinsic::TextureLevels | Intrinsic::TextureLayers => {
            out.fill(0);
        }
    }
}

fn det4(m: &dyn Fn(usize, usize) -> f32) -> f32 {
    let mut det = 0.0;
    for c in 0..4 {
        let minor = |i: usize, j: usize| {
            let cols: Vec<usize> = (0..4).filter(|&x| x != c).collect();
            m(cols[i], j + 1)
        };
        let d3 = minor(0, 0) * (minor(1, 1) * minor(2, 2) - minor(2, 1) * minor(1, 2))
            - minor(1, 0) * (minor(0, 1) * minor(2, 2) - minor(2, 1) * minor(0, 2))
            + minor(2, 0) * (minor(0, 1) * minor(1, 2) - minor(1, 1) * minor(0, 2));
        let sign = if c % 2 == 0 { 1.0 } else { -1.0 };
        det += sign * m(c, 0) * d3;
    }
    det
}

/// Flattened words of every parameter of an entry point: its default, or the
/// value given in `overrides`.
pub fn uniform_words(module: &Module, entry: usize, overrides: &[(usize, ConstValue)]) -> Vec<Vec<u32>> {
    let ep = &module.entry_points[entry];
    ep.params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut ws = Vec::new();
            if matches!(module.ty(p.ty), Type::Texture(_)) {
                return vec![i as u32];
            }
            match overrides.iter().find(|(k, _)| *k == i) {
                Some((_, v)) => const_words(v, &mut ws),
                None => match &p.default {
                    Some(v) => const_words(v, &mut ws),
                    None => ws.resize(words(module, p.ty) as usize, 0),
                },
            }
            ws
        })
        .collect()
}

/// Buffers kept from one batch to the next, so frames are not allocated (and
/// cleared) for every batch. Keep one per thread.
#[derive(Debug, Default)]
pub struct Workspace {
    pool: Vec<Vec<u32>>,
    scratch: Vec<u32>,
}

/// Evaluates entry point `entry` for one batch: returns `words(output) * LANES` words.
/// `textures` holds the texture bound to each entry point parameter, by index.
pub fn eval_batch(
    program: &Program<'_>,
    entry: usize,
    uniforms: &[Vec<u32>],
    textures: &[Option<&Texture>],
    inputs: &Inputs,
    budget: u64,
    ws: &mut Workspace,
) -> Result<Vec<u32>, EvalError> {
    let module = program.module;
    let ep = module.entry_points.get(entry).ok_or_else(|| EvalError::NoEntry(entry.to_string()))?;
    let (pool, scratch) = (std::mem::take(&mut ws.pool), std::mem::take(&mut ws.scratch));
    let inputs = std::borrow::Cow::Borrowed(inputs);
    let mut m = Machine { program, inputs, uniforms, textures, steps: 0, budget, pool, scratch };
    let mut out = vec![0u32; words(module, program.ir[ep.function.index()].ret) as usize * LANES];
    let r = m.call(ep.function, None, &mut out, u64::MAX);
    ws.pool = m.pool;
    ws.scratch = m.scratch;
    r.map(|()| out)
}

/// Evaluates a function without parameters for one batch (used by `patina eval -e`).
pub fn eval_function(program: &Program<'_>, function: FunctionId, inputs: &Inputs) -> Result<Vec<u32>, EvalError> {
    let mut m = Machine {
        program,
        inputs: std::borrow::Cow::Borrowed(inputs),
        uniforms: &[],
        textures: &[],
        steps: 0,
        budget: STEP_BUDGET,
        pool: Vec::new(),
        scratch: Vec::new(),
    };
    let module = program.module;
    let mut out = vec![0u32; words(module, program.ir[function.index()].ret) as usize * LANES];
    m.call(function, None, &mut out, u64::MAX)?;
    Ok(out)
}

/// Formats lane `lane` of a value of type `ty` the way Patina source writes it.
pub fn format_value(module: &Module, ty: TypeId, words_: &[u32], lane: usize) -> String {
    let word = |k: usize| words_[k * LANES + lane];
    let scalar_text = |s: Scalar, w: u32| -> String {
        match s {
            Scalar::Float => format!("{:?}", f32::from_bits(w)),
            Scalar::Int => (w as i32).to_string(),
            Scalar::Uint => format!("{w}u"),
            Scalar::Bool => (w != 0).to_string(),
        }
    };
    match module.ty(ty) {
        Type::Scalar(s) => scalar_text(s, word(0)),
        Type::Vector { size, scalar } => {
            let parts: Vec<String> = (0..size as usize).map(|k| scalar_text(scalar, word(k))).collect();
            format!("{}({})", module.type_name(ty), parts.join(", "))
        }
        _ => {
            let n = words(module, ty) as usize;
            let parts: Vec<String> = (0..n).map(|k| format!("{:?}", f32::from_bits(word(k)))).collect();
            format!("{}[{}]", module.type_name(ty), parts.join(", "))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorizable division lanes agree with the scalar definitions everywhere that matters.
    #[test]
    fn division_lanes_match_integer_division() {
        let mut vals: Vec<u32> = vec![0, 1, 2, 3, 7, 9, 0x7fff_ffff, 0x8000_0000, 0x8000_0001, u32::MAX, u32::MAX - 1];
        let mut x = 0x9e37_79b9u32;
        for _ in 0..4000 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            vals.push(x);
            vals.push(x >> (x & 31));
        }
        for &a in &vals {
            for &d in vals.iter().step_by(37).chain(&[0, 1, u32::MAX, 3, 0x8000_0000]) {
                assert_eq!(sdiv_lane(a, d), int_div(a, d, true), "{a} / {d} signed");
                let srem = a.wrapping_sub(sdiv_lane(a, d).wrapping_mul(d)) & rem_mask(a, d);
                assert_eq!(srem, int_rem(a, d, true), "{a} % {d} signed");
                assert_eq!(udiv_lane(a, d), int_div(a, d, false), "{a} / {d}");
                let keep = 0u32.wrapping_sub(u32::from(d != 0));
                assert_eq!(a.wrapping_sub(udiv_lane(a, d).wrapping_mul(d)) & keep, int_rem(a, d, false), "{a} % {d}");
            }
        }
    }
}
