//! Rendering an entry point over an image with the CPU interpreter, and the
//! parsing of parameter values given on the command line.
//!
//! A batch covers a strip of `LANES / 2` x 2 pixels (32 x 2): quads of 2 x 2, the layout the
//! interpreter's derivatives expect. Strips are spread over threads with rayon.
//! Pixel (x, y) has `uv = ((x + 0.5) / width, (y + 0.5) / height)`, row 0 at the
//! top, exactly as the fragment entry point of the GPU path computes it.

#![allow(clippy::needless_range_loop)]

use crate::error::Error;
use crate::interp::{self, EvalError, Inputs, Program, LANES};
use crate::texture::{Shape, Texture};
use patina_compiler::ast::EntryKind;
use patina_compiler::tir::{ConstValue, Module, Scalar, Type};
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Largest image side accepted, in pixels (and slices for volumes).
pub const MAX_SIDE: u32 = 16384;
/// Largest number of pixels in one render (all slices of a volume together).
pub const MAX_PIXELS: u64 = 1 << 28;

/// What to render.
#[derive(Debug, Clone)]
pub struct Request {
    /// The entry point's index (see [`crate::Program::entry_index`]).
    pub entry: usize,
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Slices of a volume; 1 for a texture.
    pub depth: u32,
    /// Seconds, for the built-in input `time`.
    pub time: f32,
    /// Parameter values that replace the defaults, by parameter index.
    pub overrides: Vec<(usize, ConstValue)>,
    /// Most steps one batch of pixels may take; see [`interp::STEP_BUDGET`].
    pub step_budget: u64,
    /// Only these slices of a volume, `first..end` within `0..depth`; the
    /// image then holds `end - first` slices. `None` renders all of them.
    pub slices: Option<std::ops::Range<u32>>,
    /// The texture bound to each texture parameter, by parameter index.
    pub textures: Vec<(usize, std::sync::Arc<Texture>)>,
}

impl Request {
    /// A request for entry point `entry` at `width` x `height` with default parameters.
    pub fn new(entry: usize, width: u32, height: u32) -> Request {
        Request {
            entry,
            width,
            height,
            depth: 1,
            time: 0.0,
            overrides: Vec::new(),
            step_budget: interp::STEP_BUDGET,
            slices: None,
            textures: Vec::new(),
        }
    }

    /// The slices to render.
    pub fn slice_range(&self) -> std::ops::Range<u32> {
        self.slices.clone().unwrap_or(0..self.depth)
    }
}

/// A rendered image: linear RGBA floats, row-major from the top-left; a
/// volume's slices follow one another.
#[derive(Debug, Clone)]
pub struct Image {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Slices; 1 for a texture.
    pub depth: u32,
    /// Linear RGBA, row-major from the top-left, slice after slice.
    pub pixels: Vec<[f32; 4]>,
    /// The output is colour (linear RGB) rather than data.
    pub is_color: bool,
    /// The components the entry point returns, 1 to 4 (the pixels are
    /// widened to RGBA as the GPU's render target is). PNGs of one component
    /// are greyscale.
    pub components: u32,
}

/// File formats an [`Image`] can be written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileFormat {
    /// 8 bits per channel; colour is sRGB-encoded, data clamped to 0..1. A
    /// one-component output is a greyscale PNG, the others RGBA.
    Png,
    /// 16 bits per channel, encoded as `Png`.
    Png16,
    /// OpenEXR, 32-bit float, linear and unclamped.
    Exr,
    /// A KTX2 texture of linear 32-bit float RGBA (`R32G32B32A32_SFLOAT`):
    /// a volume is a true 3D texture, not a sheet of slices.
    Ktx2,
    /// Bare little-endian 32-bit floats, RGBA per texel, x fastest, then y
    /// (from the top), then z: the layout of a 3D texture upload. No header.
    Raw,
}

impl Image {
    /// Reads an image rendered elsewhere, to judge it against a render of
    /// `width` x `height` x `depth`: OpenEXR (or any format `image` reads,
    /// decoded to linear floats as written; a volume as one tall image of its slices
    /// one below the other), or `.raw`, the bare little-endian f32 RGBA layout
    /// of [`FileFormat::Raw`]. The size must match.
    pub fn read_for(path: &std::path::Path, width: u32, height: u32, depth: u32) -> Result<Image, Error> {
        let n = width as u64 * height as u64 * depth as u64;
        let bytes = crate::source::read_limited(path, n * 16 + (1 << 20))?;
        let is_raw = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("raw"));
        let pixels: Vec<[f32; 4]> = if is_raw {
            return Image::from_texel_bytes(width, height, depth, &bytes).map_err(|e| match e {
                Error::Image(m) => Error::Image(format!("{}: {m}", path.display())),
                e => e,
            });
        } else {
            let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
                .with_guessed_format()
                .map_err(|e| Error::Image(format!("{}: {e}", path.display())))?;
            let mut limits = image::Limits::default();
            limits.max_alloc = Some(n * 16 + (1 << 20));
            reader.limits(limits);
            let img = reader.decode().map_err(|e| Error::Image(format!("{}: cannot decode: {e}", path.display())))?;
            if (img.width(), img.height()) != (width, height * depth) {
                return Err(Error::Image(format!(
                    "{}: the image is {}x{}, the render {width}x{}",
                    path.display(),
                    img.width(),
                    img.height(),
                    height * depth
                )));
            }
            img.to_rgba32f().pixels().map(|p| p.0).collect()
        };
        Ok(Image { width, height, depth, pixels, is_color: false, components: 4 })
    }

    /// An image of `width` x `height` x `depth` from little-endian f32 RGBA
    /// texels (the layout of [`FileFormat::Raw`]), as a browser reads back a
    /// render; the byte count must match the size.
    pub fn from_texel_bytes(width: u32, height: u32, depth: u32, bytes: &[u8]) -> Result<Image, Error> {
        let n = width as u64 * height as u64 * depth as u64;
        if bytes.len() as u64 != n * 16 {
            return Err(Error::Image(format!(
                "{} bytes, but {width}x{height}x{depth} RGBA f32 texels are {} bytes",
                bytes.len(),
                n * 16
            )));
        }
        let pixels = bytes
            .chunks_exact(16)
            .map(|t| std::array::from_fn(|k| f32::from_le_bytes([t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]])))
            .collect();
        Ok(Image { width, height, depth, pixels, is_color: false, components: 4 })
    }

    /// The image as an 8-bit RGBA PNG file, encoded as [`FileFormat::Png`]
    /// writes it (sRGB for colour outputs, clamped values otherwise).
    pub fn png_bytes(&self) -> Result<Vec<u8>, Error> {
        self.png::<u8, 4>().map_err(Error::Image)
    }

    /// A PNG of the first `K` channels (1: grey, 4: RGBA) quantized to `T`.
    fn png<T: Quantum, const K: usize>(&self) -> Result<Vec<u8>, String> {
        png_file(self.grid(quantize_all::<T, K>(&self.pixels, self.is_color), [T::default(); K]))
    }

    /// The texels as little-endian f32 RGBA, slice after slice.
    pub fn texel_bytes(&self) -> Vec<u8> {
        self.pixels.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
    }

    /// The bytes of the file [`Image::save`] writes in `format`.
    pub fn encode(&self, format: FileFormat) -> Result<Vec<u8>, Error> {
        self.file_bytes(format).map_err(Error::Image)
    }

    /// Writes the image; see [`FileFormat`] for what each format stores.
    pub fn save(&self, path: &std::path::Path, format: FileFormat) -> Result<(), Error> {
        let bytes = self.file_bytes(format).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            message: format!("cannot write {}: {e}", path.display()),
        })?;
        write_file(path, &bytes)
    }

    fn file_bytes(&self, format: FileFormat) -> Result<Vec<u8>, String> {
        let grey = self.components == 1;
        match format {
            FileFormat::Png if grey => self.png::<u8, 1>(),
            FileFormat::Png => self.png::<u8, 4>(),
            FileFormat::Png16 if grey => self.png::<u16, 1>(),
            FileFormat::Png16 => self.png::<u16, 4>(),
            FileFormat::Exr => {
                let (w, h, v) = self.grid(self.pixels.clone(), [0.0; 4]);
                let img = image::Rgba32FImage::from_raw(w, h, v.into_flattened()).ok_or("image size overflow")?;
                let mut out = std::io::Cursor::new(Vec::new());
                img.write_to(&mut out, image::ImageFormat::OpenExr).map_err(|e| e.to_string())?;
                Ok(out.into_inner())
            }
            FileFormat::Raw => Ok(self.texel_bytes()),
            FileFormat::Ktx2 => {
                let depth = if self.depth > 1 { self.depth } else { 0 };
                let size = crate::ktx2_file::Extent { width: self.width, height: self.height, depth };
                crate::ktx2_file::encode(ktx2::Format::R32G32B32A32_SFLOAT, size, &[self.texel_bytes()])
            }
        }
    }

    /// `pixels`, one per pixel of this image in its order, laid out as [`grid`] lays them out.
    fn grid<P: Copy + Send + Sync>(&self, pixels: Vec<P>, blank: P) -> (u32, u32, Vec<P>) {
        grid((self.width, self.height, self.depth), pixels, blank)
    }
}

/// Writes a file's bytes, saying which file could not be written.
pub(crate) fn write_file(path: &std::path::Path, bytes: &[u8]) -> Result<(), Error> {
    std::fs::write(path, bytes)
        .map_err(|e| Error::Io { path: path.to_path_buf(), message: format!("cannot write {}: {e}", path.display()) })
}

/// A `w x h x d` image's pixels (slice after slice) laid out for a file: a
/// volume's slices in a grid, left to right and top to bottom, about as many
/// columns as rows (cells past the last slice are `blank`). Returns
/// the grid's width and height and its pixels; a single slice is its own grid.
fn grid<P: Copy + Send + Sync>((w, h, d): (u32, u32, u32), pixels: Vec<P>, blank: P) -> (u32, u32, Vec<P>) {
    if d <= 1 {
        return (w, h, pixels);
    }
    let cols = (f64::from(d)).sqrt().ceil() as u32;
    let rows = d.div_ceil(cols);
    let (gw, gh) = (w * cols, h * rows);
    let mut out = vec![blank; gw as usize * gh as usize];
    out.par_chunks_mut(gw as usize).enumerate().for_each(|(y, row)| {
        let (cy, py) = (y as u32 / h, y as u32 % h);
        // One slice's row at a time, so no pixel needs a division.
        for (cx, part) in row.chunks_exact_mut(w as usize).enumerate() {
            let slice = cy * cols + cx as u32;
            if slice < d {
                let start = ((slice * h + py) * w) as usize;
                part.copy_from_slice(&pixels[start..start + w as usize]);
            }
        }
    });
    (gw, gh, out)
}

/// A channel of an 8- or 16-bit file.
trait Quantum: Copy + Default + Send + Sync + 'static {
    /// The value 1.0 is stored as.
    const TOP: f32;
    /// `x`, a whole number in `0..=TOP` (or outside it, saturated), as stored.
    fn cast(x: f32) -> Self;
    /// `whole`, in `0..=TOP`, as stored.
    fn narrow(whole: i32) -> Self;
    /// The PNG colour type of `k` channels of this depth.
    fn color(k: usize) -> image::ExtendedColorType;
    /// The channels as the PNG encoder takes them (native byte order).
    fn bytes<const K: usize>(v: Vec<[Self; K]>) -> Vec<u8>;
}

impl Quantum for u8 {
    const TOP: f32 = 255.0;
    fn cast(x: f32) -> u8 {
        x as u8
    }
    fn narrow(whole: i32) -> u8 {
        whole as u8
    }
    fn color(k: usize) -> image::ExtendedColorType {
        if k == 1 {
            image::ExtendedColorType::L8
        } else {
            image::ExtendedColorType::Rgba8
        }
    }
    fn bytes<const K: usize>(v: Vec<[u8; K]>) -> Vec<u8> {
        v.into_flattened()
    }
}

impl Quantum for u16 {
    const TOP: f32 = 65535.0;
    fn cast(x: f32) -> u16 {
        x as u16
    }
    fn narrow(whole: i32) -> u16 {
        whole as u16
    }
    fn color(k: usize) -> image::ExtendedColorType {
        if k == 1 {
            image::ExtendedColorType::L16
        } else {
            image::ExtendedColorType::Rgba16
        }
    }
    fn bytes<const K: usize>(v: Vec<[u16; K]>) -> Vec<u8> {
        v.into_iter().flatten().flat_map(u16::to_ne_bytes).collect()
    }
}

/// How an 8- or 16-bit file stores the first `K` channels of a pixel (1 for a
/// grey file): sRGB-encoded colour channels for a colour output (`COLOR`),
/// every other channel clamped to 0..1; scaled, rounded. `COLOR` is a constant
/// so that the loop over a batch's lanes has no branch and compiles to vector code.
#[inline]
fn quantize<T: Quantum, const K: usize, const COLOR: bool>(p: [f32; 4]) -> [T; K] {
    let mut out = [T::default(); K];
    for (k, o) in out.iter_mut().enumerate() {
        *o = if COLOR && k < 3 {
            T::cast(round_quantized(patina_compiler::color::linear_to_srgb(p[k]) * T::TOP))
        } else {
            quantize_unit(p[k])
        };
    }
    out
}

/// `x` clamped to 0..1 (NaN to 0), scaled and rounded as [`round_quantized`]
/// rounds, in integer steps that vectorise (the float-to-int casts see only
/// finite values in range, so no saturation is needed).
#[inline]
fn quantize_unit<T: Quantum>(x: f32) -> T {
    // Not `clamp`, which keeps NaN: `f32::max` gives 0 for it.
    #[allow(clippy::manual_clamp)]
    let v = x.max(0.0).min(1.0) * T::TOP;
    // SAFETY: `v` is finite and in 0..=65535, inside i32's range.
    #[allow(unsafe_code)]
    let whole: i32 = unsafe { v.to_int_unchecked() };
    T::narrow(whole + i32::from(v - whole as f32 >= 0.5))
}

/// `pixels` quantized as [`quantize`] does, for an output that is colour or not.
fn quantize_all<T: Quantum, const K: usize>(pixels: &[[f32; 4]], is_color: bool) -> Vec<[T; K]> {
    if is_color {
        pixels.par_iter().map(|p| quantize::<T, K, true>(*p)).collect()
    } else {
        pixels.par_iter().map(|p| quantize::<T, K, false>(*p)).collect()
    }
}

/// A PNG file of a grid of quantized pixels (grey for one channel, RGBA for four).
fn png_file<T: Quantum, const K: usize>((w, h, pixels): (u32, u32, Vec<[T; K]>)) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let bytes = T::bytes(pixels);
    // Room for data that does not compress (noise): the bytes, a filter byte a row, the framing.
    let mut out = Vec::with_capacity(bytes.len() + bytes.len() / 256 + h as usize + 4096);
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&bytes, w, h, T::color(K))
        .map_err(|e| format!("cannot encode a PNG: {e}"))?;
    Ok(out)
}

/// Renders on the CPU, encoded as a `format` file. An 8- or 16-bit PNG is
/// quantized as its pixels are computed, with no float image in between; the
/// bytes are those [`Image::encode`] gives for the same render.
pub(crate) fn render_cpu_encoded(
    module: &Module,
    r: &Request,
    progress: &(dyn Fn(usize, usize) + Sync),
    format: FileFormat,
) -> Result<Vec<u8>, Error> {
    let (is_color, components) = output_of(module, r)?;
    match (format, components == 1) {
        (FileFormat::Png, true) => encoded_png::<u8, 1>(module, r, progress, is_color),
        (FileFormat::Png, false) => encoded_png::<u8, 4>(module, r, progress, is_color),
        (FileFormat::Png16, true) => encoded_png::<u16, 1>(module, r, progress, is_color),
        (FileFormat::Png16, false) => encoded_png::<u16, 4>(module, r, progress, is_color),
        _ => render_cpu_with_progress(module, r, progress)?.encode(format),
    }
}

/// [`render_cpu_encoded`]'s PNG of `K` channels of type `T`.
fn encoded_png<T: Quantum, const K: usize>(
    module: &Module,
    r: &Request,
    progress: &(dyn Fn(usize, usize) + Sync),
    is_color: bool,
) -> Result<Vec<u8>, Error> {
    let pixels = if is_color {
        render_cpu_pixels(module, r, progress, quantize::<T, K, true>)?
    } else {
        render_cpu_pixels(module, r, progress, quantize::<T, K, false>)?
    };
    let size = (r.width, r.height, r.slice_range().len() as u32);
    png_file(grid(size, pixels, [T::default(); K])).map_err(Error::Image)
}

/// The texture bound to each parameter of entry point `entry`, by index: an
/// error names a texture parameter without one, or one bound to a texture of
/// another shape.
pub(crate) fn bound_textures<'t>(
    module: &Module,
    entry: usize,
    textures: &'t [(usize, std::sync::Arc<Texture>)],
) -> Result<Vec<Option<&'t Texture>>, String> {
    use patina_compiler::tir::Type;
    let ep = module.entry_points.get(entry).ok_or("no such entry point")?;
    let mut out = vec![None; ep.params.len()];
    for (i, p) in ep.params.iter().enumerate() {
        let Type::Texture(kind) = module.ty(p.ty) else { continue };
        let Some((_, t)) = textures.iter().find(|(k, _)| *k == i) else {
            return Err(format!("texture parameter `{}` has no image bound", p.name));
        };
        let want = Shape::of(kind);
        if t.shape != want {
            return Err(format!(
                "texture parameter `{}` is a {} but the image bound to it is a {}",
                p.name,
                kind.name(),
                t.shape.kind().name()
            ));
        }
        if t.summed_area != p.color_space.is_summed_area() {
            let (want, got) =
                if t.summed_area { ("an image", "a summed-area table") } else { ("a summed-area table", "an image") };
            return Err(format!("texture parameter `{}` takes {want} but {got} is bound to it", p.name));
        }
        out[i] = Some(&**t);
    }
    Ok(out)
}

/// Refuses sizes outside the limits and slice ranges outside the volume.
pub(crate) fn check_size(r: &Request) -> Result<(), String> {
    for (what, v) in [("width", r.width), ("height", r.height), ("depth", r.depth)] {
        if v == 0 || v > MAX_SIDE {
            return Err(format!("{what} must be between 1 and {MAX_SIDE}, got {v}"));
        }
    }
    let total = u64::from(r.width) * u64::from(r.height) * u64::from(r.depth);
    if total > MAX_PIXELS {
        return Err(format!("{total} pixels is more than the limit of {MAX_PIXELS}"));
    }
    let sl = r.slice_range();
    if sl.start >= sl.end || sl.end > r.depth {
        return Err(format!("slices {}..{} are not a nonempty range within 0..{}", sl.start, sl.end, r.depth));
    }
    Ok(())
}

/// The pixel of lane `lane` in the batch at column `x0`, row `y0`: lanes form 2x2
/// quads (lanes 4k..4k+3 are (x, y), (x+1, y), (x, y+1), (x+1, y+1)) along a strip of two rows.
pub(crate) fn lane_pixel(x0: u32, y0: u32, lane: usize) -> (u32, u32) {
    let (q, i) = (lane / 4, lane % 4);
    (x0 + 2 * q as u32 + (i as u32 & 1), y0 + (i as u32 >> 1))
}

/// The built-in inputs of a `w x h x d` render's batches: `uv` and `position`
/// at pixel centres `(i + 0.5) / n`, `position.z` the slice's centre for a
/// volume (0 otherwise). Each batch column's `u` lanes are laid out once per
/// render (lanes as [`lane_pixel`] places them; quads at the right edge reach
/// beyond the image), each strip's `v` lanes once per strip.
pub(crate) struct Centres {
    /// The `u` of every lane, per batch column (`x0 / (LANES / 2)`).
    columns: Vec<[f32; LANES]>,
    height: u32,
    depth: u32,
    volume: bool,
}

/// The centre of pixel `i` of `n`, as the GPU's fragment entry point computes it.
fn centre(n: u32, i: u32) -> f32 {
    (i as f32 + 0.5) / n as f32
}

impl Centres {
    pub(crate) fn new((w, h, d): (u32, u32, u32), volume: bool) -> Centres {
        let columns = (0..w.div_ceil(LANES as u32 / 2))
            .map(|c| {
                let x0 = c * LANES as u32 / 2;
                std::array::from_fn(|lane| centre(w, lane_pixel(x0, 0, lane).0))
            })
            .collect();
        Centres { columns, height: h, depth: d, volume }
    }

    /// The inputs of the strip of rows `y0` and `y0 + 1` of slice `z` at
    /// `time`, before [`Centres::fill`] places a batch in it.
    pub(crate) fn strip(&self, time: f32, z: u32, y0: u32) -> Inputs {
        let mut inputs = Inputs { time, ..Inputs::default() };
        let wz = if self.volume { (z as f32 + 0.5) / self.depth as f32 } else { 0.0 };
        inputs.position[2] = [wz; LANES];
        let v = std::array::from_fn(|lane| centre(self.height, lane_pixel(0, y0, lane).1));
        inputs.uv[1] = v;
        inputs.position[1] = v;
        inputs
    }

    /// `uv.x` and `position.x` of the batch at column `x0` of its strip.
    pub(crate) fn fill(&self, inputs: &mut Inputs, x0: u32) {
        let u = &self.columns[x0 as usize / (LANES / 2)];
        inputs.uv[0] = *u;
        inputs.position[0] = *u;
    }
}

/// Writes a batch's result (`N` words per lane) into its strip of two rows
/// (one at the image's bottom edge) from column `x0`: each pixel widened to
/// RGBA as the fragment entry point does, then `encode`d.
fn scatter<const N: usize, P: Copy>(
    out: &[u32],
    strip: &mut [MaybeUninit<P>],
    x0: u32,
    w: u32,
    encode: &impl Fn([f32; 4]) -> P,
) {
    let c = |k: usize, lane: usize| f32::from_bits(out[k * LANES + lane]);
    let rgba = |lane: usize| match N {
        1 => [c(0, lane), c(0, lane), c(0, lane), 1.0],
        2 => [c(0, lane), c(1, lane), 0.0, 1.0],
        3 => [c(0, lane), c(1, lane), c(2, lane), 1.0],
        _ => [c(0, lane), c(1, lane), c(2, lane), c(3, lane)],
    };
    // Every lane encoded in lane order (one loop the compiler can vectorise), then placed.
    let mut encoded = [MaybeUninit::<P>::uninit(); LANES];
    for (lane, e) in encoded.iter_mut().enumerate() {
        e.write(encode(rgba(lane)));
    }
    let (w, x0) = (w as usize, x0 as usize);
    let (top, bottom) = strip.split_at_mut(w);
    // Column x0 + 2q + i is lane 4q + i of the top row and 4q + 2 + i of the bottom one.
    let end = (x0 + LANES / 2).min(w);
    for (k, px) in top[x0..end].iter_mut().enumerate() {
        *px = encoded[4 * (k / 2) + (k & 1)];
    }
    if !bottom.is_empty() {
        for (k, px) in bottom[x0..end].iter_mut().enumerate() {
            *px = encoded[4 * (k / 2) + 2 + (k & 1)];
        }
    }
}

/// What an entry point's output is: colour or data, and its components (1 to 4).
pub(crate) fn output_of(module: &Module, r: &Request) -> Result<(bool, u32), Error> {
    let ep = module.entry_points.get(r.entry).ok_or_else(|| Error::Request("no such entry point".into()))?;
    Ok((ep.output_is_color, interp::words(module, ep.output)))
}

/// Renders on the CPU, calling `progress(done, total)` as strips of pixels finish
/// (from worker threads, in no particular order).
pub(crate) fn render_cpu_with_progress(
    module: &Module,
    r: &Request,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Image, Error> {
    let (is_color, components) = output_of(module, r)?;
    let pixels = render_cpu_pixels(module, r, progress, |p| p)?;
    let depth = r.slice_range().len() as u32;
    Ok(Image { width: r.width, height: r.height, depth, pixels, is_color, components })
}

/// Renders on the CPU into one `P` per pixel, `encode`d from its RGBA as
/// [`scatter`] widens it: slice after slice, row-major from the top-left.
/// Every pixel is written once, by the strip that covers it; nothing is
/// written before (no zeroed image: the first touch of its pages is the result).
pub(crate) fn render_cpu_pixels<P: Copy + Send>(
    module: &Module,
    r: &Request,
    progress: &(dyn Fn(usize, usize) + Sync),
    encode: impl Fn([f32; 4]) -> P + Sync,
) -> Result<Vec<P>, Error> {
    check_size(r).map_err(Error::Request)?;
    let ep = module.entry_points.get(r.entry).ok_or_else(|| Error::Request("no such entry point".into()))?;
    let textures = bound_textures(module, r.entry, &r.textures).map_err(Error::Parameter)?;
    let program = Program::new(module);
    let uniforms = interp::uniform_words(module, r.entry, &r.overrides);
    let out_words = interp::words(module, ep.output) as usize;
    let (w, h, d) = (r.width, r.height, r.depth);
    // The image, cut into strips of two rows (one quad high) that threads fill in place.
    let range = r.slice_range();
    let count = w as usize * h as usize * range.len();
    let mut pixels: Vec<P> = Vec::with_capacity(count);
    let mut strips: Vec<(u32, u32, &mut [MaybeUninit<P>])> = Vec::new();
    for (z, slice) in range.clone().zip(pixels.spare_capacity_mut()[..count].chunks_mut(w as usize * h as usize)) {
        for (s, rows) in slice.chunks_mut(2 * w as usize).enumerate() {
            strips.push((z, 2 * s as u32, rows));
        }
    }
    let total = strips.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let centres = Centres::new((w, h, d), ep.kind == EntryKind::Volume);
    let result: Result<(), EvalError> = strips.into_par_iter().try_for_each_init(
        || (interp::Workspace::default(), Vec::new()),
        |(ws, out), (z, y0, row)| {
            let mut inputs = centres.strip(r.time, z, y0);
            for x0 in (0..w).step_by(LANES / 2) {
                centres.fill(&mut inputs, x0);
                interp::eval_batch_into(&program, r.entry, &uniforms, &textures, &inputs, r.step_budget, ws, out)?;
                match out_words {
                    1 => scatter::<1, P>(out, row, x0, w, &encode),
                    2 => scatter::<2, P>(out, row, x0, w, &encode),
                    3 => scatter::<3, P>(out, row, x0, w, &encode),
                    _ => scatter::<4, P>(out, row, x0, w, &encode),
                }
            }
            let finished = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(finished, total);
            Ok(())
        },
    );
    result?;
    // SAFETY: the strips cover `pixels`' first `count` slots (the slices'
    // chunks, cut into rows), and every strip writes each of its slots: its
    // batches step across all `w` columns, and `scatter` writes columns
    // `x0..min(x0 + LANES / 2, w)` of each of the strip's rows. An error
    // returned above, before this point.
    #[allow(unsafe_code)]
    unsafe {
        pixels.set_len(count);
    }
    Ok(pixels)
}

/// Evaluates an entry point at given points: `uv` for a texture, `(u, v, w)`
/// positions for a volume, with textures bound to its texture parameters.
/// Each point fills a quad of its own, so derivatives at an isolated point
/// are zero.
pub(crate) fn eval_points_with(
    module: &Module,
    entry: usize,
    points: &[[f32; 3]],
    overrides: &[(usize, ConstValue)],
    textures: &[(usize, std::sync::Arc<Texture>)],
) -> Result<Vec<Vec<f32>>, Error> {
    let ep = module.entry_points.get(entry).ok_or_else(|| Error::Request("no such entry point".into()))?;
    let bound = bound_textures(module, entry, textures).map_err(Error::Parameter)?;
    let program = Program::new(module);
    let uniforms = interp::uniform_words(module, entry, overrides);
    let n = interp::words(module, ep.output) as usize;
    let mut results = Vec::new();
    let mut ws = interp::Workspace::default();
    for chunk in points.chunks(LANES / 4) {
        let mut inputs = Inputs::default();
        for (q, p) in chunk.iter().enumerate() {
            for i in 0..4 {
                let lane = q * 4 + i;
                inputs.uv[0][lane] = p[0];
                inputs.uv[1][lane] = p[1];
                inputs.position[0][lane] = p[0];
                inputs.position[1][lane] = p[1];
                inputs.position[2][lane] = p[2];
                inputs.normal[2][lane] = 1.0;
            }
        }
        let out = interp::eval_batch(&program, entry, &uniforms, &bound, &inputs, interp::STEP_BUDGET, &mut ws)?;
        for q in 0..chunk.len() {
            results.push((0..n).map(|k| f32::from_bits(out[k * LANES + q * 4])).collect());
        }
    }
    Ok(results)
}

/// Finds parameter `name` of entry point `entry` and parses `text` as its value,
/// refusing unknown names, wrong types and values outside the declared range.
pub(crate) fn param_value(
    module: &Module,
    entry: usize,
    name: &str,
    text: &str,
) -> Result<(usize, ConstValue), String> {
    let ep = &module.entry_points[entry];
    let Some(i) = ep.params.iter().position(|p| p.name == name.trim()) else {
        let names: Vec<&str> = ep.params.iter().map(|p| p.name.as_str()).collect();
        let list = if names.is_empty() {
            "it has none".to_string()
        } else {
            format!("its parameters are: {}", names.join(", "))
        };
        return Err(format!("`{}` has no parameter `{name}`; {list}", ep.name));
    };
    let p = &ep.params[i];
    let v = parse_value(module, p.ty, text).map_err(|e| format!("{name}: {e}"))?;
    if let (Some((lo, hi)), Some(x)) = (p.range, v.as_f64()) {
        if x < lo || x > hi {
            return Err(format!("{name}: {x} is outside the parameter's range {}..{}", lo as f32, hi as f32));
        }
    }
    Ok((i, v))
}

/// `n` floats written as `0.1,0.2,0.3` or, for 3 or 4 components, as a colour
/// `#rrggbb` / `#rrggbbaa` whose colour digits are sRGB-encoded (decoded here to
/// linear; alpha stays linear), as Patina's colour literals are.
pub(crate) fn parse_floats(text: &str, n: usize) -> Result<Vec<f32>, String> {
    let text = text.trim();
    if let Some(hex) = text.strip_prefix('#') {
        let digits = hex.len() / 2;
        if (hex.len() == 6 || hex.len() == 8) && n == digits && hex.chars().all(|c| c.is_ascii_hexdigit()) {
            return Ok((0..digits)
                .map(|i| {
                    let v = f32::from(u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap_or(0)) / 255.0;
                    if i < 3 {
                        patina_compiler::color::srgb_to_linear(v)
                    } else {
                        v
                    }
                })
                .collect());
        }
        return Err(format!("`{text}` is not a colour for a {n}-component vector"));
    }
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != n {
        return Err(format!("expected {n} comma-separated components, got {}", parts.len()));
    }
    parts
        .iter()
        .map(|p| {
            p.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{}` is not a float", p.trim()))
        })
        .collect()
}

/// Parses a parameter value written on the command line for a parameter of
/// type `ty`: `8`, `0.5`, `true`, `#e8e0d0`, `0.1,0.2`.
pub(crate) fn parse_value(module: &Module, ty: patina_compiler::tir::TypeId, text: &str) -> Result<ConstValue, String> {
    let scalar = |s: Scalar, t: &str| -> Result<ConstValue, String> {
        let t = t.trim();
        match s {
            Scalar::Float => t
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .map(ConstValue::Float)
                .ok_or_else(|| format!("`{t}` is not a float")),
            Scalar::Int => t.parse::<i32>().map(ConstValue::Int).map_err(|_| format!("`{t}` is not an int")),
            Scalar::Uint => {
                t.trim_end_matches('u').parse::<u32>().map(ConstValue::Uint).map_err(|_| format!("`{t}` is not a uint"))
            }
            Scalar::Bool => match t {
                "true" | "1" => Ok(ConstValue::Bool(true)),
                "false" | "0" => Ok(ConstValue::Bool(false)),
                _ => Err(format!("`{t}` is not a bool (true or false)")),
            },
        }
    };
    match module.ty(ty) {
        Type::Scalar(s) => scalar(s, text),
        Type::Vector { size, scalar: Scalar::Float } => {
            let parts = parse_floats(text, usize::from(size))?;
            Ok(ConstValue::Composite(ty, parts.into_iter().map(ConstValue::Float).collect()))
        }
        Type::Vector { size, scalar: s } => {
            if text.trim_start().starts_with('#') {
                return Err(format!("`{text}` is not a colour for a {size}-component vector"));
            }
            let parts: Vec<&str> = text.split(',').collect();
            if parts.len() != usize::from(size) {
                return Err(format!("expected {size} comma-separated components, got {}", parts.len()));
            }
            Ok(ConstValue::Composite(ty, parts.into_iter().map(|p| scalar(s, p)).collect::<Result<_, _>>()?))
        }
        _ => Err(format!("parameters of type `{}` cannot be set from the command line", module.type_name(ty))),
    }
}

/// The value of an expression with the standard library in scope, as
/// `(type, text)`; an error holds the diagnostics. The expression's type is
/// found by trying each value type in turn, `int` first: as in the language, an
/// integer literal nothing else decides is an `int` (`-7 % 3` is `-1`).
pub(crate) fn eval_expression(expr: &str) -> Result<(String, String), Error> {
    const TYPES: &[&str] = &[
        "int", "float", "uint", "bool", "vec2", "vec3", "vec4", "ivec2", "ivec3", "ivec4", "uvec2", "uvec3", "uvec4",
        "bvec2", "bvec3", "bvec4", "mat2", "mat3", "mat4",
    ];
    // Every module by name (`noise::perlin`; `color` is also a type, so its module is
    // `colors::linear_to_srgb`), and math, noise and hash unqualified too.
    let mut prelude: String = patina_stdlib::MODULES
        .iter()
        .map(|(m, _)| if *m == "color" { "use std::color as colors;\n".into() } else { format!("use std::{m};\n") })
        .collect();
    prelude.push_str("use std::math::*;\nuse std::noise::*;\nuse std::hash::*;\n");
    let mut first: Option<crate::error::Diagnostics> = None;
    for ty in TYPES {
        let head = format!("{prelude}fn eval_expression() -> {ty} {{\n    ");
        let src = format!("{head}{expr}\n}}\n");
        let c = patina_compiler::check("<expr>", &src, &mut patina_compiler::NoModules);
        if !c.has_errors() {
            let (fid, f) = c
                .module
                .functions
                .iter()
                .find(|(_, f)| f.name == "eval_expression" && f.module == "main")
                .ok_or_else(|| Error::Internal("the probe function is missing".into()))?;
            let program = Program::new(&c.module);
            let words = interp::eval_function(&program, fid, &Inputs::default())?;
            return Ok((c.module.type_name(f.ret), interp::format_value(&c.module, f.ret, &words, 0)));
        }
        let only_type_mismatch =
            c.diagnostics.iter().filter(|d| d.is_error()).all(|d| d.code == patina_compiler::Code::TypeMismatch);
        if first.is_none() {
            first = Some(in_expression(c, head.len(), expr));
        }
        if !only_type_mismatch {
            break;
        }
    }
    match first {
        Some(d) => Err(Error::Compile(Box::new(d))),
        None => Err(Error::Internal("no expression type was tried".into())),
    }
}

/// The diagnostics of the wrapper `eval_expression` checks, with their
/// positions in the expression itself (`offset` is where it starts in the
/// wrapper); a position outside it points at the whole expression.
fn in_expression(c: patina_compiler::Compilation, offset: usize, expr: &str) -> crate::error::Diagnostics {
    use patina_compiler::span::{FileId, SourceFile, Span};
    let root = FileId(0);
    let shift = |l: &mut patina_compiler::diagnostic::Label| {
        if l.file != root {
            return;
        }
        let (start, end) = (l.span.start as usize, l.span.end as usize);
        l.span = if start >= offset && end <= offset + expr.len() {
            Span::new(start - offset, end - offset)
        } else {
            Span::new(0, expr.len())
        };
    };
    let mut list = c.diagnostics;
    for d in &mut list {
        shift(&mut d.primary);
        d.secondary.iter_mut().for_each(shift);
    }
    let mut sources = c.sources;
    sources.replace(root, SourceFile::new("<expr>", expr));
    crate::error::Diagnostics { sources, list }
}

/// `x.round()` for the quantized values written to 8- and 16-bit files (`x`
/// in [0, 65535], or NaN), without the libm call `f32::round` compiles to on
/// x86-64: the whole part, plus one where the fraction is at least a half
/// (the subtraction is exact). Out of that range it still gives the same
/// byte after the saturating cast: a negative value and NaN give 0.
fn round_quantized(x: f32) -> f32 {
    let whole = x as i32 as f32;
    if x - whole >= 0.5 {
        whole + 1.0
    } else {
        whole
    }
}

#[cfg(test)]
mod tests {
    use super::round_quantized;

    #[test]
    fn quantize_unit_is_clamp_then_round() {
        let mut xs = vec![f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 0.0, 1.0, 2.0, -1.0];
        xs.extend((0..0x3f90_0000u32).step_by(97).map(f32::from_bits));
        xs.extend((0..1 << 17).map(|k| k as f32 / 131_072.0));
        for x in xs {
            let clamped = x.clamp(0.0, 1.0);
            assert_eq!(super::quantize_unit::<u8>(x), round_quantized(clamped * 255.0) as u8, "{x:e}");
            assert_eq!(super::quantize_unit::<u16>(x), round_quantized(clamped * 65535.0) as u16, "{x:e}");
        }
    }

    #[test]
    fn round_quantized_is_round_on_every_quantized_value() {
        // Every half-integer of the 16-bit range and the floats either side of it,
        // then a spread of bit patterns from 0 to 70000, NaN and negatives.
        let mut xs = vec![f32::NAN, -0.0, -0.3, -0.7, -1.5, 0.0];
        for k in 0..65536u32 {
            let half = k as f32 + 0.5;
            xs.extend([half, half.next_up(), half.next_down(), k as f32, (k as f32).next_up(), (k as f32).next_down()]);
        }
        xs.extend((0..70000.0f32.to_bits()).step_by(4099).map(f32::from_bits));
        for x in xs {
            let (a, b) = (round_quantized(x), x.round());
            assert!(a as u16 == b as u16 && a as u8 == b as u8, "{x}: {a} vs {b}");
            if x > 0.0 {
                assert_eq!(a.to_bits(), b.to_bits(), "{x}");
            }
        }
    }
}
