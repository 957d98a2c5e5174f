//! Flat statistics of two renders of the same request, and the flat-tolerance
//! rule a `// tolerance:` line declares.
//!
//! The check of a GPU is per-pixel bounds (`bounded.rs`, docs/ACCURACY.md);
//! this module gives the numbers `patina diff` prints beside it (maximum and
//! mean error, PSNR, the worst pixel) and the rule a program may declare
//! instead, as an explicit override with a reason, where it is compared against
//! something that is not a WGSL implementation:
//!
//! ```text
//! // tolerance: 2e-3 fract(sin(x) * 43758) magnifies the drivers' sin error
//! ```
//!
//! The number comes first, then the reason, which is required. NaN must occur
//! at the same pixels and channels on both sides.

use crate::render::Image;

/// Largest absolute error per channel accepted by default.
pub const DEFAULT_TOLERANCE: f32 = 1e-4;

/// A tolerance declared in a program's source.
#[derive(Clone, Debug, PartialEq)]
pub struct Tolerance {
    /// The largest error accepted per channel (relative above 1).
    pub max_abs: f32,
    /// Why, as the program's comment says; empty for the default.
    pub reason: String,
}

impl Default for Tolerance {
    fn default() -> Tolerance {
        Tolerance { max_abs: DEFAULT_TOLERANCE, reason: String::new() }
    }
}

impl Tolerance {
    /// The tolerance a program's `// tolerance:` directive declares, else the default.
    pub fn declared(directives: &patina_compiler::directives::Directives) -> Tolerance {
        match &directives.tolerance {
            Some(t) => Tolerance { max_abs: t.max_abs, reason: t.reason.clone() },
            None => Tolerance::default(),
        }
    }
}

/// The worst pixel of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct Worst {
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
    /// The GPU's value.
    pub gpu: f32,
}

/// How far two renders are apart.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// The largest error of any channel: absolute up to 1, relative above.
    pub max_abs: f32,
    /// The mean error over every channel.
    pub mean_abs: f64,
    /// Peak signal-to-noise ratio in dB with a peak of 1; infinite when equal.
    pub psnr: f64,
    /// Share of pixels whose 8-bit encoding (as `patina render` writes PNGs)
    /// differs by more than one step in some channel.
    pub share_8bit_off: f64,
    /// Where the largest error is.
    pub worst: Option<Worst>,
    /// Channels that are NaN on one side only.
    pub nan_mismatches: usize,
}

impl Comparison {
    /// Whether the renders agree within `t`, with NaN in the same places.
    pub fn passes(&self, t: &Tolerance) -> bool {
        self.nan_mismatches == 0 && self.max_abs <= t.max_abs
    }
}

/// The 8-bit value `patina render` writes for a channel.
fn quantize(v: f32, srgb: bool) -> i32 {
    let v = if srgb { patina_compiler::color::linear_to_srgb(v) } else { v.clamp(0.0, 1.0) };
    (v * 255.0).round() as i32
}

/// Compares two renders of the same request. Images of different sizes are a bug of the caller.
///
/// ```
/// use patina_runtime::{compare, Backend, Program, Runtime, Tolerance};
/// let p = Program::compile("t.ptn", "texture t() -> float { uv.x }").unwrap();
/// let r = p.request("t", 8, 8).unwrap();
/// let a = p.render(&Runtime::cpu(), Backend::Cpu, &r).unwrap();
/// let mut b = a.clone();
/// b.pixels[9][0] += 1e-3;
/// let c = compare(&a, &b);
/// assert!(!c.passes(&Tolerance::default()));
/// assert_eq!(c.worst.map(|w| (w.x, w.y)), Some((1, 1)));
/// ```
pub fn compare(cpu: &Image, gpu: &Image) -> Comparison {
    let (mut max_abs, mut sum, mut sq, mut off, mut nans) = (0.0f32, 0.0f64, 0.0f64, 0usize, 0usize);
    let mut worst = None;
    let n = cpu.pixels.len().min(gpu.pixels.len());
    for (i, (a, b)) in cpu.pixels.iter().zip(&gpu.pixels).enumerate() {
        let mut pixel_off = false;
        for k in 0..4 {
            let (x, y) = (a[k], b[k]);
            if x.is_nan() || y.is_nan() {
                nans += usize::from(x.is_nan() != y.is_nan());
                continue;
            }
            // Absolute up to 1, relative above: a lit scene's highlights reach 5 or 10,
            // where f32 holds the same digits as 1e-4 does near 1.
            let e = if x == y { 0.0 } else { (x - y).abs() / x.abs().max(1.0) };
            let e = if e.is_nan() { f32::INFINITY } else { e };
            if e > max_abs || worst.is_none() {
                if e > max_abs {
                    max_abs = e;
                }
                let (w, h) = (cpu.width as usize, cpu.height as usize);
                worst = Some(Worst {
                    x: (i % w) as u32,
                    y: (i / w % h) as u32,
                    slice: (i / (w * h)) as u32,
                    channel: k,
                    cpu: x,
                    gpu: y,
                });
            }
            sum += f64::from(e);
            sq += f64::from(e) * f64::from(e);
            let srgb = cpu.is_color && k < 3;
            pixel_off |= (quantize(x, srgb) - quantize(y, srgb)).abs() > 1;
        }
        off += usize::from(pixel_off);
    }
    let channels = (4 * n).max(1) as f64;
    let mse = sq / channels;
    Comparison {
        max_abs,
        mean_abs: sum / channels,
        psnr: if mse == 0.0 { f64::INFINITY } else { -10.0 * mse.log10() },
        share_8bit_off: off as f64 / n.max(1) as f64,
        worst,
        nan_mismatches: nans,
    }
}

/// An image of the error: black where the renders agree, red rising to full at
/// the tolerance, then yellow to white at ten times the tolerance and beyond;
/// magenta where NaN occurs on one side only.
pub fn heatmap(cpu: &Image, gpu: &Image, t: &Tolerance) -> Image {
    let pixels = cpu
        .pixels
        .iter()
        .zip(&gpu.pixels)
        .map(|(a, b)| {
            let mut e = 0.0f32;
            for k in 0..4 {
                if a[k].is_nan() != b[k].is_nan() {
                    return [1.0, 0.0, 1.0, 1.0];
                }
                if !a[k].is_nan() {
                    e = e.max((a[k] - b[k]).abs());
                }
            }
            let r = (e / t.max_abs).min(1.0);
            let g = ((e / t.max_abs - 1.0) / 9.0).clamp(0.0, 1.0);
            [r, g, g * g, 1.0]
        })
        .collect();
    Image { width: cpu.width, height: cpu.height, depth: cpu.depth, pixels, is_color: false, components: 3 }
}
