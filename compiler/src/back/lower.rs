//! Lowering the typed IR to a naga module.
//!
//! Each reachable Patina function becomes a naga function. A function that
//! reads built-in inputs (directly or through callees) takes them as extra
//! trailing arguments, in the order `uv`, `position`, `normal`, `time`, so every
//! function stays pure and a host can call it from its own shader. Each entry
//! point becomes a *callable* function named after it, taking all four inputs,
//! and a fragment entry point `fs_<name>` that derives them from the pixel and
//! the `PatinaGlobals` uniform; a vertex entry point `vs_fullscreen` draws the
//! full-screen triangle. `docs/EMBEDDING.md` states this contract.
//!
//! Semantics that the IR does not leave to the backends are made explicit here:
//! indices are clamped into range, shift amounts are masked to 0..31, and
//! integer division by a divisor that is not a known nonzero constant is
//! guarded so that `x / 0 == x`, `x % 0 == 0` and `MIN / -1 == MIN`, as WGSL
//! defines and the interpreter implements, on every backend.

use super::layout::{self, ParamBlock, Stored};
use super::names::{host_name, NameKind};
use crate::intrinsics::Intrinsic;
use crate::tir::{
    self, Access, BinaryOp, BuiltinInput, ConstValue, Expr, ExprId, Literal, LocalKind, Scalar, Stmt, Type, TypeId,
    UnaryOp,
};
use naga::{Handle, Span};
use rustc_hash::FxHashMap as HashMap;
use std::collections::BTreeSet;

/// Names and bindings of one entry point's resources.
#[derive(Clone, Debug)]
pub struct EntryResources {
    pub entry: usize,
    /// The entry point's name in the source.
    pub name: String,
    pub callable: String,
    pub fragment: String,
    pub params_struct: String,
    pub params: ParamBlock,
    /// The binding of the parameter block, if the entry point has any non-texture parameter.
    pub params_binding: Option<u32>,
    /// For each texture parameter: its index, texture binding and sampler binding.
    pub textures: Vec<(usize, u32, u32)>,
}

/// The bind group of every Patina resource.
pub const GROUP: u32 = 0;
/// The binding of `PatinaGlobals`.
pub const GLOBALS_BINDING: u32 = 0;
/// The vertex entry point that draws a full-screen triangle.
pub const VERTEX_ENTRY: &str = "vs_fullscreen";

/// Members of `PatinaGlobals`, in order, with their offsets.
pub const GLOBALS: &[(&str, u32)] = &[("size", 0), ("offset", 8), ("time", 16), ("slice", 20), ("depth", 24)];

#[derive(Debug)]
pub struct Lowered {
    pub module: naga::Module,
    pub resources: Vec<EntryResources>,
}

struct Types {
    cache: HashMap<TypeId, Handle<naga::Type>>,
}

pub(super) fn sc(s: Scalar) -> naga::Scalar {
    match s {
        Scalar::Bool => naga::Scalar::BOOL,
        Scalar::Int => naga::Scalar::I32,
        Scalar::Uint => naga::Scalar::U32,
        Scalar::Float => naga::Scalar::F32,
    }
}

fn vsize(n: u8) -> naga::VectorSize {
    match n {
        2 => naga::VectorSize::Bi,
        3 => naga::VectorSize::Tri,
        _ => naga::VectorSize::Quad,
    }
}

fn span(s: crate::span::Span) -> Span {
    Span::new(s.start, s.end)
}

struct Lowerer<'a> {
    tir: &'a tir::Module,
    out: naga::Module,
    /// The names a host calls (every entry point's function and fragment entry):
    /// arguments and locals of that name are renamed, so that naga's writers,
    /// which keep one namespace per module, never rename what the reflection names.
    visible: BTreeSet<String>,
    types: Types,
    consts: HashMap<tir::ConstId, Handle<naga::Constant>>,
    /// Private copies of constant arrays that are indexed dynamically (see [`Lowerer::const_table`]).
    const_tables: HashMap<tir::ConstId, Handle<naga::GlobalVariable>>,
    /// Packed forms of small-integer tables (see [`Lowerer::packed_table`]); `None` when one does not pack.
    packed_tables: HashMap<tir::ConstId, Option<(Handle<naga::GlobalVariable>, u32)>>,
    functions: HashMap<tir::FunctionId, Handle<naga::Function>>,
    /// Built-in inputs each function needs, directly or through callees.
    builtins: Vec<BTreeSet<BuiltinInput>>,
}

/// Where a function body finds its inputs.
struct FnEnv {
    /// Argument index of each built-in input the function receives.
    builtin_args: HashMap<BuiltinInput, u32>,
    /// For entry point bodies: how uniforms are read.
    uniforms: Option<UniformEnv>,
}

struct UniformEnv {
    params_global: Option<Handle<naga::GlobalVariable>>,
    block: ParamBlock,
    textures: HashMap<usize, Handle<naga::GlobalVariable>>,
}

struct FnBuilder<'a> {
    func: naga::Function,
    src: &'a tir::Function,
    emit_start: Option<naga::Handle<naga::Expression>>,
    /// Values of `let` locals and parameters: the expression that computed them.
    values: HashMap<tir::LocalId, Handle<naga::Expression>>,
    vars: HashMap<tir::LocalId, Handle<naga::LocalVariable>>,
    /// Per statement: tir expression to naga expression.
    memo: HashMap<ExprId, Handle<naga::Expression>>,
    /// Whether a naga expression is built from literals and constants only.
    constant: HashMap<Handle<naga::Expression>, bool>,
    blocks: Vec<naga::Block>,
}

impl FnBuilder<'_> {
    fn append(&mut self, e: naga::Expression, sp: Span) -> Handle<naga::Expression> {
        if e.needs_pre_emit() {
            self.flush();
            let h = self.func.expressions.append(e, sp);
            return h;
        }
        let h = self.func.expressions.append(e, sp);
        if self.emit_start.is_none() {
            self.emit_start = Some(h);
        }
        h
    }

    /// Closes the current run of emitted expressions with an `Emit` statement.
    fn flush(&mut self) {
        if let Some(start) = self.emit_start.take() {
            let range = self.func.expressions.range_from(start.index());
            if let Some(b) = self.blocks.last_mut() {
                b.push(naga::Statement::Emit(range), Span::UNDEFINED);
            }
        }
    }

    fn push(&mut self, s: naga::Statement, sp: Span) {
        self.flush();
        if let Some(b) = self.blocks.last_mut() {
            b.push(s, sp);
        }
    }

    /// Two components of a vector.
    fn swizzle2(
        &mut self,
        v: Handle<naga::Expression>,
        x: naga::SwizzleComponent,
        y: naga::SwizzleComponent,
        sp: Span,
    ) -> Handle<naga::Expression> {
        let pattern = [x, y, naga::SwizzleComponent::X, naga::SwizzleComponent::X];
        self.append(naga::Expression::Swizzle { size: naga::VectorSize::Bi, vector: v, pattern }, sp)
    }

    fn literal(&mut self, l: naga::Literal) -> Handle<naga::Expression> {
        self.append(naga::Expression::Literal(l), Span::UNDEFINED)
    }

    /// Whether naga expression `h` is built from literals and constants only,
    /// so that WGSL evaluates it when the shader is created.
    fn is_constant(&mut self, h: Handle<naga::Expression>) -> bool {
        if let Some(&known) = self.constant.get(&h) {
            return known;
        }
        use naga::Expression as E;
        let operands: Vec<Handle<naga::Expression>> = match &self.func.expressions[h] {
            E::Literal(_) | E::Constant(_) | E::ZeroValue(_) => Vec::new(),
            E::Compose { components, .. } => components.clone(),
            E::Splat { value, .. } => vec![*value],
            E::Swizzle { vector, .. } => vec![*vector],
            E::AccessIndex { base, .. } => vec![*base],
            E::Access { base, index } => vec![*base, *index],
            E::Unary { expr, .. } | E::As { expr, .. } => vec![*expr],
            E::Binary { left, right, .. } => vec![*left, *right],
            E::Select { condition, accept, reject } => vec![*condition, *accept, *reject],
            E::Relational { argument, .. } => vec![*argument],
            E::Math { arg, arg1, arg2, arg3, .. } => [Some(*arg), *arg1, *arg2, *arg3].into_iter().flatten().collect(),
            _ => {
                self.constant.insert(h, false);
                return false;
            }
        };
        let known = operands.into_iter().all(|o| self.is_constant(o));
        self.constant.insert(h, known);
        known
    }

    /// `h`, the lowering of the first operand of an operation on `operands`,
    /// read back from a function-local variable when every operand is
    /// constant. WGSL evaluates an operation on constants when the shader is
    /// created and refuses one whose result overflows or leaves a built-in's
    /// domain (`length(vec2(1e30))`, `clamp` of constants with low > high,
    /// `log2(-1.0)`), where Patina evaluates it when it runs, like any other;
    /// a value read from a `var` is not a constant in WGSL, so the WGSL means
    /// what the SPIR-V does.
    fn runtime_operand(
        &mut self,
        operands: &[Handle<naga::Expression>],
        h: Handle<naga::Expression>,
        ty: Handle<naga::Type>,
        sp: Span,
    ) -> Handle<naga::Expression> {
        if operands.is_empty() || !operands.iter().all(|o| self.is_constant(*o)) {
            return h;
        }
        let var = self.func.local_variables.append(naga::LocalVariable { name: None, ty, init: None }, sp);
        let pointer = self.append(naga::Expression::LocalVariable(var), sp);
        self.push(naga::Statement::Store { pointer, value: h }, sp);
        self.append(naga::Expression::Load { pointer }, sp)
    }
}

impl<'a> Lowerer<'a> {
    fn ty(&mut self, t: TypeId) -> Handle<naga::Type> {
        if let Some(&h) = self.types.cache.get(&t) {
            return h;
        }
        let inner = match self.tir.ty(t) {
            Type::Scalar(s) => naga::TypeInner::Scalar(sc(s)),
            Type::Vector { size, scalar } => naga::TypeInner::Vector { size: vsize(size), scalar: sc(scalar) },
            Type::Matrix { size } => {
                naga::TypeInner::Matrix { columns: vsize(size), rows: vsize(size), scalar: naga::Scalar::F32 }
            }
            Type::Array { base, len } => {
                let b = self.ty(base);
                let size = std::num::NonZeroU32::new(len).map_or(naga::ArraySize::Dynamic, naga::ArraySize::Constant);
                naga::TypeInner::Array { base: b, size, stride: layout::array_stride(self.tir, base) }
            }
            Type::Struct(s) => {
                let def = &self.tir.structs[s];
                let mut members = Vec::new();
                let mut offset = 0;
                for f in def.fields.clone() {
                    let (a, sz) = layout::align_size(self.tir, f.ty);
                    offset = layout::round_up(offset, a);
                    let ty = self.ty(f.ty);
                    members.push(naga::StructMember { name: Some(f.name.clone()), ty, binding: None, offset });
                    offset += sz;
                }
                let (_, size) = layout::align_size(self.tir, t);
                naga::TypeInner::Struct { members, span: size }
            }
            Type::Texture(k) => {
                let (dim, arrayed) = match k {
                    tir::TextureKind::Texture2d => (naga::ImageDimension::D2, false),
                    tir::TextureKind::Texture3d => (naga::ImageDimension::D3, false),
                    // A cube map's faces are the layers of a 2D array: see `TextureKind::TextureCube`.
                    tir::TextureKind::Texture2dArray | tir::TextureKind::TextureCube => {
                        (naga::ImageDimension::D2, true)
                    }
                };
                naga::TypeInner::Image {
                    dim,
                    arrayed,
                    class: naga::ImageClass::Sampled { kind: naga::ScalarKind::Float, multi: false },
                }
            }
        };
        let name = match self.tir.ty(t) {
            Type::Struct(s) => Some(self.unless_visible(&self.tir.structs[s].name, "struct")),
            _ => None,
        };
        let h = self.out.types.insert(naga::Type { name, inner }, Span::UNDEFINED);
        self.types.cache.insert(t, h);
        h
    }

    /// A local's or argument's name, renamed when a host calls something by it.
    fn local_name(&self, name: &str) -> String {
        self.unless_visible(name, "local")
    }

    /// `name`, or `name_<suffix>` when the writers would give it the base name
    /// of something a host calls or binds by (the namers number the later of
    /// two alike names, which would rename the host's).
    fn unless_visible(&self, name: &str, suffix: &str) -> String {
        if self.visible.contains(&host_name(name, NameKind::Function)) {
            format!("{name}_{suffix}")
        } else {
            name.to_string()
        }
    }

    fn inner_ty(&mut self, inner: naga::TypeInner) -> Handle<naga::Type> {
        self.out.types.insert(naga::Type { name: None, inner }, Span::UNDEFINED)
    }

    fn const_expr(&mut self, v: &ConstValue, ty: TypeId) -> Handle<naga::Expression> {
        let e = match v {
            ConstValue::Bool(b) => naga::Expression::Literal(naga::Literal::Bool(*b)),
            ConstValue::Int(i) => naga::Expression::Literal(naga::Literal::I32(*i)),
            ConstValue::Uint(u) => naga::Expression::Literal(naga::Literal::U32(*u)),
            ConstValue::Float(f) => naga::Expression::Literal(naga::Literal::F32(*f)),
            ConstValue::Composite(t, parts) => {
                let part_types: Vec<TypeId> = match self.tir.ty(*t) {
                    Type::Vector { scalar, .. } => vec![self.find(Type::Scalar(scalar)); parts.len()],
                    Type::Matrix { size } => vec![self.find(Type::Vector { size, scalar: Scalar::Float }); parts.len()],
                    Type::Array { base, .. } => vec![base; parts.len()],
                    Type::Struct(s) => self.tir.structs[s].fields.iter().map(|f| f.ty).collect(),
                    _ => Vec::new(),
                };
                let components = parts.iter().zip(part_types).map(|(p, pt)| self.const_expr(p, pt)).collect();
                let ty = self.ty(*t);
                naga::Expression::Compose { ty, components }
            }
        };
        let _ = ty;
        self.out.global_expressions.append(e, Span::UNDEFINED)
    }

    /// The handle of a type known to be interned in the typed IR.
    fn find(&self, t: Type) -> TypeId {
        // Lowering runs under `catch_unwind`: a breach here becomes an E9999 with this reason.
        match self.tir.types.iter().find(|(_, x)| **x == t) {
            Some((h, _)) => h,
            None => panic!("the typed IR has no type {t:?}, which the lowering needs"),
        }
    }

    fn constant(&mut self, c: tir::ConstId) -> Handle<naga::Constant> {
        if let Some(&h) = self.consts.get(&c) {
            return h;
        }
        let def = self.tir.consts[c].clone();
        let init = self.const_expr(&def.value, def.ty);
        let ty = self.ty(def.ty);
        let name = format!("{}_{}", def.module.replace("::", "_"), def.name);
        let h = self.out.constants.append(naga::Constant { name: Some(name), ty, init }, Span::UNDEFINED);
        self.consts.insert(c, h);
        h
    }

    /// A module-scope private variable initialized with constant `c`. Naga indexes
    /// arrays dynamically only through a pointer; pointing into this variable
    /// spares copying the whole table into a function local at every lookup.
    /// Nothing writes it.
    fn const_table(&mut self, c: tir::ConstId) -> Handle<naga::GlobalVariable> {
        if let Some(&g) = self.const_tables.get(&c) {
            return g;
        }
        let k = self.constant(c);
        let (ty, name) = (self.out.constants[k].ty, self.out.constants[k].name.clone());
        let init = self.out.global_expressions.append(naga::Expression::Constant(k), Span::UNDEFINED);
        let g = self.private_table(name.map(|n| format!("{n}_table")), ty, init);
        self.const_tables.insert(c, g);
        g
    }

    /// A module-scope private variable that holds a table, initialized with `init`.
    fn private_table(
        &mut self,
        name: Option<String>,
        ty: Handle<naga::Type>,
        init: Handle<naga::Expression>,
    ) -> Handle<naga::GlobalVariable> {
        let var = naga::GlobalVariable {
            name,
            space: naga::AddressSpace::Private,
            binding: None,
            ty,
            init: Some(init),
            memory_decorations: Default::default(),
        };
        self.out.global_variables.append(var, Span::UNDEFINED)
    }

    /// Lowers one function body. `env` says where inputs come from.
    fn function(
        &mut self,
        f: &tir::Function,
        name: String,
        env: &FnEnv,
        builtin_params: &[BuiltinInput],
    ) -> naga::Function {
        let mut func = naga::Function { name: Some(name), ..Default::default() };
        for &p in &f.params {
            let local = &f.locals[p];
            let ty = self.ty(local.ty);
            func.arguments.push(naga::FunctionArgument { name: Some(self.local_name(&local.name)), ty, binding: None });
        }
        for b in builtin_params {
            let ty = self.builtin_type(*b);
            func.arguments.push(naga::FunctionArgument { name: Some(self.local_name(b.name())), ty, binding: None });
        }
        let ret = self.ty(f.ret);
        func.result = Some(naga::FunctionResult { ty: ret, binding: None });
        let mut b = FnBuilder {
            func,
            src: f,
            emit_start: None,
            values: HashMap::default(),
            vars: HashMap::default(),
            memo: HashMap::default(),
            constant: HashMap::default(),
            blocks: vec![naga::Block::new()],
        };
        for (i, &p) in f.params.iter().enumerate() {
            let h = b.append(naga::Expression::FunctionArgument(i as u32), Span::UNDEFINED);
            b.values.insert(p, h);
        }
        self.block(&mut b, env, &f.body);
        // A body always returns on every path; this unreachable return satisfies every backend.
        let ends_in_return =
            b.blocks.last().is_some_and(|blk| matches!(blk.last(), Some(naga::Statement::Return { .. })));
        if !ends_in_return {
            let zero = b.append(naga::Expression::ZeroValue(ret), Span::UNDEFINED);
            b.push(naga::Statement::Return { value: Some(zero) }, Span::UNDEFINED);
        }
        b.flush();
        let mut func = b.func;
        func.body = b.blocks.pop().unwrap_or_default();
        func
    }

    fn builtin_type(&mut self, b: BuiltinInput) -> Handle<naga::Type> {
        let inner = match b.ty() {
            Type::Vector { size, scalar } => naga::TypeInner::Vector { size: vsize(size), scalar: sc(scalar) },
            Type::Scalar(s) => naga::TypeInner::Scalar(sc(s)),
            _ => naga::TypeInner::Scalar(naga::Scalar::F32),
        };
        self.inner_ty(inner)
    }

    fn block(&mut self, b: &mut FnBuilder<'_>, env: &FnEnv, blk: &tir::Block) {
        for s in &blk.stmts {
            b.memo.clear();
            self.stmt(b, env, s);
        }
    }

    fn sub_block(&mut self, b: &mut FnBuilder<'_>, env: &FnEnv, blk: &tir::Block) -> naga::Block {
        b.flush();
        b.blocks.push(naga::Block::new());
        self.block(b, env, blk);
        b.flush();
        b.blocks.pop().unwrap_or_default()
    }

    fn var(&mut self, b: &mut FnBuilder<'_>, l: tir::LocalId) -> Handle<naga::LocalVariable> {
        if let Some(&v) = b.vars.get(&l) {
            return v;
        }
        let local = &b.src.locals[l];
        let ty = self.ty(local.ty);
        let name = if local.kind == LocalKind::Temp { "if_value".to_string() } else { self.local_name(&local.name) };
        let v =
            b.func.local_variables.append(naga::LocalVariable { name: Some(name), ty, init: None }, Span::UNDEFINED);
        b.vars.insert(l, v);
        v
    }

    fn stmt(&mut self, b: &mut FnBuilder<'_>, env: &FnEnv, s: &tir::Statement) {
        let sp = span(s.span);
        match &s.kind {
            Stmt::Init { local, value } => {
                let v = self.expr(b, env, *value);
                let l = &b.src.locals[*local];
                if l.kind == LocalKind::Let {
                    b.values.insert(*local, v);
                    let pre = b.func.expressions[v].needs_pre_emit();
                    if !pre && !b.func.named_expressions.contains_key(&v) {
                        let name = self.local_name(&l.name);
                        b.func.named_expressions.insert(v, name);
                    }
                } else {
                    let var = self.var(b, *local);
                    let ptr = b.append(naga::Expression::LocalVariable(var), sp);
                    b.push(naga::Statement::Store { pointer: ptr, value: v }, sp);
                }
            }
            Stmt::Store { place, value } => {
                let v = self.expr(b, env, *value);
                let var = self.var(b, place.local);
                let mut ptr = b.append(naga::Expression::LocalVariable(var), sp);
                let mut ty = b.src.locals[place.local].ty;
                for a in &place.path {
                    match a {
                        Access::Field(i) => {
                            ptr = b.append(naga::Expression::AccessIndex { base: ptr, index: *i }, sp);
                            ty = match self.tir.ty(ty) {
                                Type::Struct(st) => self.tir.structs[st].fields[*i as usize].ty,
                                _ => ty,
                            };
                        }
                        Access::Index(i) => {
                            let (len, elem) = self.index_info(ty);
                            ptr = self.index_into(b, env, ptr, *i, len, sp);
                            ty = elem;
                        }
                        Access::Swizzle { pattern, len } => {
                            // Stores through a swizzle become one store per component.
                            for (k, &c) in pattern[..*len as usize].iter().enumerate() {
                                let dst =
                                    b.append(naga::Expression::AccessIndex { base: ptr, index: u32::from(c) }, sp);
                                let src = if *len == 1 {
                                    v
                                } else {
                                    b.append(naga::Expression::AccessIndex { base: v, index: k as u32 }, sp)
                                };
                                b.push(naga::Statement::Store { pointer: dst, value: src }, sp);
                            }
                            return;
                        }
                    }
                }
                b.push(naga::Statement::Store { pointer: ptr, value: v }, sp);
            }
            Stmt::If { cond, accept, reject } => {
                let c = self.expr(b, env, *cond);
                let accept = self.sub_block(b, env, accept);
                let reject = self.sub_block(b, env, reject);
                b.push(naga::Statement::If { condition: c, accept, reject }, sp);
            }
            Stmt::For { index, start, end, max_iterations, body } => {
                self.for_loop(b, env, *index, *start, *end, *max_iterations, body, sp)
            }
            Stmt::Break => b.push(naga::Statement::Break, sp),
            Stmt::Continue => b.push(naga::Statement::Continue, sp),
            Stmt::Return(v) => {
                let v = self.expr(b, env, *v);
                b.push(naga::Statement::Return { value: Some(v) }, sp);
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn for_loop(
        &mut self,
        b: &mut FnBuilder<'_>,
        env: &FnEnv,
        index: tir::LocalId,
        start: ExprId,
        end: ExprId,
        max_iterations: Option<u32>,
        body: &tir::Block,
        sp: Span,
    ) {
        let is_uint = self.tir.ty(b.src.locals[index].ty) == Type::Scalar(Scalar::Uint);
        let start_v = self.expr(b, env, start);
        let end_v = self.expr(b, env, end);
        b.func.named_expressions.entry(end_v).or_insert_with(|| format!("{}_end", b.src.locals[index].name));
        let var = self.var(b, index);
        let ptr = b.append(naga::Expression::LocalVariable(var), sp);
        b.push(naga::Statement::Store { pointer: ptr, value: start_v }, sp);
        // A cap counts iterations in a second variable.
        let counter = max_iterations.map(|cap| {
            let u32_ty = self.inner_ty(naga::TypeInner::Scalar(naga::Scalar::U32));
            let cv = b
                .func
                .local_variables
                .append(naga::LocalVariable { name: Some("iterations".into()), ty: u32_ty, init: None }, sp);
            let cptr = b.append(naga::Expression::LocalVariable(cv), sp);
            let zero = b.literal(naga::Literal::U32(0));
            b.push(naga::Statement::Store { pointer: cptr, value: zero }, sp);
            (cv, cap)
        });
        b.flush();
        b.blocks.push(naga::Block::new());
        // Top of the body: leave when the index reaches the end or the cap is hit.
        let iptr = b.append(naga::Expression::LocalVariable(var), sp);
        let i = b.append(naga::Expression::Load { pointer: iptr }, sp);
        let mut done =
            b.append(naga::Expression::Binary { op: naga::BinaryOperator::GreaterEqual, left: i, right: end_v }, sp);
        if let Some((cv, cap)) = counter {
            let cptr = b.append(naga::Expression::LocalVariable(cv), sp);
            let n = b.append(naga::Expression::Load { pointer: cptr }, sp);
            let cap_v = b.literal(naga::Literal::U32(cap));
            let capped = b
                .append(naga::Expression::Binary { op: naga::BinaryOperator::GreaterEqual, left: n, right: cap_v }, sp);
            done = b.append(
                naga::Expression::Binary { op: naga::BinaryOperator::LogicalOr, left: done, right: capped },
                sp,
            );
        }
        let mut brk = naga::Block::new();
        brk.push(naga::Statement::Break, sp);
        b.push(naga::Statement::If { condition: done, accept: brk, reject: naga::Block::new() }, sp);
        // The index is read through the variable inside the body.
        self.block(b, env, body);
        b.flush();
        let body_block = b.blocks.pop().unwrap_or_default();
        // Continuing: advance the index and the counter.
        b.blocks.push(naga::Block::new());
        let iptr = b.append(naga::Expression::LocalVariable(var), sp);
        let i = b.append(naga::Expression::Load { pointer: iptr }, sp);
        let one = b.literal(if is_uint { naga::Literal::U32(1) } else { naga::Literal::I32(1) });
        let next = b.append(naga::Expression::Binary { op: naga::BinaryOperator::Add, left: i, right: one }, sp);
        b.push(naga::Statement::Store { pointer: iptr, value: next }, sp);
        if let Some((cv, _)) = counter {
            let cptr = b.append(naga::Expression::LocalVariable(cv), sp);
            let n = b.append(naga::Expression::Load { pointer: cptr }, sp);
            let one = b.literal(naga::Literal::U32(1));
            let next = b.append(naga::Expression::Binary { op: naga::BinaryOperator::Add, left: n, right: one }, sp);
            b.push(naga::Statement::Store { pointer: cptr, value: next }, sp);
        }
        b.flush();
        let continuing = b.blocks.pop().unwrap_or_default();
        b.push(naga::Statement::Loop { body: body_block, continuing, break_if: None }, sp);
    }

    /// Length and element type of an indexable type.
    fn index_info(&self, ty: TypeId) -> (u32, TypeId) {
        match self.tir.ty(ty) {
            Type::Array { base, len } => (len, base),
            Type::Vector { size, scalar } => (u32::from(size), self.find(Type::Scalar(scalar))),
            Type::Matrix { size } => (u32::from(size), self.find(Type::Vector { size, scalar: Scalar::Float })),
            _ => (1, ty),
        }
    }

    /// A constant index known at compile time, if the expression is one.
    fn const_index(&self, f: &tir::Function, i: ExprId) -> Option<i64> {
        match crate::consteval::eval(self.tir, f, i).ok()? {
            ConstValue::Int(v) => Some(i64::from(v)),
            ConstValue::Uint(v) => Some(i64::from(v)),
            _ => None,
        }
    }

    /// Indexes `base` (a value or a pointer) with the index clamped into `0..len`.
    fn index_into(
        &mut self,
        b: &mut FnBuilder<'_>,
        env: &FnEnv,
        base: Handle<naga::Expression>,
        i: ExprId,
        len: u32,
        sp: Span,
    ) -> Handle<naga::Expression> {
        if let Some(k) = self.const_index(b.src, i) {
            let k = k.clamp(0, i64::from(len) - 1) as u32;
            return b.append(naga::Expression::AccessIndex { base, index: k }, sp);
        }
        let clamped = self.clamped_index(b, env, i, len, sp);
        b.append(naga::Expression::Access { base, index: clamped }, sp)
    }

    /// Index `i` clamped into `0..len`, as every backend clamps it.
    fn clamped_index(
        &mut self,
        b: &mut FnBuilder<'_>,
        env: &FnEnv,
        i: ExprId,
        len: u32,
        sp: Span,
    ) -> Handle<naga::Expression> {
        let idx = self.expr(b, env, i);
        let is_uint = self.tir.ty(b.src.expr_type(i)) == Type::Scalar(Scalar::Uint);
        if is_uint {
            let hi = b.literal(naga::Literal::U32(len - 1));
            b.append(
                naga::Expression::Math {
                    fun: naga::MathFunction::Min,
                    arg: idx,
                    arg1: Some(hi),
                    arg2: None,
                    arg3: None,
                },
                sp,
            )
        } else {
            let lo = b.literal(naga::Literal::I32(0));
            let hi = b.literal(naga::Literal::I32(len as i32 - 1));
            b.append(
                naga::Expression::Math {
                    fun: naga::MathFunction::Clamp,
                    arg: idx,
                    arg1: Some(lo),
                    arg2: Some(hi),
                    arg3: None,
                },
                sp,
            )
        }
    }

    /// A constant table of small integers (all in 0..=255, at least 64 entries)
    /// packed four to a `u32` word, and repeated entries dropped when the table
    /// is the same block of a power-of-two length over and over (Perlin's doubled
    /// permutation). Returns the private variable holding the words and the block
    /// length. GPU compilers handle a 64-word table far better than 512 ints
    /// (lavapipe compiled a shader with two Perlin calls in 0.28 s instead of 6.2 s); lookups extract the byte.
    fn packed_table(&mut self, c: tir::ConstId) -> Option<(Handle<naga::GlobalVariable>, u32)> {
        if let Some(&hit) = self.packed_tables.get(&c) {
            return hit;
        }
        let def = self.tir.consts[c].clone();
        let values: Option<Vec<u32>> = match &def.value {
            ConstValue::Composite(_, parts) if parts.len() >= 64 => parts
                .iter()
                .map(|p| match p {
                    ConstValue::Int(v) if (0..=255).contains(v) => Some(*v as u32),
                    ConstValue::Uint(v) if *v <= 255 => Some(*v),
                    _ => None,
                })
                .collect(),
            _ => None,
        };
        let result = values.map(|v| {
            let len = v.len();
            let mut period = len;
            let mut p = 1;
            while p < len {
                if len % p == 0 && (0..len).all(|i| v[i] == v[i % p]) {
                    period = p;
                    break;
                }
                p *= 2;
            }
            let words: Vec<u32> = v[..period]
                .chunks(4)
                .map(|c| c.iter().enumerate().fold(0u32, |w, (k, b)| w | (b << (8 * k))))
                .collect();
            let u32_ty = self
                .out
                .types
                .insert(naga::Type { name: None, inner: naga::TypeInner::Scalar(naga::Scalar::U32) }, Span::UNDEFINED);
            let size = naga::ArraySize::Constant(
                std::num::NonZeroU32::new(words.len() as u32).unwrap_or(std::num::NonZeroU32::MIN),
            );
            let ty = self.out.types.insert(
                naga::Type { name: None, inner: naga::TypeInner::Array { base: u32_ty, size, stride: 4 } },
                Span::UNDEFINED,
            );
            let components = words
                .iter()
                .map(|w| {
                    self.out
                        .global_expressions
                        .append(naga::Expression::Literal(naga::Literal::U32(*w)), Span::UNDEFINED)
                })
                .collect();
            let init =
                self.out.global_expressions.append(naga::Expression::Compose { ty, components }, Span::UNDEFINED);
            let name = format!("{}_{}_packed", def.module.replace("::", "_"), def.name);
            (self.private_table(Some(name), ty, init), period as u32)
        });
        self.packed_tables.insert(c, result);
        result
    }

    /// `table[i]` for a table from [`Lowerer::packed_table`]: clamp, reduce to the
    /// block, then take byte `j % 4` of word `j / 4`.
    fn packed_lookup(
        &mut self,
        b: &mut FnBuilder<'_>,
        env: &FnEnv,
        (g, period): (Handle<naga::GlobalVariable>, u32),
        (i, len): (ExprId, u32),
        signed_result: bool,
        sp: Span,
    ) -> Handle<naga::Expression> {
        let clamped = self.clamped_index(b, env, i, len, sp);
        let is_uint = self.tir.ty(b.src.expr_type(i)) == Type::Scalar(Scalar::Uint);
        let mut j = if is_uint {
            clamped
        } else {
            b.append(naga::Expression::As { expr: clamped, kind: naga::ScalarKind::Uint, convert: Some(4) }, sp)
        };
        let bin = |b: &mut FnBuilder<'_>, op, left, lit: u32| {
            let right = b.literal(naga::Literal::U32(lit));
            b.append(naga::Expression::Binary { op, left, right }, sp)
        };
        if period < len {
            j = bin(b, naga::BinaryOperator::And, j, period - 1);
        }
        let word_index = bin(b, naga::BinaryOperator::ShiftRight, j, 2);
        let byte = bin(b, naga::BinaryOperator::And, j, 3);
        let shift = bin(b, naga::BinaryOperator::ShiftLeft, byte, 3);
        let table = b.append(naga::Expression::GlobalVariable(g), sp);
        let ptr = b.append(naga::Expression::Access { base: table, index: word_index }, sp);
        let word = b.append(naga::Expression::Load { pointer: ptr }, sp);
        let shifted =
            b.append(naga::Expression::Binary { op: naga::BinaryOperator::ShiftRight, left: word, right: shift }, sp);
        let value = bin(b, naga::BinaryOperator::And, shifted, 255);
        if signed_result {
            b.append(naga::Expression::As { expr: value, kind: naga::ScalarKind::Sint, convert: Some(4) }, sp)
        } else {
            value
        }
    }

    fn expr(&mut self, b: &mut FnBuilder<'_>, env: &FnEnv, e: ExprId) -> Handle<naga::Expression> {
        if let Some(&h) = b.memo.get(&e) {
            return h;
        }
        let h = self.expr_uncached(b, env, e);
        b.memo.insert(e, h);
        h
    }

    fn splat_if_vector(
        &mut self,
        b: &mut FnBuilder<'_>,
        h: Handle<naga::Expression>,
        like: TypeId,
        sp: Span,
    ) -> Handle<naga::Expression> {
        match self.tir.ty(like) {
            Type::Vector { size, .. } => b.append(naga::Expression::Splat { size: vsize(size), value: h }, sp),
            _ => h,
        }
    }

    fn expr_uncached(&mut self, b: &mut FnBuilder<'_>, env: &FnEnv, e: ExprId) -> Handle<naga::Expression> {
        let f = b.src;
        let sp = span(f.exprs.span(e));
        let ty = f.expr_type(e);
        match &f.exprs[e] {
            Expr::Literal(l) => b.literal(match *l {
                Literal::Bool(v) => naga::Literal::Bool(v),
                Literal::Int(v) => naga::Literal::I32(v),
                Literal::Uint(v) => naga::Literal::U32(v),
                Literal::Float(v) => naga::Literal::F32(v),
            }),
            Expr::Const(c) => {
                let h = self.constant(*c);
                b.append(naga::Expression::Constant(h), sp)
            }
            Expr::ZeroValue(t) => {
                let t = self.ty(*t);
                b.append(naga::Expression::ZeroValue(t), sp)
            }
            Expr::Local(l) => {
                if let Some(&v) = b.values.get(l) {
                    return v;
                }
                let var = self.var(b, *l);
                let ptr = b.append(naga::Expression::LocalVariable(var), sp);
                b.append(naga::Expression::Load { pointer: ptr }, sp)
            }
            Expr::Uniform(i) => self.uniform(b, env, *i as usize, sp),
            Expr::Builtin(bi) => match env.builtin_args.get(bi) {
                Some(&arg) => b.append(naga::Expression::FunctionArgument(arg), sp),
                None => {
                    let t = self.builtin_type(*bi);
                    b.append(naga::Expression::ZeroValue(t), sp)
                }
            },
            Expr::Unary { op, arg } => {
                let a = self.expr(b, env, *arg);
                // The negation of a literal is a literal; of a constant expression, it may overflow.
                let a = if matches!(f.exprs[*arg], Expr::Literal(_)) {
                    a
                } else {
                    let t = self.ty(f.expr_type(*arg));
                    b.runtime_operand(&[a], a, t, sp)
                };
                let op = match op {
                    UnaryOp::Neg => naga::UnaryOperator::Negate,
                    UnaryOp::Not => naga::UnaryOperator::LogicalNot,
                    UnaryOp::BitNot => naga::UnaryOperator::BitwiseNot,
                };
                b.append(naga::Expression::Unary { op, expr: a }, sp)
            }
            Expr::Binary { op, left, right } => self.binary(b, env, *op, *left, *right, sp),
            Expr::Call { function, args, inputs } => {
                let mut arguments: Vec<Handle<naga::Expression>> = args.iter().map(|a| self.expr(b, env, *a)).collect();
                let replaced: Vec<(BuiltinInput, Handle<naga::Expression>)> =
                    inputs.iter().map(|(bi, v)| (*bi, self.expr(b, env, *v))).collect();
                let callee_builtins = self.builtins[function.index()].clone();
                for bi in callee_builtins {
                    if let Some(&(_, h)) = replaced.iter().find(|r| r.0 == bi) {
                        arguments.push(h);
                        continue;
                    }
                    let h = match env.builtin_args.get(&bi) {
                        Some(&arg) => b.append(naga::Expression::FunctionArgument(arg), sp),
                        None => {
                            let t = self.builtin_type(bi);
                            b.append(naga::Expression::ZeroValue(t), sp)
                        }
                    };
                    arguments.push(h);
                }
                let callee = self.functions[function];
                b.flush();
                let result = b.func.expressions.append(naga::Expression::CallResult(callee), sp);
                b.push(naga::Statement::Call { function: callee, arguments, result: Some(result) }, sp);
                result
            }
            Expr::Intrinsic { fun, args } => self.intrinsic(b, env, *fun, args, ty, sp),
            Expr::Compose { ty: t, components } => {
                // naga's constant evaluator folds a vector built from constant vectors into one
                // constant whose constituents are vectors, which SPIR-V forbids
                // (`OpConstantComposite` takes one constituent per component). Constant vector
                // parts are therefore given as their components.
                let flatten = matches!(self.tir.ty(*t), Type::Vector { .. });
                let mut comps = Vec::new();
                for c in components {
                    let h = self.expr(b, env, *c);
                    match self.tir.ty(f.expr_type(*c)) {
                        Type::Vector { size, .. } if flatten && b.is_constant(h) => {
                            for k in 0..u32::from(size) {
                                comps.push(b.append(naga::Expression::AccessIndex { base: h, index: k }, sp));
                            }
                        }
                        _ => comps.push(h),
                    }
                }
                let t = self.ty(*t);
                b.append(naga::Expression::Compose { ty: t, components: comps }, sp)
            }
            Expr::Splat { size, value } => {
                let v = self.expr(b, env, *value);
                b.append(naga::Expression::Splat { size: vsize(*size), value: v }, sp)
            }
            Expr::Convert { value, to } => {
                let v = self.expr(b, env, *value);
                // Only a float constant out of an integer's range fails to convert in WGSL.
                let safe = match (&f.exprs[*value], to) {
                    (Expr::Literal(tir::Literal::Float(x)), Scalar::Int) => x.abs() < 2.1e9,
                    (Expr::Literal(tir::Literal::Float(x)), Scalar::Uint) => (0.0..4.2e9).contains(x),
                    (Expr::Literal(_), _) => true,
                    _ => !matches!(self.tir.ty(f.expr_type(*value)).scalar(), Some(Scalar::Float)),
                };
                let v = if safe {
                    v
                } else {
                    let t = self.ty(f.expr_type(*value));
                    b.runtime_operand(&[v], v, t, sp)
                };
                let s = sc(*to);
                b.append(naga::Expression::As { expr: v, kind: s.kind, convert: Some(s.width) }, sp)
            }
            Expr::Swizzle { vector, pattern, len } => {
                let v = self.expr(b, env, *vector);
                if *len == 1 {
                    return b.append(naga::Expression::AccessIndex { base: v, index: u32::from(pattern[0]) }, sp);
                }
                let comp = |c: u8| match c {
                    0 => naga::SwizzleComponent::X,
                    1 => naga::SwizzleComponent::Y,
                    2 => naga::SwizzleComponent::Z,
                    _ => naga::SwizzleComponent::W,
                };
                let pat = [comp(pattern[0]), comp(pattern[1]), comp(pattern[2]), comp(pattern[3])];
                b.append(naga::Expression::Swizzle { size: vsize(*len), vector: v, pattern: pat }, sp)
            }
            Expr::Field { base, index } => {
                let v = self.expr(b, env, *base);
                b.append(naga::Expression::AccessIndex { base: v, index: *index }, sp)
            }
            Expr::Index { base, index } => {
                let base_ty = f.expr_type(*base);
                let (len, _) = self.index_info(base_ty);
                let dynamic = self.const_index(f, *index).is_none();
                // Arrays and matrices are indexed dynamically through a pointer, as naga requires.
                let through_pointer =
                    dynamic && matches!(self.tir.ty(base_ty), Type::Array { .. } | Type::Matrix { .. });
                if through_pointer {
                    if let Expr::Const(c) = &f.exprs[*base] {
                        if let Some(packed) = self.packed_table(*c) {
                            let signed = self.tir.ty(f.expr_type(e)) == Type::Scalar(Scalar::Int);
                            return self.packed_lookup(b, env, packed, (*index, len), signed, sp);
                        }
                    }
                    let ptr = match &f.exprs[*base] {
                        Expr::Local(l) if !b.values.contains_key(l) => {
                            let var = self.var(b, *l);
                            b.append(naga::Expression::LocalVariable(var), sp)
                        }
                        Expr::Const(c) => {
                            let g = self.const_table(*c);
                            b.append(naga::Expression::GlobalVariable(g), sp)
                        }
                        _ => {
                            let v = self.expr(b, env, *base);
                            let t = self.ty(base_ty);
                            let tmp = b
                                .func
                                .local_variables
                                .append(naga::LocalVariable { name: Some("indexed".into()), ty: t, init: None }, sp);
                            let ptr = b.append(naga::Expression::LocalVariable(tmp), sp);
                            b.push(naga::Statement::Store { pointer: ptr, value: v }, sp);
                            ptr
                        }
                    };
                    let elem_ptr = self.index_into(b, env, ptr, *index, len, sp);
                    return b.append(naga::Expression::Load { pointer: elem_ptr }, sp);
                }
                let v = self.expr(b, env, *base);
                self.index_into(b, env, v, *index, len, sp)
            }
        }
    }

    fn uniform(&mut self, b: &mut FnBuilder<'_>, env: &FnEnv, i: usize, sp: Span) -> Handle<naga::Expression> {
        let Some(u) = &env.uniforms else {
            return b.literal(naga::Literal::F32(0.0));
        };
        if let Some(&tex) = u.textures.get(&i) {
            return b.append(naga::Expression::GlobalVariable(tex), sp);
        }
        let Some((member, slot)) = u.block.slots.iter().enumerate().find(|(_, s)| s.param == i) else {
            return b.literal(naga::Literal::F32(0.0));
        };
        let (stored, Some(global)) = (slot.stored, u.params_global) else {
            return b.literal(naga::Literal::F32(0.0));
        };
        let g = b.append(naga::Expression::GlobalVariable(global), sp);
        let ptr = b.append(naga::Expression::AccessIndex { base: g, index: member as u32 }, sp);
        let raw = b.append(naga::Expression::Load { pointer: ptr }, sp);
        match stored {
            Stored::Plain => raw,
            Stored::BoolAsUint | Stored::BoolVecAsUvec(_) => {
                let zero = b.literal(naga::Literal::U32(0));
                let zero = match stored {
                    Stored::BoolVecAsUvec(n) => b.append(naga::Expression::Splat { size: vsize(n), value: zero }, sp),
                    _ => zero,
                };
                b.append(naga::Expression::Binary { op: naga::BinaryOperator::NotEqual, left: raw, right: zero }, sp)
            }
            Stored::Mat2AsVec4 => {
                let c0 = b.swizzle2(raw, naga::SwizzleComponent::X, naga::SwizzleComponent::Y, sp);
                let c1 = b.swizzle2(raw, naga::SwizzleComponent::Z, naga::SwizzleComponent::W, sp);
                let t = self.inner_ty(naga::TypeInner::Matrix {
                    columns: naga::VectorSize::Bi,
                    rows: naga::VectorSize::Bi,
                    scalar: naga::Scalar::F32,
                });
                b.append(naga::Expression::Compose { ty: t, components: vec![c0, c1] }, sp)
            }
        }
    }

    fn is_safe_divisor(&self, f: &tir::Function, d: ExprId) -> bool {
        match crate::consteval::eval(self.tir, f, d) {
            Ok(ConstValue::Int(v)) => v != 0 && v != -1,
            Ok(ConstValue::Uint(v)) => v != 0,
            Ok(ConstValue::Composite(_, parts)) => parts.iter().all(|p| {
                matches!(p, ConstValue::Int(v) if *v != 0 && *v != -1) || matches!(p, ConstValue::Uint(v) if *v != 0)
            }),
            _ => false,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn binary(
        &mut self,
        b: &mut FnBuilder<'_>,
        env: &FnEnv,
        op: BinaryOp,
        left: ExprId,
        right: ExprId,
        sp: Span,
    ) -> Handle<naga::Expression> {
        use naga::BinaryOperator as B;
        let f = b.src;
        let lt = f.expr_type(left);
        let l = self.expr(b, env, left);
        let r = self.expr(b, env, right);
        let lty = self.ty(lt);
        let l = b.runtime_operand(&[l, r], l, lty, sp);
        let scalar = self.tir.ty(lt).scalar();
        let nop = match op {
            BinaryOp::Add => B::Add,
            BinaryOp::Sub => B::Subtract,
            BinaryOp::Mul => B::Multiply,
            BinaryOp::Div => B::Divide,
            BinaryOp::Rem => B::Modulo,
            BinaryOp::Eq => B::Equal,
            BinaryOp::Ne => B::NotEqual,
            BinaryOp::Lt => B::Less,
            BinaryOp::Le => B::LessEqual,
            BinaryOp::Gt => B::Greater,
            BinaryOp::Ge => B::GreaterEqual,
            BinaryOp::And => B::LogicalAnd,
            BinaryOp::Or => B::LogicalOr,
            BinaryOp::BitAnd => B::And,
            BinaryOp::BitOr => B::InclusiveOr,
            BinaryOp::BitXor => B::ExclusiveOr,
            BinaryOp::Shl => B::ShiftLeft,
            BinaryOp::Shr => B::ShiftRight,
        };
        match op {
            BinaryOp::Shl | BinaryOp::Shr => {
                // The shift amount is a uint taken modulo 32; constant amounts are reduced here.
                let rt = f.expr_type(right);
                if let Ok(ConstValue::Int(k)) = crate::consteval::eval(self.tir, f, right) {
                    let amount = b.literal(naga::Literal::U32((k as u32) & 31));
                    return b.append(naga::Expression::Binary { op: nop, left: l, right: amount }, sp);
                }
                if let Ok(ConstValue::Uint(k)) = crate::consteval::eval(self.tir, f, right) {
                    let amount = b.literal(naga::Literal::U32(k & 31));
                    return b.append(naga::Expression::Binary { op: nop, left: l, right: amount }, sp);
                }
                let r = if self.tir.ty(rt).scalar() == Some(Scalar::Int) {
                    b.append(naga::Expression::As { expr: r, kind: naga::ScalarKind::Uint, convert: None }, sp)
                } else {
                    r
                };
                let mask = b.literal(naga::Literal::U32(31));
                let mask = self.splat_if_vector(b, mask, rt, sp);
                let r = b.append(naga::Expression::Binary { op: B::And, left: r, right: mask }, sp);
                b.append(naga::Expression::Binary { op: nop, left: l, right: r }, sp)
            }
            BinaryOp::Rem if scalar == Some(Scalar::Float) => {
                // Patina's (and WGSL's) float remainder, `x - y * trunc(x / y)`, written out:
                // SPIR-V's OpFRem and MSL's fmod compute the exact remainder instead.
                let q = b.append(naga::Expression::Binary { op: B::Divide, left: l, right: r }, sp);
                let t = b.append(
                    naga::Expression::Math {
                        fun: naga::MathFunction::Trunc,
                        arg: q,
                        arg1: None,
                        arg2: None,
                        arg3: None,
                    },
                    sp,
                );
                let p = b.append(naga::Expression::Binary { op: B::Multiply, left: r, right: t }, sp);
                b.append(naga::Expression::Binary { op: B::Subtract, left: l, right: p }, sp)
            }
            BinaryOp::Div | BinaryOp::Rem
                if matches!(scalar, Some(Scalar::Int | Scalar::Uint)) && !self.is_safe_divisor(f, right) =>
            {
                // WGSL's rules: x / 0 == x, x % 0 == 0, MIN / -1 == MIN, MIN % -1 == 0.
                let signed = scalar == Some(Scalar::Int);
                let zero = b.literal(if signed { naga::Literal::I32(0) } else { naga::Literal::U32(0) });
                let zero = self.splat_if_vector(b, zero, lt, sp);
                let one = b.literal(if signed { naga::Literal::I32(1) } else { naga::Literal::U32(1) });
                let one = self.splat_if_vector(b, one, lt, sp);
                let mut bad = b.append(naga::Expression::Binary { op: B::Equal, left: r, right: zero }, sp);
                if signed {
                    let min = b.literal(naga::Literal::I32(i32::MIN));
                    let min = self.splat_if_vector(b, min, lt, sp);
                    let neg1 = b.literal(naga::Literal::I32(-1));
                    let neg1 = self.splat_if_vector(b, neg1, lt, sp);
                    let is_min = b.append(naga::Expression::Binary { op: B::Equal, left: l, right: min }, sp);
                    let is_neg1 = b.append(naga::Expression::Binary { op: B::Equal, left: r, right: neg1 }, sp);
                    let both = b.append(naga::Expression::Binary { op: B::And, left: is_min, right: is_neg1 }, sp);
                    bad = b.append(naga::Expression::Binary { op: B::InclusiveOr, left: bad, right: both }, sp);
                }
                let safe = b.append(naga::Expression::Select { condition: bad, accept: one, reject: r }, sp);
                let q = b.append(naga::Expression::Binary { op: nop, left: l, right: safe }, sp);
                if op == BinaryOp::Div {
                    b.append(naga::Expression::Select { condition: bad, accept: l, reject: q }, sp)
                } else {
                    q
                }
            }
            _ => b.append(naga::Expression::Binary { op: nop, left: l, right: r }, sp),
        }
    }

    fn intrinsic(
        &mut self,
        b: &mut FnBuilder<'_>,
        env: &FnEnv,
        fun: Intrinsic,
        args: &[ExprId],
        ty: TypeId,
        sp: Span,
    ) -> Handle<naga::Expression> {
        use naga::MathFunction as M;
        let f = b.src;
        // The checker has widened scalars that apply to every component (`Pat::Each`) to vectors.
        let mut a: Vec<Handle<naga::Expression>> = args.iter().map(|x| self.expr(b, env, *x)).collect();
        let all_constant = !a.is_empty() && a.clone().into_iter().all(|h| b.is_constant(h));
        if let (Some(first), false) = (args.first(), fun.is_texture()) {
            let t = self.ty(f.expr_type(*first));
            a[0] = b.runtime_operand(&a.clone(), a[0], t, sp);
        }
        // WGSL also refuses constant edges in the wrong order, whatever the value.
        let edges = match fun {
            Intrinsic::Clamp => Some(1),
            Intrinsic::Smoothstep => Some(0),
            _ => None,
        };
        if let Some(k) = edges.filter(|_| args.len() == 3 && !all_constant) {
            let t = self.ty(f.expr_type(args[k]));
            a[k] = b.runtime_operand(&a[k..k + 2], a[k], t, sp);
        }
        let math = |b: &mut FnBuilder<'_>, fun: M, a: &[Handle<naga::Expression>]| {
            b.append(
                naga::Expression::Math {
                    fun,
                    arg: a[0],
                    arg1: a.get(1).copied(),
                    arg2: a.get(2).copied(),
                    arg3: a.get(3).copied(),
                },
                sp,
            )
        };
        let deriv = |b: &mut FnBuilder<'_>, axis: naga::DerivativeAxis, a: &[Handle<naga::Expression>]| {
            b.append(naga::Expression::Derivative { axis, ctrl: naga::DerivativeControl::Fine, expr: a[0] }, sp)
        };
        let bitcast = |b: &mut FnBuilder<'_>, kind: naga::ScalarKind, a: &[Handle<naga::Expression>]| {
            b.append(naga::Expression::As { expr: a[0], kind, convert: None }, sp)
        };
        let _ = ty;
        match fun {
            Intrinsic::Sin => math(b, M::Sin, &a),
            Intrinsic::Cos => math(b, M::Cos, &a),
            Intrinsic::Tan => math(b, M::Tan, &a),
            Intrinsic::Asin => math(b, M::Asin, &a),
            Intrinsic::Acos => math(b, M::Acos, &a),
            Intrinsic::Atan => math(b, M::Atan, &a),
            Intrinsic::Atan2 => math(b, M::Atan2, &a),
            Intrinsic::Sinh => math(b, M::Sinh, &a),
            Intrinsic::Cosh => math(b, M::Cosh, &a),
            Intrinsic::Tanh => math(b, M::Tanh, &a),
            Intrinsic::Pow => math(b, M::Pow, &a),
            Intrinsic::Exp => math(b, M::Exp, &a),
            Intrinsic::Exp2 => math(b, M::Exp2, &a),
            Intrinsic::Log => math(b, M::Log, &a),
            Intrinsic::Log2 => math(b, M::Log2, &a),
            Intrinsic::Sqrt => math(b, M::Sqrt, &a),
            Intrinsic::InverseSqrt => math(b, M::InverseSqrt, &a),
            Intrinsic::Abs => math(b, M::Abs, &a),
            Intrinsic::Sign => math(b, M::Sign, &a),
            Intrinsic::Floor => math(b, M::Floor, &a),
            Intrinsic::Ceil => math(b, M::Ceil, &a),
            Intrinsic::Round => math(b, M::Round, &a),
            Intrinsic::Fract => math(b, M::Fract, &a),
            Intrinsic::Trunc => math(b, M::Trunc, &a),
            Intrinsic::Min => math(b, M::Min, &a),
            Intrinsic::Max => math(b, M::Max, &a),
            Intrinsic::Clamp => math(b, M::Clamp, &a),
            Intrinsic::Saturate => math(b, M::Saturate, &a),
            Intrinsic::Mix => math(b, M::Mix, &a),
            Intrinsic::Step => math(b, M::Step, &a),
            Intrinsic::Smoothstep => math(b, M::SmoothStep, &a),
            Intrinsic::Fma => math(b, M::Fma, &a),
            Intrinsic::Radians => math(b, M::Radians, &a),
            Intrinsic::Degrees => math(b, M::Degrees, &a),
            Intrinsic::Length => math(b, M::Length, &a),
            Intrinsic::Distance => math(b, M::Distance, &a),
            Intrinsic::Dot => math(b, M::Dot, &a),
            Intrinsic::Cross => math(b, M::Cross, &a),
            Intrinsic::Normalize => math(b, M::Normalize, &a),
            Intrinsic::Reflect => math(b, M::Reflect, &a),
            Intrinsic::Refract => math(b, M::Refract, &a),
            Intrinsic::FaceForward => math(b, M::FaceForward, &a),
            Intrinsic::Determinant => math(b, M::Determinant, &a),
            Intrinsic::Transpose => math(b, M::Transpose, &a),
            Intrinsic::CountOneBits => math(b, M::CountOneBits, &a),
            Intrinsic::ReverseBits => math(b, M::ReverseBits, &a),
            Intrinsic::Any | Intrinsic::All => {
                if matches!(self.tir.ty(f.expr_type(args[0])), Type::Scalar(_)) {
                    return a[0];
                }
                let rf =
                    if fun == Intrinsic::Any { naga::RelationalFunction::Any } else { naga::RelationalFunction::All };
                b.append(naga::Expression::Relational { fun: rf, argument: a[0] }, sp)
            }
            Intrinsic::Select => b.append(naga::Expression::Select { condition: a[2], accept: a[1], reject: a[0] }, sp),
            Intrinsic::BitcastFloat => bitcast(b, naga::ScalarKind::Float, &a),
            Intrinsic::BitcastInt => bitcast(b, naga::ScalarKind::Sint, &a),
            Intrinsic::BitcastUint => bitcast(b, naga::ScalarKind::Uint, &a),
            Intrinsic::Dx => deriv(b, naga::DerivativeAxis::X, &a),
            Intrinsic::Dy => deriv(b, naga::DerivativeAxis::Y, &a),
            Intrinsic::Fwidth => deriv(b, naga::DerivativeAxis::Width, &a),
            Intrinsic::TexelFetch | Intrinsic::TextureSize | Intrinsic::TextureLevels | Intrinsic::TextureLayers => {
                let kind = self.tir.ty(f.expr_type(args[0]));
                let arrayed =
                    matches!(kind, Type::Texture(tir::TextureKind::Texture2dArray | tir::TextureKind::TextureCube));
                let dims = if matches!(kind, Type::Texture(tir::TextureKind::Texture3d)) {
                    naga::VectorSize::Tri
                } else {
                    naga::VectorSize::Bi
                };
                texture_access(b, fun, arrayed, dims, &a, sp)
            }
        }
    }
}

/// The texture intrinsics. Every index is clamped into range first (the level,
/// the layer, then the texel within that level), so a load never reads out of
/// bounds and every backend returns the same texel.
fn texture_access(
    b: &mut FnBuilder<'_>,
    fun: Intrinsic,
    arrayed: bool,
    vsize: naga::VectorSize,
    a: &[Handle<naga::Expression>],
    sp: Span,
) -> Handle<naga::Expression> {
    use naga::{BinaryOperator as B, Expression as E, ImageQuery, MathFunction as M};
    let image = a[0];
    let to_int =
        |b: &mut FnBuilder<'_>, e| b.append(E::As { expr: e, kind: naga::ScalarKind::Sint, convert: Some(4) }, sp);
    let levels = b.append(E::ImageQuery { image, query: ImageQuery::NumLevels }, sp);
    let levels = to_int(b, levels);
    if fun == Intrinsic::TextureLevels {
        return levels;
    }
    if fun == Intrinsic::TextureLayers {
        let layers = b.append(E::ImageQuery { image, query: ImageQuery::NumLayers }, sp);
        return to_int(b, layers);
    }
    let clamp_below = |b: &mut FnBuilder<'_>, x, count| {
        let zero = b.literal(naga::Literal::I32(0));
        let one = b.literal(naga::Literal::I32(1));
        let last = b.append(E::Binary { op: B::Subtract, left: count, right: one }, sp);
        b.append(E::Math { fun: M::Clamp, arg: x, arg1: Some(zero), arg2: Some(last), arg3: None }, sp)
    };
    let level_arg = if fun == Intrinsic::TextureSize { a[1] } else { a[a.len() - 1] };
    let level = clamp_below(b, level_arg, levels);
    // A level's size from level 0's, by the mip rule (each side halved, rounded
    // down, at least 1), rather than a size query at a per-pixel level: on
    // lavapipe that query returned wrong sizes for array textures (the
    // agreement test of `tests/cases/ok/textures.ptn` caught it).
    let size0 = b.append(E::ImageQuery { image, query: ImageQuery::Size { level: None } }, sp);
    let shift = b.append(E::As { expr: level, kind: naga::ScalarKind::Uint, convert: Some(4) }, sp);
    let shift = b.append(E::Splat { size: vsize, value: shift }, sp);
    let shifted = b.append(E::Binary { op: B::ShiftRight, left: size0, right: shift }, sp);
    let one_u = b.literal(naga::Literal::U32(1));
    let one_u = b.append(E::Splat { size: vsize, value: one_u }, sp);
    let size = b.append(E::Math { fun: M::Max, arg: shifted, arg1: Some(one_u), arg2: None, arg3: None }, sp);
    let size = to_int(b, size);
    if fun == Intrinsic::TextureSize {
        return size;
    }
    // The texel, clamped per component into 0..size.
    let texel = a[1];
    let zero = b.literal(naga::Literal::I32(0));
    let zero = b.append(E::Splat { size: vsize, value: zero }, sp);
    let one = b.literal(naga::Literal::I32(1));
    let one = b.append(E::Splat { size: vsize, value: one }, sp);
    let last = b.append(E::Binary { op: B::Subtract, left: size, right: one }, sp);
    let coordinate =
        b.append(E::Math { fun: M::Clamp, arg: texel, arg1: Some(zero), arg2: Some(last), arg3: None }, sp);
    let array_index = if arrayed {
        let layers = b.append(E::ImageQuery { image, query: ImageQuery::NumLayers }, sp);
        let layers = to_int(b, layers);
        Some(clamp_below(b, a[2], layers))
    } else {
        None
    };
    b.append(E::ImageLoad { image, coordinate, array_index, sample: None, level: Some(level) }, sp)
}

/// Functions reachable from `entries`, callees before callers.
fn reachable(tir: &tir::Module, entries: &[usize]) -> Vec<tir::FunctionId> {
    let mut order = Vec::new();
    let mut seen = vec![false; tir.functions.len()];
    let calls_in = |f: &tir::Function| -> Vec<tir::FunctionId> { f.calls().map(|(c, _)| c).collect() };
    // Iterative post-order over the (acyclic) call graph.
    for &ep in entries {
        let root = tir.entry_points[ep].function;
        let mut stack: Vec<(tir::FunctionId, Vec<tir::FunctionId>)> = Vec::new();
        stack.push((root, calls_in(&tir.functions[root])));
        seen[root.index()] = true;
        while let Some((f, pending)) = stack.last_mut() {
            if let Some(c) = pending.pop() {
                if !seen[c.index()] {
                    seen[c.index()] = true;
                    stack.push((c, calls_in(&tir.functions[c])));
                }
            } else {
                order.push(*f);
                stack.pop();
            }
        }
    }
    order
}

/// Built-in inputs each function reads, directly or through its callees.
fn builtin_uses(tir: &tir::Module) -> Vec<BTreeSet<BuiltinInput>> {
    let mut uses: Vec<BTreeSet<BuiltinInput>> = tir
        .functions
        .iter()
        .map(|(_, f)| {
            f.exprs.iter().filter_map(|(_, e)| if let Expr::Builtin(b) = e { Some(*b) } else { None }).collect()
        })
        .collect();
    loop {
        let mut changed = false;
        for (h, f) in tir.functions.iter() {
            for (callee, call) in f.calls() {
                // Inputs a call replaces come from the caller's arguments, not its own inputs.
                let replaced: Vec<BuiltinInput> = match &f.exprs[call] {
                    Expr::Call { inputs, .. } => inputs.iter().map(|i| i.0).collect(),
                    _ => Vec::new(),
                };
                let add: Vec<BuiltinInput> =
                    uses[callee.index()].iter().copied().filter(|b| !replaced.contains(b)).collect();
                for b in add {
                    changed |= uses[h.index()].insert(b);
                }
            }
        }
        if !changed {
            return uses;
        }
    }
}

/// A readable, unique naga name for a function.
fn mangle(f: &tir::Function, overloaded: bool, index: usize) -> String {
    let module = f.module.replace("::", "_");
    if overloaded {
        format!("{module}_{}_{index}", f.name)
    } else {
        format!("{module}_{}", f.name)
    }
}

/// Lowers the entry points `entries` (indices into `tir.entry_points`) and
/// everything they reach.
pub fn lower(tir: &tir::Module, entries: &[usize]) -> Lowered {
    // The names a host calls or binds by; nothing else of the module may take them.
    let names = host_names(tir);
    let visible = names
        .iter()
        .flat_map(|n| [n.callable.clone(), n.fragment.clone(), n.params_struct.clone()])
        .chain([VERTEX_ENTRY.to_string(), "PatinaGlobals".to_string()])
        .collect();
    let mut l = Lowerer {
        tir,
        out: naga::Module::default(),
        visible,
        types: Types { cache: HashMap::default() },
        consts: HashMap::default(),
        const_tables: HashMap::default(),
        packed_tables: HashMap::default(),
        functions: HashMap::default(),
        builtins: builtin_uses(tir),
    };
    let f32_ty = l.inner_ty(naga::TypeInner::Scalar(naga::Scalar::F32));
    let vec2_ty = l.inner_ty(naga::TypeInner::Vector { size: naga::VectorSize::Bi, scalar: naga::Scalar::F32 });
    let vec3_ty = l.inner_ty(naga::TypeInner::Vector { size: naga::VectorSize::Tri, scalar: naga::Scalar::F32 });
    let vec4_ty = l.inner_ty(naga::TypeInner::Vector { size: naga::VectorSize::Quad, scalar: naga::Scalar::F32 });
    let globals_ty = l.out.types.insert(
        naga::Type {
            name: Some("PatinaGlobals".into()),
            inner: naga::TypeInner::Struct {
                members: GLOBALS
                    .iter()
                    .map(|&(name, offset)| naga::StructMember {
                        name: Some(name.into()),
                        ty: if offset < 16 { vec2_ty } else { f32_ty },
                        binding: None,
                        offset,
                    })
                    .collect(),
                span: 32,
            },
        },
        Span::UNDEFINED,
    );
    let globals = l.out.global_variables.append(
        naga::GlobalVariable {
            name: Some("patina_globals".into()),
            space: naga::AddressSpace::Uniform,
            binding: Some(naga::ResourceBinding { group: GROUP, binding: GLOBALS_BINDING }),
            ty: globals_ty,
            init: None,
            memory_decorations: Default::default(),
        },
        Span::UNDEFINED,
    );

    // Overload sets decide whether names need a numeric suffix.
    let mut name_count: HashMap<(String, String), usize> = HashMap::default();
    for (_, f) in tir.functions.iter() {
        *name_count.entry((f.module.clone(), f.name.clone())).or_default() += 1;
    }
    let order = reachable(tir, entries);
    let entry_fns: BTreeSet<tir::FunctionId> = entries.iter().map(|&e| tir.entry_points[e].function).collect();
    let mut next_binding = GLOBALS_BINDING + 1;
    let mut resources = Vec::new();
    for fid in order {
        let f = &tir.functions[fid];
        if entry_fns.contains(&fid) {
            continue;
        }
        let builtin_params: Vec<BuiltinInput> = l.builtins[fid.index()].iter().copied().collect();
        let env = FnEnv {
            builtin_args: builtin_params.iter().enumerate().map(|(i, b)| (*b, (f.params.len() + i) as u32)).collect(),
            uniforms: None,
        };
        let overloaded = name_count.get(&(f.module.clone(), f.name.clone())).copied().unwrap_or(0) > 1;
        let name = l.unless_visible(&mangle(f, overloaded, fid.index()), "helper");
        let func = l.function(f, name, &env, &builtin_params);
        let h = l.out.functions.append(func, span(f.span));
        l.functions.insert(fid, h);
    }
    for &e in entries {
        let ep = &tir.entry_points[e];
        let f = &tir.functions[ep.function];
        // Resources: the parameter block, then each texture and its sampler.
        let block = layout::param_block(tir, e);
        let params_global = if block.slots.is_empty() {
            None
        } else {
            let members = block
                .slots
                .iter()
                .map(|s| {
                    let p = &ep.params[s.param];
                    let ty = match s.stored {
                        Stored::Plain => l.ty(p.ty),
                        Stored::BoolAsUint => l.inner_ty(naga::TypeInner::Scalar(naga::Scalar::U32)),
                        Stored::BoolVecAsUvec(n) => {
                            l.inner_ty(naga::TypeInner::Vector { size: vsize(n), scalar: naga::Scalar::U32 })
                        }
                        Stored::Mat2AsVec4 => vec4_ty,
                    };
                    let name = host_name(&p.name, NameKind::Field);
                    naga::StructMember { name: Some(name), ty, binding: None, offset: s.offset }
                })
                .collect();
            let ty = l.out.types.insert(
                naga::Type {
                    name: Some(names[e].params_struct.clone()),
                    inner: naga::TypeInner::Struct { members, span: block.size },
                },
                Span::UNDEFINED,
            );
            let binding = next_binding;
            next_binding += 1;
            Some((
                l.out.global_variables.append(
                    naga::GlobalVariable {
                        name: Some(format!("{}_params", ep.name)),
                        space: naga::AddressSpace::Uniform,
                        binding: Some(naga::ResourceBinding { group: GROUP, binding }),
                        ty,
                        init: None,
                        memory_decorations: Default::default(),
                    },
                    Span::UNDEFINED,
                ),
                binding,
            ))
        };
        let mut textures = HashMap::default();
        let mut texture_bindings = Vec::new();
        for (i, p) in ep.params.iter().enumerate() {
            if !matches!(tir.ty(p.ty), Type::Texture(_)) {
                continue;
            }
            let ty = l.ty(p.ty);
            let tb = next_binding;
            let g = l.out.global_variables.append(
                naga::GlobalVariable {
                    name: Some(p.name.clone()),
                    space: naga::AddressSpace::Handle,
                    binding: Some(naga::ResourceBinding { group: GROUP, binding: tb }),
                    ty,
                    init: None,
                    memory_decorations: Default::default(),
                },
                Span::UNDEFINED,
            );
            let sampler_ty = l.inner_ty(naga::TypeInner::Sampler { comparison: false });
            l.out.global_variables.append(
                naga::GlobalVariable {
                    name: Some(format!("{}_sampler", p.name)),
                    space: naga::AddressSpace::Handle,
                    binding: Some(naga::ResourceBinding { group: GROUP, binding: tb + 1 }),
                    ty: sampler_ty,
                    init: None,
                    memory_decorations: Default::default(),
                },
                Span::UNDEFINED,
            );
            next_binding += 2;
            textures.insert(i, g);
            texture_bindings.push((i, tb, tb + 1));
        }
        let all = BuiltinInput::ALL;
        let env = FnEnv {
            builtin_args: all.iter().enumerate().map(|(i, b)| (*b, i as u32)).collect(),
            uniforms: Some(UniformEnv { params_global: params_global.map(|p| p.0), block: block.clone(), textures }),
        };
        let callable = names[e].callable.clone();
        let func = l.function(f, callable.clone(), &env, &all);
        let callable_h = l.out.functions.append(func, span(f.span));
        l.functions.insert(ep.function, callable_h);
        let fragment = names[e].fragment.clone();
        let frag = fragment_entry(&mut l, globals, callable_h, ep, &fragment, (f32_ty, vec2_ty, vec3_ty, vec4_ty));
        l.out.entry_points.push(frag);
        resources.push(EntryResources {
            entry: e,
            name: ep.name.clone(),
            callable,
            fragment,
            params_struct: names[e].params_struct.clone(),
            params: block,
            params_binding: params_global.map(|p| p.1),
            textures: texture_bindings,
        });
    }
    let vs = vertex_entry(&mut l, (f32_ty, vec4_ty));
    l.out.entry_points.push(vs);
    Lowered { module: l.out, resources }
}

type BasicTypes = (Handle<naga::Type>, Handle<naga::Type>, Handle<naga::Type>, Handle<naga::Type>);

/// `fs_<name>`: derives the inputs from the pixel and `PatinaGlobals`, calls the
/// callable function and widens its result to the `vec4` render target.
fn fragment_entry(
    l: &mut Lowerer<'_>,
    globals: Handle<naga::GlobalVariable>,
    callable: Handle<naga::Function>,
    ep: &tir::EntryPoint,
    name: &str,
    t: BasicTypes,
) -> naga::EntryPoint {
    let (_, _, vec3_ty, vec4_ty) = t;
    let mut func = naga::Function { name: Some(name.to_string()), ..Default::default() };
    func.arguments.push(naga::FunctionArgument {
        name: Some("frag_coord".into()),
        ty: vec4_ty,
        binding: Some(naga::Binding::BuiltIn(naga::BuiltIn::Position { invariant: false })),
    });
    func.result = Some(naga::FunctionResult {
        ty: vec4_ty,
        binding: Some(naga::Binding::Location {
            location: 0,
            interpolation: None,
            sampling: None,
            blend_src: None,
            per_primitive: false,
        }),
    });
    let sp = Span::UNDEFINED;
    let mut exprs = naga::Arena::new();
    let mut body = naga::Block::new();
    let mut named = std::mem::take(&mut func.named_expressions);
    let emit = |exprs: &mut naga::Arena<naga::Expression>, body: &mut naga::Block, start: usize| {
        let range = exprs.range_from(start);
        body.push(naga::Statement::Emit(range), sp);
    };
    let frag = exprs.append(naga::Expression::FunctionArgument(0), sp);
    let g = exprs.append(naga::Expression::GlobalVariable(globals), sp);
    let start = exprs.len();
    let member = |exprs: &mut naga::Arena<naga::Expression>, i: u32| {
        let p = exprs.append(naga::Expression::AccessIndex { base: g, index: i }, sp);
        exprs.append(naga::Expression::Load { pointer: p }, sp)
    };
    let size = member(&mut exprs, 0);
    let offset = member(&mut exprs, 1);
    let time = member(&mut exprs, 2);
    let xy = exprs.append(
        naga::Expression::Swizzle {
            size: naga::VectorSize::Bi,
            vector: frag,
            pattern: [
                naga::SwizzleComponent::X,
                naga::SwizzleComponent::Y,
                naga::SwizzleComponent::X,
                naga::SwizzleComponent::X,
            ],
        },
        sp,
    );
    let px = exprs.append(naga::Expression::Binary { op: naga::BinaryOperator::Add, left: xy, right: offset }, sp);
    let uv = exprs.append(naga::Expression::Binary { op: naga::BinaryOperator::Divide, left: px, right: size }, sp);
    named.insert(uv, "uv".into());
    emit(&mut exprs, &mut body, start);
    let zero = exprs.append(naga::Expression::Literal(naga::Literal::F32(0.0)), sp);
    let one = exprs.append(naga::Expression::Literal(naga::Literal::F32(1.0)), sp);
    let half = exprs.append(naga::Expression::Literal(naga::Literal::F32(0.5)), sp);
    let start = exprs.len();
    let w = match ep.kind {
        crate::ast::EntryKind::Texture | crate::ast::EntryKind::Material => zero,
        crate::ast::EntryKind::Volume => {
            // The slice's centre in the unit cube.
            let slice = member(&mut exprs, 3);
            let depth = member(&mut exprs, 4);
            let s =
                exprs.append(naga::Expression::Binary { op: naga::BinaryOperator::Add, left: slice, right: half }, sp);
            exprs.append(naga::Expression::Binary { op: naga::BinaryOperator::Divide, left: s, right: depth }, sp)
        }
    };
    let position = exprs.append(naga::Expression::Compose { ty: vec3_ty, components: vec![uv, w] }, sp);
    named.insert(position, "position".into());
    emit(&mut exprs, &mut body, start);
    // The fixed frame of a flat render: the same values the interpreter's renderer uses.
    let mut arguments = Vec::new();
    for bi in BuiltinInput::ALL {
        let value = match (bi, bi.flat_value()) {
            (BuiltinInput::Uv, _) => uv,
            (BuiltinInput::Position, _) => position,
            (BuiltinInput::Time, _) => time,
            (_, Some(v)) => {
                let lit = v.map(|c| exprs.append(naga::Expression::Literal(naga::Literal::F32(c)), sp));
                let start = exprs.len();
                let h = exprs.append(naga::Expression::Compose { ty: vec3_ty, components: lit.to_vec() }, sp);
                emit(&mut exprs, &mut body, start);
                h
            }
            (_, None) => zero,
        };
        arguments.push(value);
    }
    let result = exprs.append(naga::Expression::CallResult(callable), sp);
    body.push(naga::Statement::Call { function: callable, arguments, result: Some(result) }, sp);
    let start = exprs.len();
    let out = match l.tir.ty(ep.output) {
        // A material's flat preview: its base colour (field 0) and alpha (field 1).
        Type::Struct(_) => {
            let base = exprs.append(naga::Expression::AccessIndex { base: result, index: 0 }, sp);
            let alpha = exprs.append(naga::Expression::AccessIndex { base: result, index: 1 }, sp);
            exprs.append(naga::Expression::Compose { ty: vec4_ty, components: vec![base, alpha] }, sp)
        }
        Type::Scalar(_) => {
            exprs.append(naga::Expression::Compose { ty: vec4_ty, components: vec![result, result, result, one] }, sp)
        }
        Type::Vector { size: 2, .. } => {
            exprs.append(naga::Expression::Compose { ty: vec4_ty, components: vec![result, zero, one] }, sp)
        }
        Type::Vector { size: 3, .. } => {
            exprs.append(naga::Expression::Compose { ty: vec4_ty, components: vec![result, one] }, sp)
        }
        _ => result,
    };
    if out != result {
        emit(&mut exprs, &mut body, start);
    }
    body.push(naga::Statement::Return { value: Some(out) }, sp);
    func.expressions = exprs;
    func.body = body;
    func.named_expressions = named;
    entry_point(name, naga::ShaderStage::Fragment, func)
}

/// A render-stage entry point around `function`.
fn entry_point(name: &str, stage: naga::ShaderStage, function: naga::Function) -> naga::EntryPoint {
    naga::EntryPoint {
        name: name.to_string(),
        stage,
        early_depth_test: None,
        workgroup_size: [0; 3],
        workgroup_size_overrides: None,
        function,
        mesh_info: None,
        task_payload: None,
        incoming_ray_payload: None,
    }
}

/// `vs_fullscreen`: one triangle that covers the viewport, from the vertex index alone.
fn vertex_entry(l: &mut Lowerer<'_>, t: (Handle<naga::Type>, Handle<naga::Type>)) -> naga::EntryPoint {
    let (_, vec4_ty) = t;
    let u32_ty = l.inner_ty(naga::TypeInner::Scalar(naga::Scalar::U32));
    let mut func = naga::Function { name: Some(VERTEX_ENTRY.into()), ..Default::default() };
    func.arguments.push(naga::FunctionArgument {
        name: Some("vertex_index".into()),
        ty: u32_ty,
        binding: Some(naga::Binding::BuiltIn(naga::BuiltIn::VertexIndex)),
    });
    func.result = Some(naga::FunctionResult {
        ty: vec4_ty,
        binding: Some(naga::Binding::BuiltIn(naga::BuiltIn::Position { invariant: false })),
    });
    let sp = Span::UNDEFINED;
    let mut e = naga::Arena::new();
    let i = e.append(naga::Expression::FunctionArgument(0), sp);
    let one_u = e.append(naga::Expression::Literal(naga::Literal::U32(1)), sp);
    let two_u = e.append(naga::Expression::Literal(naga::Literal::U32(2)), sp);
    let two = e.append(naga::Expression::Literal(naga::Literal::F32(2.0)), sp);
    let one = e.append(naga::Expression::Literal(naga::Literal::F32(1.0)), sp);
    let zero = e.append(naga::Expression::Literal(naga::Literal::F32(0.0)), sp);
    let start = e.len();
    // Vertices 0, 1, 2 go to (-1, 1), (3, 1), (-1, -3): x = 4 * (i & 1) - 1, y = 1 - 2 * (i & 2).
    let shifted = e.append(naga::Expression::Binary { op: naga::BinaryOperator::ShiftLeft, left: i, right: one_u }, sp);
    let xb = e.append(naga::Expression::Binary { op: naga::BinaryOperator::And, left: shifted, right: two_u }, sp);
    let yb = e.append(naga::Expression::Binary { op: naga::BinaryOperator::And, left: i, right: two_u }, sp);
    let xf = e.append(naga::Expression::As { expr: xb, kind: naga::ScalarKind::Float, convert: Some(4) }, sp);
    let yf = e.append(naga::Expression::As { expr: yb, kind: naga::ScalarKind::Float, convert: Some(4) }, sp);
    let x2 = e.append(naga::Expression::Binary { op: naga::BinaryOperator::Multiply, left: xf, right: two }, sp);
    let x = e.append(naga::Expression::Binary { op: naga::BinaryOperator::Subtract, left: x2, right: one }, sp);
    let y2 = e.append(naga::Expression::Binary { op: naga::BinaryOperator::Multiply, left: yf, right: two }, sp);
    let y = e.append(naga::Expression::Binary { op: naga::BinaryOperator::Subtract, left: one, right: y2 }, sp);
    let pos = e.append(naga::Expression::Compose { ty: vec4_ty, components: vec![x, y, zero, one] }, sp);
    let mut body = naga::Block::new();
    body.push(naga::Statement::Emit(e.range_from(start)), sp);
    body.push(naga::Statement::Return { value: Some(pos) }, sp);
    func.expressions = e;
    func.body = body;
    entry_point(VERTEX_ENTRY, naga::ShaderStage::Vertex, func)
}

/// What a host calls and binds one entry point by, spelled alike in every
/// language (see [`super::names`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HostNames {
    /// The callable function: the entry point's name.
    pub callable: String,
    /// The fragment entry point `fs_<name>`.
    pub fragment: String,
    /// The parameter block's struct `<name>Params`.
    pub params_struct: String,
}

/// The host names of every entry point of `tir`, in order. Two entry points
/// whose names the writers fold alike (`alignof` and `__alignof` both give
/// `fs_alignof`) are told apart by a number on the later one.
pub fn host_names(tir: &tir::Module) -> Vec<HostNames> {
    let mut taken: BTreeSet<String> = [VERTEX_ENTRY.to_string(), "PatinaGlobals".to_string()].into();
    let mut unique = |name: String| {
        let mut candidate = name.clone();
        let mut k = 2;
        while !taken.insert(candidate.clone()) {
            candidate = host_name(&format!("{name}_{k}"), NameKind::Function);
            k += 1;
        }
        candidate
    };
    tir.entry_points
        .iter()
        .map(|ep| HostNames {
            callable: unique(host_name(&ep.name, NameKind::Function)),
            fragment: unique(host_name(&format!("fs_{}", ep.name), NameKind::Function)),
            params_struct: unique(host_name(&format!("{}Params", ep.name), NameKind::Function)),
        })
        .collect()
}
