//! The machine that runs register programs for one batch: call frames,
//! statements under lane masks, and the general path, which evaluates an
//! instruction by looking at its expression and types.

// Lane loops index several structure-of-arrays buffers by the same lane.
#![allow(clippy::needless_range_loop)]

use super::compile::{Code, Inst};
use super::lanes::run_fast;
use super::semantics::{b, binary, clamp_index, convert, f, index_info, intrinsic, scalar_of, texture_op};
use super::{words, EvalError, Inputs, Program, LANES};
use crate::texture::Texture;
use patina_compiler::tir::{Access, BuiltinInput, Expr, FunctionId, Literal, Scalar, Type, UnaryOp};

/// Interpreter state for one batch.
pub(super) struct Machine<'p, 'm> {
    pub(super) program: &'p Program<'m>,
    /// The caller's inputs, or those a call replaced them with.
    pub(super) inputs: std::borrow::Cow<'p, Inputs>,
    /// Flattened words of each entry point parameter.
    pub(super) uniforms: &'p [Vec<u32>],
    /// The texture bound to each entry point parameter, by index.
    pub(super) textures: &'p [Option<&'p Texture>],
    pub(super) steps: u64,
    pub(super) budget: u64,
    /// Frame buffers of finished calls, reused to avoid allocating per call.
    pub(super) pool: Vec<Vec<u32>>,
    /// A reusable buffer for computing one register.
    pub(super) scratch: Vec<u32>,
}

/// One call's registers and locals.
pub(super) struct Frame {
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
pub(super) struct Regs<'a> {
    lo: &'a [u32],
    hi: &'a [u32],
    /// Start and end of the destination, in frame words times lanes.
    at: usize,
    end: usize,
}

impl<'a> Regs<'a> {
    /// Splits `words` at the destination register `dst` of `n` words.
    #[inline(always)]
    pub(super) fn split(words: &'a mut [u32], dst: u32, n: u32) -> (&'a mut [u32], Regs<'a>) {
        let (at, len) = (dst as usize * LANES, n as usize * LANES);
        let (lo, rest) = words.split_at_mut(at);
        let (out, hi) = rest.split_at_mut(len);
        (out, Regs { lo, hi, at, end: at + len })
    }

    /// The register at word offset `off`, `len` frame words long (a multiple of the lanes).
    #[inline(always)]
    pub(super) fn get(&self, off: u32, len: usize) -> &'a [u32] {
        let off = off as usize * LANES;
        if off < self.at {
            &self.lo[off..off + len]
        } else {
            &self.hi[off - self.end..off - self.end + len]
        }
    }
}

#[inline]
fn broadcast(ws: &[u32], out: &mut [u32]) {
    for (chunk, w) in out.chunks_mut(LANES).zip(ws) {
        chunk.fill(*w);
    }
}

impl Machine<'_, '_> {
    /// Calls `fid` with arguments taken from `caller`'s registers; the result
    /// is written to `out` (whose length is the result's words times lanes).
    pub(super) fn call(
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
