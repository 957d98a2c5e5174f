//! The machine that runs register programs for one batch: call frames,
//! statements under lane masks, and the general path, which evaluates an
//! instruction by looking at its expression and types.

// Lane loops index several structure-of-arrays buffers by the same lane.
#![allow(clippy::needless_range_loop)]

use super::bound_lanes::{fast_bounded, Lanes, Outcome};
use super::bounds::{self, Marks, Profile, Why};
use super::compile::{BoundPlan, Code, Fast, Inst};
use super::lanes::run_fast;
use super::semantics::{b, binary, clamp_index, convert, f, index_info, intrinsic, scalar_of, texture_op};
use super::{words, EvalError, Inputs, Program, LANES};
use crate::texture::Texture;
use patina_compiler::tir::{Access, BinaryOp, BuiltinInput, Expr, ExprId, FunctionId, Literal, Scalar, Type, UnaryOp};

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
    /// The bounded mode's state (see [`super::bounds`]); `None` in the plain mode.
    pub(super) bounds: Option<Box<BoundState>>,
}

/// Per-batch state of the bounded mode.
#[derive(Debug)]
pub(super) struct BoundState {
    pub(super) profile: Profile,
    /// The lanes the statement being run is live for: only those are marked.
    pub(super) live: u64,
    /// Lanes no longer bounded, and the first operation that made each so.
    pub(super) out: u64,
    pub(super) first: [Option<(FunctionId, ExprId, Why)>; LANES],
    /// The first operands of each lane's first cause there, and their bounds: `[x, ex, y, ey]`.
    pub(super) detail: [[f32; 4]; LANES],
    /// Bounds of each built-in input's components, in the order of `Inputs::lanes`.
    pub(super) inputs: Vec<Vec<[f32; LANES]>>,
    /// Frame bound buffers of finished calls.
    pub(super) pool: Vec<Vec<f32>>,
    /// Reused constness buffers of finished frames.
    pub(super) const_pool: Vec<Vec<bool>>,
    pub(super) scratch: Vec<f32>,
    /// The constness of the last call's result words.
    pub(super) ret_consts: Vec<bool>,
    /// A lane whose every operation is printed to standard error (`PATINA_TRACE_PIXEL`, a developer's aid).
    pub(super) trace: Option<usize>,
    /// How lane loops run.
    pub(super) lanes: Lanes,
    /// Buffers reused by every instruction: the marks and the result's constness.
    marks: Marks,
    const_buf: Vec<bool>,
}

impl BoundState {
    pub(super) fn new(profile: Profile, inputs: Vec<Vec<[f32; LANES]>>) -> BoundState {
        BoundState {
            profile,
            live: u64::MAX,
            out: 0,
            first: [None; LANES],
            detail: [[f32::NAN; 4]; LANES],
            inputs,
            pool: Vec::new(),
            const_pool: Vec::new(),
            scratch: Vec::new(),
            ret_consts: Vec::new(),
            trace: None,
            lanes: Lanes::detect(),
            marks: Marks::default(),
            const_buf: Vec::new(),
        }
    }

    /// Ready for another batch, keeping the buffers.
    pub(super) fn reset(&mut self, profile: Profile, inputs: Vec<Vec<[f32; LANES]>>) {
        self.profile = profile;
        self.live = u64::MAX;
        self.out = 0;
        self.first = [None; LANES];
        self.detail = [[f32::NAN; 4]; LANES];
        self.inputs = inputs;
        self.trace = None;
        self.lanes = Lanes::detect();
    }

    fn take(&mut self, fid: FunctionId, e: ExprId, marks: &Marks, operands: &dyn Fn(usize) -> [f32; 4]) {
        for &(m, why) in &marks.lanes {
            let fresh = m & self.live & !self.out;
            for l in 0..LANES {
                if fresh >> l & 1 == 1 {
                    self.first[l] = Some((fid, e, why));
                    self.detail[l] = operands(l);
                }
            }
            self.out |= fresh;
        }
    }
}

/// One call's registers and locals.
pub(super) struct Frame {
    words: Vec<u32>,
    /// The bound of every word, in the bounded mode (else empty).
    bounds: Vec<f32>,
    /// Per register word (not per lane), in the bounded mode: the value is a
    /// compile-time constant (made of literals and constants only), which a
    /// GPU compiler folds exactly as the interpreter computes it.
    consts: Vec<bool>,
    /// Whether a `return` has written the return slot yet.
    ret_written: bool,
    returned: u64,
    ret_slot: (u32, u32),
    loop_breaks: Vec<u64>,
}

impl Frame {
    fn slice(&self, (off, n): (u32, u32)) -> &[u32] {
        &self.words[off as usize * LANES..(off + n) as usize * LANES]
    }
    fn bound_slice(&self, (off, n): (u32, u32)) -> &[f32] {
        &self.bounds[off as usize * LANES..(off + n) as usize * LANES]
    }
    fn bound_slice_mut(&mut self, (off, n): (u32, u32)) -> &mut [f32] {
        &mut self.bounds[off as usize * LANES..(off + n) as usize * LANES]
    }
    fn bounded(&self) -> bool {
        !self.bounds.is_empty()
    }
    fn slice_mut(&mut self, (off, n): (u32, u32)) -> &mut [u32] {
        &mut self.words[off as usize * LANES..(off + n) as usize * LANES]
    }
}

/// The registers of a frame around one destination register, which is
/// borrowed mutably while the others are read.
pub(super) struct Regs<'a, T = u32> {
    lo: &'a [T],
    hi: &'a [T],
    /// Start and end of the destination, in frame words times lanes.
    at: usize,
    end: usize,
}

impl<'a, T> Regs<'a, T> {
    /// Splits `words` at the destination register `dst` of `n` words.
    #[inline(always)]
    pub(super) fn split(words: &'a mut [T], dst: u32, n: u32) -> (&'a mut [T], Regs<'a, T>) {
        let (at, len) = (dst as usize * LANES, n as usize * LANES);
        let (lo, rest) = words.split_at_mut(at);
        let (out, hi) = rest.split_at_mut(len);
        (out, Regs { lo, hi, at, end: at + len })
    }

    /// The register at word offset `off`, `len` frame words long (a multiple of the lanes).
    #[inline(always)]
    pub(super) fn get(&self, off: u32, len: usize) -> &'a [T] {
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
        out_bounds: &mut [f32],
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
        // Bounds and constness, like the registers, are written before they are read.
        let (bounds, consts) = match self.bounds.as_mut() {
            Some(st) => {
                let mut b = st.pool.pop().unwrap_or_default();
                if b.len() < need {
                    b.resize(need, 0.0);
                }
                let mut c = st.const_pool.pop().unwrap_or_default();
                c.clear();
                c.resize(comp.total_words + ret_words as usize, false);
                (b, c)
            }
            None => (Vec::new(), Vec::new()),
        };
        let mut frame = Frame {
            words: buf,
            bounds,
            consts,
            ret_written: false,
            returned: 0,
            ret_slot: (comp.total_words as u32, ret_words),
            loop_breaks: Vec::new(),
        };
        if let Some((caller, slots)) = caller {
            for (p, slot) in func.params.iter().zip(slots) {
                let dst = comp.local_slot[p.index()];
                frame.slice_mut(dst).copy_from_slice(caller.slice(*slot));
                if frame.bounded() {
                    frame.bound_slice_mut(dst).copy_from_slice(caller.bound_slice(*slot));
                    let (d, sl) = (dst.0 as usize, slot.0 as usize);
                    frame.consts[d..d + dst.1 as usize].copy_from_slice(&caller.consts[sl..sl + dst.1 as usize]);
                }
            }
        }
        if let Some(st) = self.bounds.as_mut() {
            st.live = mask;
        }
        let result =
            self.run(fid, &mut frame, &comp.prologue).and_then(|()| self.block(fid, &comp.body, &mut frame, mask));
        out.copy_from_slice(frame.slice(frame.ret_slot));
        if frame.bounded() {
            out_bounds.copy_from_slice(frame.bound_slice(frame.ret_slot));
            let (r, n) = (frame.ret_slot.0 as usize, frame.ret_slot.1 as usize);
            if let Some(st) = self.bounds.as_mut() {
                st.ret_consts.clear();
                st.ret_consts.extend(frame.consts[r..r + n].iter().map(|c| *c && frame.ret_written));
            }
        }
        self.pool.push(frame.words);
        if let Some(st) = self.bounds.as_mut() {
            st.pool.push(frame.bounds);
            st.const_pool.push(frame.consts);
        }
        result.map(|_| ())
    }

    fn run(&mut self, fid: FunctionId, frame: &mut Frame, code: &[Inst]) -> Result<(), EvalError> {
        self.steps += code.len() as u64;
        if self.steps > self.budget {
            return Err(EvalError::StepBudget(self.budget));
        }
        if frame.bounded() {
            // One instruction at a time, each followed by its bounds (a later one of a
            // run may reuse an operand's register); values still take the fast loops.
            for inst in code {
                if inst.fast_run == 0 {
                    self.general(fid, frame, inst)?;
                } else {
                    self.fast_bounded(fid, frame, inst);
                }
            }
            return Ok(());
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
                d[l] = if mask >> l & 1 == 1 { s[l] } else { d[l] };
            }
        }
    }

    /// Moves the constness of register `src` to `dst`: replacing it, or (for a
    /// store under a mask, where other lanes keep theirs) combining both.
    fn move_consts(frame: &mut Frame, src: (u32, u32), dst: (u32, u32), replace: bool) {
        for k in 0..src.1.min(dst.1) as usize {
            let c = frame.consts[src.0 as usize + k];
            let d = &mut frame.consts[dst.0 as usize + k];
            *d = if replace { c } else { *d && c };
        }
    }

    fn masked_copy_bounds(dst: &mut [f32], src: &[f32], mask: u64) {
        if mask == u64::MAX {
            dst.copy_from_slice(src);
            return;
        }
        for (d, s) in dst.chunks_mut(LANES).zip(src.chunks(LANES)) {
            for l in 0..LANES {
                d[l] = if mask >> l & 1 == 1 { s[l] } else { d[l] };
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
        if let Some(st) = self.bounds.as_mut() {
            st.live = mask & !frame.returned;
        }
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
                    if frame.bounded() {
                        frame.bounds.copy_within(src..src + value.1 as usize * LANES, dst);
                        Self::move_consts(frame, *value, comp.local_slot[local.index()], true);
                    }
                } else {
                    let src = frame.slice(*value).to_vec();
                    Self::masked_copy(frame.slice_mut(dst), &src, mask);
                    if frame.bounded() {
                        let src = frame.bound_slice(*value).to_vec();
                        Self::masked_copy_bounds(frame.bound_slice_mut(dst), &src, mask);
                        Self::move_consts(frame, *value, dst, false);
                    }
                }
                Ok(mask)
            }
            Code::Store { place, value, indices, code } => {
                self.run(fid, frame, code)?;
                let (base_off, _) = comp.local_slot[place.local.index()];
                if place.path.is_empty() && mask == u64::MAX {
                    let (src, dst) = ((value.0 as usize * LANES), base_off as usize * LANES);
                    frame.words.copy_within(src..src + value.1 as usize * LANES, dst);
                    if frame.bounded() {
                        frame.bounds.copy_within(src..src + value.1 as usize * LANES, dst);
                        Self::move_consts(frame, *value, comp.local_slot[place.local.index()], true);
                    }
                    return Ok(mask);
                }
                let src = frame.slice(*value).to_vec();
                let src_b = if frame.bounded() { frame.bound_slice(*value).to_vec() } else { Vec::new() };
                if frame.bounded() {
                    // A partial store keeps the local constant only if the stored value is.
                    let src_const = frame.consts[value.0 as usize..(value.0 + value.1) as usize].iter().all(|c| *c);
                    let (b, n) = comp.local_slot[place.local.index()];
                    frame.consts[b as usize..(b + n) as usize].iter_mut().for_each(|c| *c &= src_const);
                }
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
                                        if !src_b.is_empty() {
                                            frame.bounds[w * LANES + l] = src_b[k * LANES + l];
                                        }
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
                            if !src_b.is_empty() {
                                frame.bounds[dst * LANES + l] = src_b[w * LANES + l];
                            }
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
                if frame.bounded() {
                    let src = frame.bound_slice(*value).to_vec();
                    Self::masked_copy_bounds(frame.bound_slice_mut(slot), &src, live);
                    let first = !frame.ret_written;
                    Self::move_consts(frame, *value, slot, first);
                    frame.ret_written = true;
                }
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
        // A call with a native kernel (in the plain mode) runs it on the argument registers.
        if let Expr::Call { function, args, .. } = &func.exprs[e] {
            let mut argv: [&[u32]; 8] = [&[]; 8];
            let n = args.len().min(8);
            let kernel = self.program.kernel(function.index()).filter(|_| !frame.bounded()).filter(|(k, _)| {
                for (a, slot) in argv.iter_mut().zip(&ops[..n]) {
                    *a = frame.slice(*slot);
                }
                k.takes(&argv[..n])
            });
            if let Some((kernel, steps)) = kernel {
                self.steps += steps;
                let mut out = std::mem::take(&mut self.scratch);
                out.resize(inst.words as usize * LANES, 0);
                kernel.run(&argv[..n], self.textures, &mut out);
                frame.slice_mut((inst.dst, inst.words)).copy_from_slice(&out);
                self.scratch = out;
                return Ok(());
            }
        }
        // A call needs the whole caller frame for its arguments: it goes through a scratch buffer.
        if let Expr::Call { function, args, inputs } = &func.exprs[e] {
            let n = inst.words as usize * LANES;
            let mut out = std::mem::take(&mut self.scratch);
            out.resize(n, 0);
            let bounded = frame.bounded();
            let mut out_b = match self.bounds.as_mut() {
                Some(st) if bounded => std::mem::take(&mut st.scratch),
                _ => Vec::new(),
            };
            out_b.resize(if bounded { n } else { 0 }, 0.0);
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
            // The bounds of replaced inputs, likewise.
            let saved_bounds = match self.bounds.as_mut() {
                Some(st) if bounded && !inputs.is_empty() => {
                    let mut replaced = st.inputs.clone();
                    for ((bi, _), slot) in inputs.iter().zip(&ops[args.len()..]) {
                        let b = frame.bound_slice(*slot);
                        if let Some(parts) = replaced.get_mut(input_index(*bi)) {
                            for (w, part) in parts.iter_mut().enumerate() {
                                part.copy_from_slice(&b[w * LANES..(w + 1) * LANES]);
                            }
                        }
                    }
                    Some(std::mem::replace(&mut st.inputs, replaced))
                }
                _ => None,
            };
            // In the bounded mode a call runs for the live lanes only, so that lanes
            // which do not take this path are not marked by it.
            let call_mask = match self.bounds.as_ref() {
                Some(st) if bounded => st.live,
                _ => u64::MAX,
            };
            let r = self.call(*function, Some((frame, ops)), &mut out[..n], &mut out_b[..], call_mask);
            if let Some(saved) = saved {
                self.inputs = saved;
            }
            if let (Some(saved), Some(st)) = (saved_bounds, self.bounds.as_mut()) {
                st.inputs = saved;
            }
            if let Some(st) = self.bounds.as_mut() {
                st.live = call_mask;
            }
            frame.slice_mut((inst.dst, inst.words)).copy_from_slice(&out[..n]);
            if bounded {
                frame.bound_slice_mut((inst.dst, inst.words)).copy_from_slice(&out_b[..n]);
                if let Some(st) = self.bounds.as_mut() {
                    st.scratch = out_b;
                    let d = inst.dst as usize;
                    for (k, c) in st.ret_consts.iter().enumerate().take(inst.words as usize) {
                        frame.consts[d + k] = *c;
                    }
                }
            }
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
            Expr::Compose { components, .. } => compose((0..components.len()).map(op), out),
            Expr::Splat { .. } => splat(op(0), out),
            Expr::Convert { value, to } => {
                let from = scalar_of(module, func.expr_type(*value));
                for (o, &x) in out.iter_mut().zip(op(0)) {
                    *o = convert(x, from, *to);
                }
            }
            Expr::Swizzle { pattern, len, .. } => swizzle(op(0), &pattern[..*len as usize], out),
            Expr::Field { base, index } => field(module, func.expr_type(*base), *index, op(0), out),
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
                } else {
                    gather(op(0), idx, signed, len, ew, out);
                }
            }
        }
        if frame.bounded() {
            self.bound(fid, frame, inst);
        }
        Ok(())
    }
}

/// The parts of a composite, one after another, into `out`: for values and for their bounds alike.
fn compose<'s, T: Copy + 's>(parts: impl Iterator<Item = &'s [T]>, out: &mut [T]) {
    let mut at = 0;
    for src in parts {
        out[at..at + src.len()].copy_from_slice(src);
        at += src.len();
    }
}

/// A scalar's words repeated into every component of `out`: for values and for their bounds alike.
fn splat<T: Copy>(src: &[T], out: &mut [T]) {
    for chunk in out.chunks_mut(LANES) {
        chunk.copy_from_slice(src);
    }
}

/// Element `idx` (clamped into `0..len`, per lane) of `ew` words each from array `src`, into
/// `out`: for values and for their bounds alike.
fn gather<T: Copy>(src: &[T], idx: &[u32], signed: bool, len: u32, ew: usize, out: &mut [T]) {
    for l in 0..LANES {
        let k = clamp_index(idx[l], signed, len) as usize;
        for w in 0..ew {
            out[w * LANES + l] = src[(k * ew + w) * LANES + l];
        }
    }
}

/// A swizzle's components of `src`, into `out`: for values and for their bounds alike.
fn swizzle<T: Copy>(src: &[T], pattern: &[u8], out: &mut [T]) {
    for (k, &c) in pattern.iter().enumerate() {
        let c = c as usize;
        out[k * LANES..(k + 1) * LANES].copy_from_slice(&src[c * LANES..(c + 1) * LANES]);
    }
}

/// Field `index` of a value of struct type `ty` in `src`, into `out`: for values and for their bounds alike.
fn field<T: Copy>(
    module: &patina_compiler::tir::Module,
    ty: patina_compiler::tir::TypeId,
    index: u32,
    src: &[T],
    out: &mut [T],
) {
    if let Type::Struct(s) = module.ty(ty) {
        let skip: u32 = module.structs[s].fields[..index as usize].iter().map(|fd| words(module, fd.ty)).sum();
        let n = out.len();
        out.copy_from_slice(&src[skip as usize * LANES..skip as usize * LANES + n]);
    }
}

/// The index of a built-in input in [`BoundState::inputs`].
pub(super) fn input_index(b: BuiltinInput) -> usize {
    BuiltinInput::ALL.iter().position(|x| *x == b).unwrap_or(0)
}

impl Machine<'_, '_> {
    /// A fast instruction in the bounded mode: its value, then its bounds.
    #[inline]
    fn fast_bounded(&mut self, fid: FunctionId, frame: &mut Frame, inst: &Inst) {
        let comp = &self.program.functions[fid.index()];
        let Some(st) = self.bounds.as_mut() else {
            run_fast(&self.program.consts, &mut frame.words, std::slice::from_ref(inst));
            return;
        };
        let plan = if st.trace.is_some() { BoundPlan::General } else { comp.plans[inst.expr.index()] };
        if let BoundPlan::Lanes { .. } | BoundPlan::Move = plan {
            let finite = matches!(plan, BoundPlan::Lanes { finite: true });
            // Lanes already out of the bounded state need no checks.
            let (live, profile) = (st.live & !st.out, st.profile);
            let outcome = fast_bounded(
                st.lanes,
                &self.program.consts,
                &mut frame.words,
                &mut frame.bounds,
                inst,
                live,
                finite,
                profile,
            );
            if outcome == Outcome::Done {
                let (d, n) = (inst.dst as usize, inst.words as usize);
                let c = &mut frame.consts;
                match inst.fast {
                    Fast::Swizzle(src, pattern, len) => {
                        for (k, &p) in pattern[..len as usize].iter().enumerate() {
                            c[d + k] = c[src as usize + p as usize];
                        }
                    }
                    Fast::Compose2(a, b) => [c[d], c[d + 1]] = [c[a as usize], c[b as usize]],
                    Fast::Compose3(a, b, x) => {
                        [c[d], c[d + 1], c[d + 2]] = [c[a as usize], c[b as usize], c[x as usize]];
                    }
                    Fast::Compose4(a, b, x, y) => {
                        [c[d], c[d + 1], c[d + 2], c[d + 3]] =
                            [c[a as usize], c[b as usize], c[x as usize], c[y as usize]];
                    }
                    _ => {
                        // Computed from constants alone, as the general rule below decides.
                        let all = comp.operands[inst.ops.0 as usize..(inst.ops.0 + inst.ops.1) as usize].iter().all(
                            |&(o, len)| c.get(o as usize..(o + len) as usize).is_none_or(|c| c.iter().all(|c| *c)),
                        );
                        c[d..d + n].fill(all);
                    }
                }
            } else {
                self.bound_general(fid, frame, inst);
            }
            return;
        }
        run_fast(&self.program.consts, &mut frame.words, std::slice::from_ref(inst));
        if !Self::bound_exact(comp, frame, inst, plan) {
            self.bound_general(fid, frame, inst);
        }
    }

    /// The bounds and constness of an exact value; false for another plan.
    #[inline]
    fn bound_exact(comp: &super::compile::Compiled, frame: &mut Frame, inst: &Inst, plan: BoundPlan) -> bool {
        if let BoundPlan::Constant | BoundPlan::Uniform | BoundPlan::Exact = plan {
            // Exact values: no bound, and constant as the general rule below decides.
            let (d, n) = (inst.dst as usize, inst.words as usize);
            frame.bounds[d * LANES..(d + n) * LANES].fill(0.0);
            let c = plan == BoundPlan::Constant
                || plan == BoundPlan::Exact
                    && comp.operands[inst.ops.0 as usize..(inst.ops.0 + inst.ops.1) as usize].iter().all(
                        |&(o, len)| {
                            frame.consts.get(o as usize..(o + len) as usize).is_none_or(|c| c.iter().all(|c| *c))
                        },
                    );
            frame.consts[d..d + n].fill(c);
            return true;
        }
        false
    }

    /// The bounds of instruction `inst`'s result, from its operands' bounds, in
    /// the bounded mode; marks the lanes it takes out of the bounded state.
    fn bound(&mut self, fid: FunctionId, frame: &mut Frame, inst: &Inst) {
        let comp = &self.program.functions[fid.index()];
        let Some(st) = self.bounds.as_ref() else { return };
        let plan = if st.trace.is_some() { BoundPlan::General } else { comp.plans[inst.expr.index()] };
        if !Self::bound_exact(comp, frame, inst, plan) {
            self.bound_general(fid, frame, inst);
        }
    }

    /// The general rules of [`Machine::bound`].
    #[inline(never)]
    fn bound_general(&mut self, fid: FunctionId, frame: &mut Frame, inst: &Inst) {
        let module = self.program.module;
        let func = &self.program.ir[fid.index()];
        let comp = &self.program.functions[fid.index()];
        let Some(st) = self.bounds.as_mut() else { return };
        let e = inst.expr;
        let ty = func.expr_type(e);
        let ops = &comp.operands[inst.ops.0 as usize..(inst.ops.0 + inst.ops.1) as usize];
        let fw = &frame.words;
        let (ob, regs) = Regs::split(&mut frame.bounds, inst.dst, inst.words);
        let out = &fw[inst.dst as usize * LANES..(inst.dst + inst.words) as usize * LANES];
        let op = |k: usize| &fw[ops[k].0 as usize * LANES..(ops[k].0 + ops[k].1) as usize * LANES];
        let opb = |k: usize| regs.get(ops[k].0, ops[k].1 as usize * LANES);
        let live = st.live;
        let mut marks = std::mem::take(&mut st.marks);
        marks.lanes.clear();
        marks.skip.clear();
        // An operation that computes a value (rather than moving or reading one).
        let computed = matches!(
            func.exprs[e],
            Expr::Unary { .. } | Expr::Binary { .. } | Expr::Intrinsic { .. } | Expr::Convert { .. }
        );
        {
            // Per result word: are all operands' words there constants? (Component-wise
            // operations read word w of each operand; the others read them all.)
            let n = inst.words as usize;
            let const_at = |k: usize, w: usize| -> bool {
                let (o, len) = (ops[k].0 as usize, ops[k].1 as usize);
                let idx = if len == n { o + w } else { usize::MAX };
                match frame.consts.get(o..o + len) {
                    None => true,
                    Some(all) if idx == usize::MAX => all.iter().all(|c| *c),
                    Some(_) => frame.consts[idx],
                }
            };
            let texture = matches!(&func.exprs[e], Expr::Intrinsic { fun, .. } if fun.is_texture());
            if computed && !texture && !ops.is_empty() {
                marks.skip.extend((0..n).map(|w| (0..ops.len()).all(|k| const_at(k, w))));
            }
        }
        let is_float = |t| scalar_of(module, t) == Scalar::Float;
        match &func.exprs[e] {
            Expr::Literal(_) | Expr::Const(_) | Expr::ZeroValue(_) | Expr::Uniform(_) | Expr::Call { .. } => {
                if !matches!(func.exprs[e], Expr::Call { .. }) {
                    ob.fill(0.0);
                }
            }
            Expr::Local(l) => ob.copy_from_slice(regs.get(comp.local_slot[l.index()].0, ob.len())),
            Expr::Builtin(bi) => match st.inputs.get(input_index(*bi)) {
                Some(parts) if *bi != BuiltinInput::Time => {
                    for (w, part) in parts.iter().enumerate().take(inst.words as usize) {
                        ob[w * LANES..(w + 1) * LANES].copy_from_slice(part);
                    }
                }
                _ => ob.fill(0.0),
            },
            Expr::Unary { op: uop, .. } => {
                if *uop == UnaryOp::Neg && is_float(ty) {
                    ob.copy_from_slice(opb(0));
                } else {
                    ob.fill(0.0);
                }
            }
            Expr::Binary { op: bop, left, right } => {
                let (lt, rt) = (func.expr_type(*left), func.expr_type(*right));
                if !is_float(lt) {
                    ob.fill(0.0);
                } else {
                    let (profile, lr) = (st.profile, ((op(0), opb(0)), (op(1), opb(1))));
                    binary_bounds(module, *bop, (lt, rt), lr, out, ob, profile, live, &mut marks);
                }
            }
            Expr::Intrinsic { fun, .. } if fun.is_texture() => {
                ob.fill(0.0);
                // A GPU decodes block-compressed texels itself, within a step of the encoding.
                if *fun == patina_compiler::intrinsics::Intrinsic::TexelFetch {
                    let which = op(0);
                    for l in 0..LANES {
                        let tex = self.textures.get(which[l] as usize).copied().flatten();
                        if let Some(blocks) = tex.and_then(|t| t.blocks.as_ref()) {
                            for c in 0..inst.words as usize {
                                let v = f32::from_bits(out[c * LANES + l]);
                                ob[c * LANES + l] = bounds::bc_texel_bound(v, blocks.srgb && c < 3);
                            }
                        }
                    }
                }
            }
            Expr::Intrinsic { fun, args } => {
                let t0 = func.expr_type(args[0]);
                if !is_float(t0) && !matches!(fun, patina_compiler::intrinsics::Intrinsic::Select) {
                    // Integer, boolean and bit operations are exact; a bitcast to float may give a NaN.
                    ob.fill(0.0);
                } else {
                    let n = args.len().min(3);
                    let mut a: [&[u32]; 3] = [&[]; 3];
                    let mut ab: [&[f32]; 3] = [&[]; 3];
                    for k in 0..n {
                        a[k] = op(k);
                        ab[k] = opb(k);
                    }
                    let comps = words(module, t0) as usize;
                    bounds::intrinsic(*fun, comps, &a[..n], &ab[..n], out, ob, st.profile, live, &mut marks);
                }
            }
            Expr::Compose { components, .. } => compose((0..components.len()).map(opb), ob),
            Expr::Splat { .. } => splat(opb(0), ob),
            Expr::Convert { value, to } => {
                let from = scalar_of(module, func.expr_type(*value));
                let (x, xb) = (op(0), opb(0));
                ob.fill(0.0);
                if from == Scalar::Float {
                    for i in 0..out.len() {
                        let (v, b) = (f32::from_bits(x[i]), xb[i]);
                        let lane = i % LANES;
                        let why = match to {
                            Scalar::Float => {
                                ob[i] = b;
                                None
                            }
                            _ if v.is_nan() => Some(Why::NanToInt),
                            Scalar::Bool if b > 0.0 && v.abs() <= b => Some(Why::Comparison),
                            Scalar::Int | Scalar::Uint
                                if b > 0.0 && (v.trunc() != (v + b).trunc() || v.trunc() != (v - b).trunc()) =>
                            {
                                Some(Why::Conversion)
                            }
                            _ => None,
                        };
                        if let Some(why) = why {
                            if live >> lane & 1 == 1 {
                                marks.mark(i, why);
                            }
                        }
                    }
                }
            }
            Expr::Swizzle { pattern, len, .. } => swizzle(opb(0), &pattern[..*len as usize], ob),
            Expr::Field { base, index } => field(module, func.expr_type(*base), *index, opb(0), ob),
            Expr::Index { base, index } => {
                let bt = func.expr_type(*base);
                let (len, elem) = index_info(module, bt);
                let ew = words(module, elem) as usize;
                let idx = op(1);
                let signed = scalar_of(module, func.expr_type(*index)) == Scalar::Int;
                if let Expr::Const(_) = &func.exprs[*base] {
                    ob.fill(0.0);
                } else {
                    gather(opb(0), idx, signed, len, ew, ob);
                }
            }
        }
        // Constness: literals and constants are; anything computed from constants alone is,
        // and a GPU compiler folds it as the interpreter computes it (correctly rounded, or
        // for the functions WGSL does not round correctly, within a ULP of each other's libm).
        // An operand without a register (a constant table read in place) is constant.
        let all_const = |k: usize| {
            let (o, len) = (ops[k].0 as usize, ops[k].1 as usize);
            frame.consts.get(o..o + len).is_none_or(|c| c.iter().all(|c| *c))
        };
        let n = inst.words as usize;
        let mut result_consts = std::mem::take(&mut st.const_buf);
        result_consts.clear();
        match &func.exprs[e] {
            Expr::Literal(_) | Expr::Const(_) | Expr::ZeroValue(_) => result_consts.resize(n, true),
            Expr::Uniform(_) | Expr::Builtin(_) | Expr::Call { .. } => result_consts.resize(n, false),
            Expr::Intrinsic { fun, .. } if fun.is_texture() => result_consts.resize(n, false),
            Expr::Local(l) => {
                let (o, _) = comp.local_slot[l.index()];
                result_consts.extend_from_slice(&frame.consts[o as usize..o as usize + n]);
            }
            Expr::Swizzle { pattern, len, .. } => result_consts.extend(
                pattern[..*len as usize]
                    .iter()
                    .map(|c| frame.consts.get(ops[0].0 as usize + *c as usize).copied().unwrap_or(true)),
            ),
            Expr::Compose { .. } => {
                for k in 0..ops.len() {
                    let (o, len) = (ops[k].0 as usize, ops[k].1 as usize);
                    match frame.consts.get(o..o + len) {
                        Some(c) => result_consts.extend_from_slice(c),
                        None => result_consts.resize(result_consts.len() + len, true),
                    }
                }
            }
            Expr::Splat { .. } => result_consts.resize(n, all_const(0)),
            Expr::Field { base, index } => match module.ty(func.expr_type(*base)) {
                Type::Struct(s) => {
                    let skip: u32 =
                        module.structs[s].fields[..*index as usize].iter().map(|fd| words(module, fd.ty)).sum();
                    let o = ops[0].0 as usize + skip as usize;
                    match frame.consts.get(o..o + n) {
                        Some(c) => result_consts.extend_from_slice(c),
                        None => result_consts.resize(n, true),
                    }
                }
                _ => result_consts.resize(n, false),
            },
            _ => result_consts.resize(n, (0..ops.len()).all(all_const)),
        }
        // A NaN or infinity that arises is indeterminate on a GPU (the Finite Math Assumption).
        // Computed float values only: a struct may hold integer bits that look like NaN.
        let float_value = matches!(
            module.ty(ty),
            Type::Scalar(Scalar::Float) | Type::Vector { scalar: Scalar::Float, .. } | Type::Matrix { .. }
        );
        if float_value && computed {
            for (i, w) in out.iter().enumerate() {
                let lane = i % LANES;
                if !f32::from_bits(*w).is_finite() && live >> lane & 1 == 1 {
                    marks.skip.clear();
                    marks.mark(i, Why::NonFinite);
                }
            }
        }
        // A bound that is not finite says nothing: the lane leaves the bounded state, even
        // where it is a constant's (whose jumps are not marked) and a cause named above comes first.
        if ob.iter().fold(false, |any, b| any | !b.is_finite()) {
            let skip = std::mem::take(&mut marks.skip);
            for (i, b) in ob.iter().enumerate() {
                if !b.is_finite() && live >> (i % LANES) & 1 == 1 {
                    marks.mark(i, Why::Overflow);
                }
            }
            marks.skip = skip;
        }
        let d = inst.dst as usize;
        frame.consts[d..d + n].copy_from_slice(&result_consts[..n]);
        if let Some(l) = st.trace {
            let span = func.exprs.span(e);
            let vals: Vec<String> = (0..n.min(4))
                .map(|w| format!("{} ± {:e}", f32::from_bits(out[w * LANES + l]), ob[w * LANES + l]))
                .collect();
            let kind = format!("{:?}", func.exprs[e]);
            eprintln!(
                "trace {}:{}..{} {:.60}: [{}]{}{}",
                func.name,
                span.start,
                span.end,
                kind,
                vals.join(", "),
                if result_consts.iter().all(|c| *c) { " const" } else { "" },
                if marks.lanes.iter().any(|(m, _)| m >> l & 1 == 1) { " MARKED" } else { "" }
            );
        }
        if !marks.lanes.is_empty() {
            // The first component of the first two operands, for the report.
            let detail = |l: usize| {
                let pick = |k: usize| -> (f32, f32) {
                    if k < ops.len() && is_float(func.expr_type(func.exprs[e].operands().get(k).copied().unwrap_or(e)))
                    {
                        (f32::from_bits(op(k)[l]), opb(k)[l])
                    } else {
                        (f32::NAN, f32::NAN)
                    }
                };
                let ((x, ex), (y, ey)) = (pick(0), pick(1));
                [x, ex, y, ey]
            };
            st.take(fid, e, &marks, &detail);
        }
        st.marks = marks;
        st.const_buf = result_consts;
    }
}

/// An operand's words and their bounds.
type Operand<'a> = (&'a [u32], &'a [f32]);

/// Bounds of a float binary operation, matrix products included.
#[allow(clippy::too_many_arguments)]
fn binary_bounds(
    module: &patina_compiler::tir::Module,
    op: BinaryOp,
    (lt, rt): (patina_compiler::tir::TypeId, patina_compiler::tir::TypeId),
    ((l, lb), (r, rb)): (Operand<'_>, Operand<'_>),
    out: &[u32],
    ob: &mut [f32],
    profile: Profile,
    live: u64,
    marks: &mut Marks,
) {
    let g = |w: &[u32], i: usize| f32::from_bits(w[i]);
    match (op, module.ty(lt), module.ty(rt)) {
        (BinaryOp::Mul, Type::Matrix { size }, Type::Matrix { .. }) => {
            let n = size as usize;
            for c in 0..n {
                for row in 0..n {
                    for lane in 0..LANES {
                        let x: Vec<f32> = (0..n).map(|k| g(l, (k * n + row) * LANES + lane)).collect();
                        let ex: Vec<f32> = (0..n).map(|k| lb[(k * n + row) * LANES + lane]).collect();
                        let y: Vec<f32> = (0..n).map(|k| g(r, (c * n + k) * LANES + lane)).collect();
                        let ey: Vec<f32> = (0..n).map(|k| rb[(c * n + k) * LANES + lane]).collect();
                        ob[(c * n + row) * LANES + lane] = bounds::dot_bound(&x, &y, &ex, &ey);
                    }
                }
            }
        }
        (BinaryOp::Mul, Type::Matrix { size }, Type::Vector { .. }) => {
            let n = size as usize;
            for row in 0..n {
                for lane in 0..LANES {
                    let x: Vec<f32> = (0..n).map(|k| g(l, (k * n + row) * LANES + lane)).collect();
                    let ex: Vec<f32> = (0..n).map(|k| lb[(k * n + row) * LANES + lane]).collect();
                    let y: Vec<f32> = (0..n).map(|k| g(r, k * LANES + lane)).collect();
                    let ey: Vec<f32> = (0..n).map(|k| rb[k * LANES + lane]).collect();
                    ob[row * LANES + lane] = bounds::dot_bound(&x, &y, &ex, &ey);
                }
            }
        }
        (BinaryOp::Mul, Type::Vector { .. }, Type::Matrix { size }) => {
            let n = size as usize;
            for c in 0..n {
                for lane in 0..LANES {
                    let x: Vec<f32> = (0..n).map(|k| g(l, k * LANES + lane)).collect();
                    let ex: Vec<f32> = (0..n).map(|k| lb[k * LANES + lane]).collect();
                    let y: Vec<f32> = (0..n).map(|k| g(r, (c * n + k) * LANES + lane)).collect();
                    let ey: Vec<f32> = (0..n).map(|k| rb[(c * n + k) * LANES + lane]).collect();
                    ob[c * LANES + lane] = bounds::dot_bound(&x, &y, &ex, &ey);
                }
            }
        }
        (BinaryOp::Mul, Type::Matrix { .. }, Type::Scalar(_))
        | (BinaryOp::Mul, Type::Scalar(_), Type::Matrix { .. }) => {
            let scalar_right = matches!(module.ty(rt), Type::Scalar(_));
            let n = out.len();
            let spread = |w: &[u32], b: &[f32]| -> (Vec<u32>, Vec<f32>) {
                ((0..n).map(|i| w[i % LANES]).collect(), (0..n).map(|i| b[i % LANES]).collect())
            };
            let (sw, sb) = if scalar_right { spread(r, rb) } else { spread(l, lb) };
            let (mw, mb) = if scalar_right { (l, lb) } else { (r, rb) };
            bounds::binary(op, mw, &sw, mb, &sb, out, ob, profile, live, marks);
        }
        _ => bounds::binary(op, l, r, lb, rb, out, ob, profile, live, marks),
    }
}
