//! Bounded renders: the interpreter's image with, for every pixel and
//! channel, a bound on how far a conforming GPU's value may be from it, and
//! each pixel's state (stable, unstable or unspecified; see
//! `interp::bounds`). [`BoundedImage::judge`] checks any other render of the
//! same request against it, which is what `patina diff` does.

// Lane loops index several structure-of-arrays buffers by the same lane.
#![allow(clippy::needless_range_loop)]

use crate::error::Error;
use crate::interp::bounds::{self, Why};
use crate::interp::{self, Inputs, Program, LANES};
use crate::render::{bound_textures, check_size, lane_pixel, Centres, Image, Request};
use patina_compiler::ast::EntryKind;
use patina_compiler::span::{FileId, Span};
use patina_compiler::tir::{BuiltinInput, Module};
use rayon::prelude::*;
use std::collections::HashMap;

pub use bounds::Profile;

/// A stable pixel passes when every channel is within this many times its bound
/// (the bound is itself computed in f32 and to first order).
pub const SAFETY_FACTOR: f32 = 2.0;

/// What a pixel's value means on a conforming GPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelState {
    /// Within its bound on every conforming GPU.
    Stable,
    /// A conforming GPU may take the other side of a jump: cause index into [`BoundedImage::causes`].
    Unstable(u32),
    /// WGSL leaves the value indeterminate: cause index into [`BoundedImage::causes`].
    Unspecified(u32),
}

/// An operation that took pixels out of the bounded state.
#[derive(Clone, Debug, PartialEq)]
pub struct Cause {
    /// The file of the operation ([`crate::Program::sources`] names it).
    pub file: FileId,
    /// Its span in that file.
    pub span: Span,
    /// The function it is in (`module::name`).
    pub function: String,
    /// What happened, in a sentence.
    pub reason: &'static str,
    /// Whether WGSL leaves the value indeterminate (else the GPU may take the other side).
    pub unspecified: bool,
    /// Pixels it was the first cause for.
    pub pixels: u64,
    /// The first such pixel: column, row, slice.
    pub first_pixel: (u32, u32, u32),
    /// At that pixel, the first component of the operation's first two
    /// operands and their bounds (`[x, ex, y, ey]`, NaN where there is none).
    pub operands: [f32; 4],
}

impl Cause {
    /// The operands at the first pixel as text: `0.999 ± 6.0e-8, 1 ± 0`.
    pub fn operands_text(&self) -> String {
        let [x, ex, y, ey] = self.operands;
        let one = |v: f32, e: f32| if v.is_nan() && e.is_nan() { None } else { Some(format!("{v} ± {e:.1e}")) };
        [one(x, ex), one(y, ey)].into_iter().flatten().collect::<Vec<_>>().join(", ")
    }
}

/// A cause: the function and expression (by index) and why.
type CauseKey = (u32, u32, Why);

/// A pixel's first cause, and that operation's first operands and bounds there.
#[derive(Clone, Copy)]
struct First {
    key: CauseKey,
    operands: [f32; 4],
}

/// An interpreter render with a bound and a state for every pixel.
#[derive(Debug, Clone)]
pub struct BoundedImage {
    /// The interpreter's image.
    pub image: Image,
    /// The bound of each channel of each pixel (meaningful where the pixel is stable).
    pub bounds: Vec<[f32; 4]>,
    /// Each pixel's state.
    pub states: Vec<PixelState>,
    /// The operations that made pixels unstable or unspecified, most pixels first.
    pub causes: Vec<Cause>,
    /// The profile the bounds were computed under.
    pub profile: Profile,
}

/// The worst stable pixel of a judgement: its error against its bound.
#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    /// Column, from the left.
    pub x: u32,
    /// Row, from the top.
    pub y: u32,
    /// Slice of a volume; 0 for a texture.
    pub slice: u32,
    /// 0 to 3: red, green, blue, alpha.
    pub channel: usize,
    /// The interpreter's value.
    pub cpu: f32,
    /// The other render's value.
    pub gpu: f32,
    /// The interpreter's bound for it.
    pub bound: f32,
}

impl Judged {
    /// Error over bound: at most [`SAFETY_FACTOR`] passes.
    pub fn ratio(&self) -> f32 {
        Judged::ratio_of(self.cpu, self.gpu, self.bound)
    }

    fn ratio_of(cpu: f32, gpu: f32, bound: f32) -> f32 {
        let err = (gpu - cpu).abs();
        if err == 0.0 {
            0.0
        } else if bound == 0.0 || err.is_nan() {
            f32::INFINITY
        } else {
            err / bound
        }
    }
}

/// Another render judged against a bounded one.
#[derive(Clone, Debug, PartialEq)]
pub struct Verdict {
    /// Pixels whose every channel is bounded.
    pub stable: u64,
    /// Pixels where a conforming GPU may take the other side of a jump.
    pub unstable: u64,
    /// Pixels whose value WGSL leaves indeterminate.
    pub unspecified: u64,
    /// Stable pixels outside [`SAFETY_FACTOR`] times their bound (a NaN counts as outside).
    pub failures: u64,
    /// The stable pixel with the largest error over bound.
    pub worst: Option<Judged>,
    /// The median of the stable pixels' bounds, over the channels the entry point writes.
    pub median_bound: f32,
    /// Their 99th percentile.
    pub p99_bound: f32,
}

impl Verdict {
    /// Whether every stable pixel is within its bound.
    pub fn passes(&self) -> bool {
        self.failures == 0
    }
}

/// The bounds of the built-in inputs of one batch: `uv` and `position` come from
/// `(frag_coord + offset) / size` on the GPU, a division within 2.5 ULP, where
/// the interpreter's is correctly rounded. `sizes` are the request's; in the
/// practical profile a power-of-two size divides exactly.
fn input_bounds(inputs: &Inputs, sizes: [u32; 3], profile: Profile) -> interp::InputBounds {
    let bound = |v: f32, size: u32| {
        if profile == Profile::Practical && size.is_power_of_two() {
            0.0
        } else {
            3.0 * bounds::ulp(v)
        }
    };
    let comps = |parts: &[[f32; LANES]]| -> Vec<[f32; LANES]> {
        parts.iter().zip(sizes).map(|(c, s)| c.map(|v| bound(v, s))).collect()
    };
    BuiltinInput::ALL
        .iter()
        .map(|b| match b {
            BuiltinInput::Uv => comps(&inputs.uv),
            BuiltinInput::Position => comps(&inputs.position),
            BuiltinInput::Time => Vec::new(),
            _ => vec![[0.0; LANES]; 3],
        })
        .collect()
}

/// Renders `r` on the CPU with bounds (see the module docs).
pub(crate) fn render_bounded(module: &Module, r: &Request, profile: Profile) -> Result<BoundedImage, Error> {
    check_size(r).map_err(Error::Request)?;
    let ep = module.entry_points.get(r.entry).ok_or_else(|| Error::Request("no such entry point".into()))?;
    let textures = bound_textures(module, r.entry, &r.textures).map_err(Error::Parameter)?;
    let program = Program::bounded(module);
    let uniforms = interp::uniform_words(module, r.entry, &r.overrides);
    let out_words = interp::words(module, ep.output) as usize;
    let (w, h, d) = (r.width, r.height, r.depth);
    let range = r.slice_range();
    let n = w as usize * h as usize * range.len();
    type Strip<'a> = (u32, u32, &'a mut [[f32; 4]], &'a mut [[f32; 4]], &'a mut [Option<First>]);
    let mut pixels = vec![[0.0f32; 4]; n];
    let mut bounds_px = vec![[0.0f32; 4]; n];
    // Per pixel: its first cause and that operation's operands there.
    let mut firsts: Vec<Option<First>> = vec![None; n];
    let mut strips: Vec<Strip<'_>> = Vec::new();
    let slice_px = w as usize * h as usize;
    for (((z, slice), bslice), fslice) in range
        .clone()
        .zip(pixels.chunks_mut(slice_px))
        .zip(bounds_px.chunks_mut(slice_px))
        .zip(firsts.chunks_mut(slice_px))
    {
        for (s, ((rows, brows), frows)) in slice
            .chunks_mut(2 * w as usize)
            .zip(bslice.chunks_mut(2 * w as usize))
            .zip(fslice.chunks_mut(2 * w as usize))
            .enumerate()
        {
            strips.push((z, 2 * s as u32, rows, brows, frows));
        }
    }
    let centres = Centres::new((w, h, d), ep.kind == EntryKind::Volume);
    let result: Result<(), interp::EvalError> = strips.into_par_iter().try_for_each(|(z, y0, row, brow, frow)| {
        let mut inputs = centres.strip(r.time, z, y0);
        let mut ws = interp::Workspace::default();
        for x0 in (0..w).step_by(LANES / 2) {
            centres.fill(&mut inputs, x0);
            let ib = input_bounds(&inputs, [w, h, d], profile);
            let out = interp::eval_batch_bounded(
                &program,
                r.entry,
                &uniforms,
                &textures,
                &inputs,
                ib,
                profile,
                r.step_budget,
                &mut ws,
            )?;
            for lane in 0..LANES {
                let (px, py) = lane_pixel(x0, y0, lane);
                if px >= w || py >= h {
                    continue;
                }
                let c = |k: usize| f32::from_bits(out.words[k * LANES + lane]);
                let e = |k: usize| out.bounds[k * LANES + lane];
                let (rgba, brgba) = match out_words {
                    1 => ([c(0), c(0), c(0), 1.0], [e(0), e(0), e(0), 0.0]),
                    2 => ([c(0), c(1), 0.0, 1.0], [e(0), e(1), 0.0, 0.0]),
                    3 => ([c(0), c(1), c(2), 1.0], [e(0), e(1), e(2), 0.0]),
                    _ => ([c(0), c(1), c(2), c(3)], [e(0), e(1), e(2), e(3)]),
                };
                let at = ((py - y0) * w + px) as usize;
                row[at] = rgba;
                brow[at] = brgba;
                frow[at] = out.first[lane].map(|(fid, expr, why)| First {
                    key: (fid.index() as u32, expr.index() as u32, why),
                    operands: out.detail[lane],
                });
            }
        }
        Ok(())
    });
    result?;
    // Causes (an operation and why), most pixels first; each pixel's state points at its cause.
    let mut counts: HashMap<CauseKey, (u64, usize)> = HashMap::new();
    for (i, f) in firsts.iter().enumerate() {
        if let Some(f) = f {
            counts.entry(f.key).or_insert((0, i)).0 += 1;
        }
    }
    let mut keys: Vec<(CauseKey, (u64, usize))> = counts.into_iter().collect();
    keys.sort_by(|a, b| b.1 .0.cmp(&a.1 .0).then(a.1 .1.cmp(&b.1 .1)));
    let index: HashMap<CauseKey, u32> = keys.iter().enumerate().map(|(i, (k, _))| (*k, i as u32)).collect();
    let causes: Vec<Cause> = keys
        .iter()
        .map(|((fid, expr, why), (count, first))| {
            let e = patina_compiler::tir::ExprId::from_index(*expr as usize);
            // The span is where the expression is written, in the file of the function it was written in.
            let span = program.function(*fid as usize).exprs.span(e);
            let func = &module.functions[program.origin(*fid as usize, e)];
            let (x, y, z) = (*first as u32 % w, (*first as u32 / w) % h, *first as u32 / (w * h));
            Cause {
                file: func.file,
                span,
                function: format!("{}::{}", func.module, func.name),
                reason: why.describe(),
                unspecified: why.is_unspecified(),
                pixels: *count,
                first_pixel: (x, y, range.start + z),
                operands: firsts[*first].map_or([f32::NAN; 4], |f| f.operands),
            }
        })
        .collect();
    let states = firsts
        .iter()
        .map(|f| match f {
            None => PixelState::Stable,
            Some(f) => {
                let i = index[&f.key];
                if causes[i as usize].unspecified {
                    PixelState::Unspecified(i)
                } else {
                    PixelState::Unstable(i)
                }
            }
        })
        .collect();
    let image = Image {
        width: w,
        height: h,
        depth: range.len() as u32,
        pixels,
        is_color: ep.output_is_color,
        components: out_words as u32,
    };
    Ok(BoundedImage { image, bounds: bounds_px, states, causes, profile })
}

impl BoundedImage {
    /// Judges `other` (the same request rendered elsewhere): every stable pixel
    /// must be within [`SAFETY_FACTOR`] times its bound; unstable and
    /// unspecified pixels are counted, not judged. Images of another size are refused.
    pub fn judge(&self, other: &Image) -> Result<Verdict, Error> {
        let a = &self.image;
        if (a.width, a.height, a.depth) != (other.width, other.height, other.depth) {
            return Err(Error::Request(format!(
                "the image is {}x{}x{}, the render {}x{}x{}",
                other.width, other.height, other.depth, a.width, a.height, a.depth
            )));
        }
        let (mut stable, mut unstable, mut unspecified, mut failures) = (0u64, 0u64, 0u64, 0u64);
        let mut worst: Option<(f32, Judged)> = None;
        let mut all_bounds: Vec<f32> = Vec::new();
        let (w, h) = (a.width, a.height);
        // The bound statistics count the channels the entry point writes.
        let stats_channels = a.components.clamp(1, 4) as usize;
        for (i, ((cpu, gpu), (b, state))) in
            a.pixels.iter().zip(&other.pixels).zip(self.bounds.iter().zip(&self.states)).enumerate()
        {
            match state {
                PixelState::Unstable(_) => {
                    unstable += 1;
                    continue;
                }
                PixelState::Unspecified(_) => {
                    unspecified += 1;
                    continue;
                }
                PixelState::Stable => stable += 1,
            }
            let mut failed = false;
            for k in 0..4 {
                if k < stats_channels {
                    all_bounds.push(b[k]);
                }
                let err = (gpu[k] - cpu[k]).abs();
                let ok = err <= SAFETY_FACTOR * b[k] + f32::MIN_POSITIVE;
                failed |= !ok;
                let ratio = Judged::ratio_of(cpu[k], gpu[k], b[k]);
                if ratio > 0.0 && worst.as_ref().is_none_or(|(r, _)| ratio > *r) {
                    let judged = Judged {
                        x: i as u32 % w,
                        y: (i as u32 / w) % h,
                        slice: i as u32 / (w * h),
                        channel: k,
                        cpu: cpu[k],
                        gpu: gpu[k],
                        bound: b[k],
                    };
                    worst = Some((ratio, judged));
                }
            }
            failures += u64::from(failed);
        }
        all_bounds.sort_by(f32::total_cmp);
        let pick =
            |q: f64| all_bounds.get(((all_bounds.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
        Ok(Verdict {
            stable,
            unstable,
            unspecified,
            failures,
            worst: worst.map(|w| w.1),
            median_bound: pick(0.5),
            p99_bound: pick(0.99),
        })
    }

    /// A picture of a judgement: stable pixels from black (exact) through red
    /// to yellow (at the bound) and white (beyond it); unstable pixels blue,
    /// unspecified ones magenta.
    pub fn heatmap(&self, other: &Image) -> Image {
        let a = &self.image;
        let pixels = a
            .pixels
            .iter()
            .zip(&other.pixels)
            .zip(self.bounds.iter().zip(&self.states))
            .map(|((cpu, gpu), (b, state))| match state {
                PixelState::Unstable(_) => [0.1, 0.3, 1.0, 1.0],
                PixelState::Unspecified(_) => [1.0, 0.0, 1.0, 1.0],
                PixelState::Stable => {
                    let r =
                        (0..4).map(|k| Judged::ratio_of(cpu[k], gpu[k], b[k]) / SAFETY_FACTOR).fold(0.0f32, f32::max);
                    if r > 1.0 {
                        [1.0, 1.0, 1.0, 1.0]
                    } else {
                        [r.sqrt().min(1.0), r * r, 0.0, 1.0]
                    }
                }
            })
            .collect();
        Image { width: a.width, height: a.height, depth: a.depth, pixels, is_color: false, components: 4 }
    }

    /// The pixels whose state is not stable.
    pub fn unbounded_pixels(&self) -> usize {
        self.states.iter().filter(|s| **s != PixelState::Stable).count()
    }
}
