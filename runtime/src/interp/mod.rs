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
//!
//! **Files.** `semantics` says what every operation means, word by word: it is
//! the part to read against `docs/LANGUAGE.md`. The rest makes it fast:
//! `compile` turns each function into a register program, `machine` runs its
//! statements under lane masks and evaluates the instructions that have no
//! fast form, and `lanes` holds the lane loops of the fast forms, which repeat
//! some definitions of `semantics` and agree with them to the bit.

mod bound_lanes;
pub mod bounds;
mod compile;
mod lanes;
mod machine;
mod native;
mod semantics;
mod taps;

pub use bound_lanes::set_bound_lanes;
pub use lanes::{set_avx512, set_simd};
pub use native::set_native;

use crate::texture::Texture;
use compile::Compiled;
use machine::Machine;
use patina_compiler::tir::{self, BuiltinInput, ConstValue, FunctionId, Module, Scalar, Type, TypeId};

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

impl From<EvalError> for crate::error::Error {
    fn from(e: EvalError) -> crate::error::Error {
        match e {
            EvalError::NoEntry(_) => crate::error::Error::Request(e.to_string()),
            EvalError::StepBudget(_) => crate::error::Error::Eval(e.to_string()),
        }
    }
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
    /// Per function, per expression: the module function it was written in.
    origins: Vec<Vec<tir::FunctionId>>,
    /// Per function: the native kernel its calls run, with the steps the
    /// interpreted function would count (see [`native`]); none in the bounded mode.
    kernels: Vec<Option<(native::Kernel, u64)>>,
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
    /// The bounded mode's state and buffers, once it has run.
    bounds: Option<Box<machine::BoundState>>,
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
    let mut out = Vec::new();
    eval_batch_into(program, entry, uniforms, textures, inputs, budget, ws, &mut out)?;
    Ok(out)
}

/// [`eval_batch`] into `out` (resized to the result's words), so that a
/// render reuses one buffer for all its batches.
#[allow(clippy::too_many_arguments)]
pub fn eval_batch_into(
    program: &Program<'_>,
    entry: usize,
    uniforms: &[Vec<u32>],
    textures: &[Option<&Texture>],
    inputs: &Inputs,
    budget: u64,
    ws: &mut Workspace,
    out: &mut Vec<u32>,
) -> Result<(), EvalError> {
    let module = program.module;
    let ep = module.entry_points.get(entry).ok_or_else(|| EvalError::NoEntry(entry.to_string()))?;
    let (pool, scratch) = (std::mem::take(&mut ws.pool), std::mem::take(&mut ws.scratch));
    let inputs = std::borrow::Cow::Borrowed(inputs);
    let mut m = Machine { program, inputs, uniforms, textures, steps: 0, budget, pool, scratch, bounds: None };
    out.resize(words(module, program.ir[ep.function.index()].ret) as usize * LANES, 0);
    let r = m.call(ep.function, None, out, &mut [], u64::MAX);
    ws.pool = m.pool;
    ws.scratch = m.scratch;
    r
}

/// One batch evaluated in the bounded mode (see [`bounds`]).
#[derive(Debug, Clone)]
pub struct BoundedBatch {
    /// The result words, as [`eval_batch`] gives them.
    pub words: Vec<u32>,
    /// The bound of each result word (meaningful for float words of lanes still bounded).
    pub bounds: Vec<f32>,
    /// For each lane no longer bounded: the function and expression that made it so, and why.
    pub first: [Option<(FunctionId, tir::ExprId, bounds::Why)>; LANES],
    /// The first component of that operation's first two operands and their bounds, `[x, ex, y, ey]`.
    pub detail: [[f32; 4]; LANES],
}

/// Bounds of the built-in inputs of one batch, per component, in the order
/// of [`BuiltinInput::ALL`] (`time` has none).
pub type InputBounds = Vec<Vec<[f32; LANES]>>;

/// Evaluates entry point `entry` for one batch in the bounded mode. The
/// program should be built with [`Program::bounded`], which evaluates each expression only where it runs.
#[allow(clippy::too_many_arguments)]
pub fn eval_batch_bounded(
    program: &Program<'_>,
    entry: usize,
    uniforms: &[Vec<u32>],
    textures: &[Option<&Texture>],
    inputs: &Inputs,
    input_bounds: InputBounds,
    profile: bounds::Profile,
    budget: u64,
    ws: &mut Workspace,
) -> Result<BoundedBatch, EvalError> {
    let module = program.module;
    let ep = module.entry_points.get(entry).ok_or_else(|| EvalError::NoEntry(entry.to_string()))?;
    let mut state = match ws.bounds.take() {
        Some(mut st) => {
            st.reset(profile, input_bounds);
            st
        }
        None => Box::new(machine::BoundState::new(profile, input_bounds)),
    };
    state.trace = trace_lane(inputs);
    let mut m = Machine {
        program,
        inputs: std::borrow::Cow::Borrowed(inputs),
        uniforms,
        textures,
        steps: 0,
        budget,
        pool: std::mem::take(&mut ws.pool),
        scratch: std::mem::take(&mut ws.scratch),
        bounds: Some(state),
    };
    let n = words(module, program.ir[ep.function.index()].ret) as usize * LANES;
    let (mut out, mut out_b) = (vec![0u32; n], vec![0.0f32; n]);
    let r = m.call(ep.function, None, &mut out, &mut out_b, u64::MAX);
    ws.pool = m.pool;
    ws.scratch = m.scratch;
    let st = m.bounds;
    let (first, detail) = st.as_ref().map_or(([None; LANES], [[0.0; 4]; LANES]), |st| (st.first, st.detail));
    ws.bounds = st;
    r?;
    Ok(BoundedBatch { words: out, bounds: out_b, first, detail })
}

/// The lane of the pixel `PATINA_TRACE_PIXEL=X,Y` names (of an image of side
/// `PATINA_TRACE_SIZE`, default 64), if this batch holds it. The variables are read once.
fn trace_lane(inputs: &Inputs) -> Option<usize> {
    static PIXEL: std::sync::OnceLock<Option<(f32, f32, f32)>> = std::sync::OnceLock::new();
    let (x, y, size) = (*PIXEL.get_or_init(|| {
        let spec = std::env::var("PATINA_TRACE_PIXEL").ok()?;
        let (x, y) = spec.split_once(',')?;
        let size = std::env::var("PATINA_TRACE_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(64.0);
        Some((x.trim().parse().ok()?, y.trim().parse().ok()?, size))
    }))?;
    // uv = (pixel + 0.5) / size: the lane whose uv, scaled back, is that pixel.
    (0..LANES).find(|&l| {
        let (u, v) = (inputs.uv[0][l], inputs.uv[1][l]);
        ((u * size - 0.5) - x).abs() < 0.01 && ((v * size - 0.5) - y).abs() < 0.01
    })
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
        bounds: None,
    };
    let module = program.module;
    let mut out = vec![0u32; words(module, program.ir[function.index()].ret) as usize * LANES];
    m.call(function, None, &mut out, &mut [], u64::MAX)?;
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
