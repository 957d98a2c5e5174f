//! Baking a render into a GPU texture file: a mip chain built in linear light
//! (with coverage kept for alpha-tested content), stored uncompressed or
//! block-compressed (BC1-BC7 through `intel_tex_2`'s ISPC encoders), in DDS
//! or KTX2, with a per-level quality report.
//!
//! Values are stored as the format says: `-srgb` formats and YCoCg hold
//! sRGB-encoded colour, the others the render's values (colour in linear RGB,
//! data as it is). The report compares each stored level, decoded again,
//! with the same level before quantization: PSNR over the channels the
//! format keeps, with a peak of 1.
//!
//! YCoCg (`--ycocg`, BC3 only) stores `(Co + 0.5, Cg + 0.5, 0, Y)` of the
//! sRGB-encoded colour, luma in alpha where BC3 spends its best-coded
//! channel; `tex::decode_ycocg` turns a sample back into linear RGB in the
//! shader that reads it. Two-channel BC5 stores a normal map's x and y;
//! `surface::decode_normal_xy` rebuilds z.

use crate::blocks::Block;
use crate::error::Error;
use crate::render::Image;
use crate::texture::{srgb_to_linear, Level, Shape, Texture};
use patina_compiler::tir::ColorSpace;

/// How a baked texture stores its texels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// 8 bits per channel, as computed (clamped to 0..1).
    Rgba8,
    /// 8 bits per channel, colour sRGB-encoded.
    Rgba8Srgb,
    /// Half floats, linear.
    Rgba16f,
    /// 32-bit floats, linear.
    Rgba32f,
    /// BC1: RGB at 4 bits a texel.
    Bc1,
    /// BC1 with sRGB-encoded colour.
    Bc1Srgb,
    /// BC3: RGBA at 8 bits a texel.
    Bc3,
    /// BC3 with sRGB-encoded colour.
    Bc3Srgb,
    /// BC4: one channel at 4 bits a texel.
    Bc4,
    /// BC5: two channels (a normal map's x and y) at 8 bits a texel.
    Bc5,
    /// BC6H: unsigned half-float RGB at 8 bits a texel.
    Bc6h,
    /// BC7: RGBA at 8 bits a texel.
    Bc7,
    /// BC7 with sRGB-encoded colour.
    Bc7Srgb,
}

const NAMES: [(Format, &str); 13] = [
    (Format::Rgba8, "rgba8"),
    (Format::Rgba8Srgb, "rgba8-srgb"),
    (Format::Rgba16f, "rgba16f"),
    (Format::Rgba32f, "rgba32f"),
    (Format::Bc1, "bc1"),
    (Format::Bc1Srgb, "bc1-srgb"),
    (Format::Bc3, "bc3"),
    (Format::Bc3Srgb, "bc3-srgb"),
    (Format::Bc4, "bc4"),
    (Format::Bc5, "bc5"),
    (Format::Bc6h, "bc6h"),
    (Format::Bc7, "bc7"),
    (Format::Bc7Srgb, "bc7-srgb"),
];

impl Format {
    pub(crate) fn parse_name(name: &str) -> Result<Format, String> {
        NAMES.iter().find(|(_, n)| *n == name).map(|(f, _)| *f).ok_or_else(|| {
            let all: Vec<&str> = NAMES.iter().map(|(_, n)| *n).collect();
            format!("unknown format `{name}`; the formats are: {}", all.join(", "))
        })
    }

    /// The format's name as `patina bake --format` takes it.
    pub fn name(self) -> &'static str {
        NAMES.iter().find(|(f, _)| *f == self).map_or("?", |(_, n)| n)
    }

    /// Whether the format is block-compressed (BC1-BC7).
    pub fn is_compressed(self) -> bool {
        self.block().is_some()
    }

    /// Whether colour is stored sRGB-encoded (and decoded by the GPU's sampler).
    pub fn is_srgb(self) -> bool {
        matches!(self, Format::Rgba8Srgb | Format::Bc1Srgb | Format::Bc3Srgb | Format::Bc7Srgb)
    }

    /// The block compression, if any.
    pub(crate) fn block(self) -> Option<Block> {
        match self {
            Format::Bc1 | Format::Bc1Srgb => Some(Block::Bc1),
            Format::Bc3 | Format::Bc3Srgb => Some(Block::Bc3),
            Format::Bc4 => Some(Block::Bc4 { signed: false }),
            Format::Bc5 => Some(Block::Bc5 { signed: false }),
            Format::Bc6h => Some(Block::Bc6h { signed: false }),
            Format::Bc7 | Format::Bc7Srgb => Some(Block::Bc7),
            Format::Rgba8 | Format::Rgba8Srgb | Format::Rgba16f | Format::Rgba32f => None,
        }
    }

    /// The channels the format keeps, of r, g, b, a.
    pub fn channels(self) -> usize {
        match self {
            Format::Bc4 => 1,
            Format::Bc5 => 2,
            Format::Bc1 | Format::Bc1Srgb | Format::Bc6h => 3,
            _ => 4,
        }
    }

    /// Bytes of a `w x h` image.
    pub fn level_bytes(self, w: u32, h: u32) -> usize {
        let texels = w as usize * h as usize;
        match self.block() {
            Some(b) => w.div_ceil(4) as usize * h.div_ceil(4) as usize * b.bytes(),
            None => {
                texels
                    * match self {
                        Format::Rgba16f => 8,
                        Format::Rgba32f => 16,
                        _ => 4,
                    }
            }
        }
    }

    /// The KTX2 `vkFormat` of this format.
    pub fn ktx2(self) -> ktx2::Format {
        use ktx2::Format as K;
        match self {
            Format::Rgba8 => K::R8G8B8A8_UNORM,
            Format::Rgba8Srgb => K::R8G8B8A8_SRGB,
            Format::Rgba16f => K::R16G16B16A16_SFLOAT,
            Format::Rgba32f => K::R32G32B32A32_SFLOAT,
            Format::Bc1 => K::BC1_RGBA_UNORM_BLOCK,
            Format::Bc1Srgb => K::BC1_RGBA_SRGB_BLOCK,
            Format::Bc3 => K::BC3_UNORM_BLOCK,
            Format::Bc3Srgb => K::BC3_SRGB_BLOCK,
            Format::Bc4 => K::BC4_UNORM_BLOCK,
            Format::Bc5 => K::BC5_UNORM_BLOCK,
            Format::Bc6h => K::BC6H_UFLOAT_BLOCK,
            Format::Bc7 => K::BC7_UNORM_BLOCK,
            Format::Bc7Srgb => K::BC7_SRGB_BLOCK,
        }
    }

    /// The DXGI format a DDS file of this format records.
    pub fn dxgi(self) -> ddsfile::DxgiFormat {
        use ddsfile::DxgiFormat as D;
        match self {
            Format::Rgba8 => D::R8G8B8A8_UNorm,
            Format::Rgba8Srgb => D::R8G8B8A8_UNorm_sRGB,
            Format::Rgba16f => D::R16G16B16A16_Float,
            Format::Rgba32f => D::R32G32B32A32_Float,
            Format::Bc1 => D::BC1_UNorm,
            Format::Bc1Srgb => D::BC1_UNorm_sRGB,
            Format::Bc3 => D::BC3_UNorm,
            Format::Bc3Srgb => D::BC3_UNorm_sRGB,
            Format::Bc4 => D::BC4_UNorm,
            Format::Bc5 => D::BC5_UNorm,
            Format::Bc6h => D::BC6H_UF16,
            Format::Bc7 => D::BC7_UNorm,
            Format::Bc7Srgb => D::BC7_UNorm_sRGB,
        }
    }
}

/// What to bake.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// How the texels are stored.
    pub format: Format,
    /// A full mip chain, else level 0 only.
    pub mips: bool,
    /// Store colour as YCoCg in BC3 (see the module documentation).
    pub ycocg: bool,
    /// The content is alpha-tested at 0.5: mip levels keep level 0's coverage.
    pub cutout: bool,
}

/// A baked texture: its levels in the format's bytes, and the values each
/// level held before it was quantized or compressed.
#[derive(Clone, Debug)]
pub struct Baked {
    /// How the texels are stored.
    pub format: Format,
    /// Colour is stored as YCoCg in BC3.
    pub ycocg: bool,
    /// Level 0's width.
    pub width: u32,
    /// Level 0's height.
    pub height: u32,
    /// 1 for a 2D texture; the depth of a volume, which mip levels halve too.
    pub depth: u32,
    /// Level 0 first; a volume's slices one after another.
    pub levels: Vec<Vec<u8>>,
    /// The stored values of each level before encoding (sRGB-encoded or YCoCg as the format says).
    pub reference: Vec<Level>,
}

/// One line of the quality report.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelReport {
    /// The level, 0 the largest.
    pub level: usize,
    /// Its width.
    pub width: u32,
    /// Its height.
    pub height: u32,
    /// Its depth; 1 for a 2D texture.
    pub depth: u32,
    /// Bytes stored.
    pub bytes: usize,
    /// Bits stored per texel.
    pub bits_per_texel: f64,
    /// Against the level before encoding; infinite when equal.
    pub psnr: f64,
    /// Mean SSIM over 8 x 8 windows (the `image-compare` crate) of the 8-bit
    /// stored values, the lowest of the channels; for 2D levels of 8 x 8 and up.
    pub ssim: Option<f64>,
}

/// Baking as the runtime's API: every failure is an [`Error::Bake`].
impl Baked {
    /// Bakes a rendered image as `options` say, calling `progress(done, total)`
    /// as levels are encoded.
    ///
    /// ```
    /// use patina_runtime::{Backend, BakeFormat, BakeOptions, Baked, Program, Runtime};
    /// let p = Program::compile("t.ptn", "texture t() -> color { color(uv.x, uv.y, 0.5) }").unwrap();
    /// let image = p.render(&Runtime::cpu(), Backend::Cpu, &p.request("t", 32, 32).unwrap()).unwrap();
    /// let options = BakeOptions { format: BakeFormat::Bc7Srgb, mips: true, ycocg: false, cutout: false };
    /// let baked = Baked::new(&image, &options, &|_, _| {}).unwrap();
    /// assert_eq!(baked.levels.len(), 6); // 32, 16, 8, 4, 2, 1
    /// assert!(baked.report().unwrap()[0].psnr > 40.0);
    /// let dds = baked.to_dds().unwrap();
    /// assert_eq!(&dds[..4], b"DDS ");
    /// ```
    pub fn new(image: &Image, options: &Options, progress: &dyn Fn(usize, usize)) -> Result<Baked, Error> {
        bake_image(image, options, progress).map_err(Error::Bake)
    }

    /// The quality of every level: size, bits per texel, PSNR and SSIM.
    pub fn report(&self) -> Result<Vec<LevelReport>, Error> {
        report(self).map_err(Error::Bake)
    }

    /// The texture as a DDS file (DX10 header).
    pub fn to_dds(&self) -> Result<Vec<u8>, Error> {
        to_dds(self).map_err(Error::Bake)
    }

    /// The texture as a KTX2 file.
    pub fn to_ktx2(&self) -> Result<Vec<u8>, Error> {
        to_ktx2(self).map_err(Error::Bake)
    }

    /// Level `i` decoded again, as the stored values (sRGB-encoded or YCoCg as the format says).
    pub fn decode_level(&self, i: usize) -> Result<Vec<[f32; 4]>, Error> {
        decode_level(self, i).map_err(Error::Bake)
    }

    /// Level 0 in linear light, as a texture bound from the baked file reads it.
    pub fn level0_linear(&self) -> Result<Vec<[f32; 4]>, Error> {
        level0_linear(self).map_err(Error::Bake)
    }
}

impl Format {
    /// The format called `name` (`rgba8`, `bc7-srgb`, ...; see [`Format::name`]).
    pub fn from_name(name: &str) -> Result<Format, Error> {
        Format::parse_name(name).map_err(Error::Bake)
    }
}

/// sRGB-encoded RGB to `(Co + 0.5, Cg + 0.5, 0, Y)`.
pub(crate) fn to_ycocg(rgb: [f32; 3]) -> [f32; 4] {
    let [r, g, b] = rgb;
    let y = 0.25 * r + 0.5 * g + 0.25 * b;
    let co = 0.5 * r - 0.5 * b;
    let cg = -0.25 * r + 0.5 * g - 0.25 * b;
    [co + 0.5, cg + 0.5, 0.0, y]
}

/// The inverse of [`to_ycocg`] (the decode `tex::decode_ycocg` does, before its sRGB decoding).
pub(crate) fn from_ycocg(t: [f32; 4]) -> [f32; 3] {
    let (co, cg, y) = (t[0] - 0.5, t[1] - 0.5, t[3]);
    [y + co - cg, y + cg, y - co - cg]
}

/// Bakes `image` (a render: linear RGBA, a volume's slices one after another).
/// `progress(done, total)` is called as levels finish.
pub(crate) fn bake_image(image: &Image, opts: &Options, progress: &dyn Fn(usize, usize)) -> Result<Baked, String> {
    if opts.ycocg && !matches!(opts.format, Format::Bc3 | Format::Rgba8) {
        return Err(format!("YCoCg is stored in bc3 (or rgba8 to compare), not {}", opts.format.name()));
    }
    let shape = if image.depth > 1 { Shape::D3 } else { Shape::D2 };
    let space = if opts.cutout { ColorSpace::Cutout } else { ColorSpace::Linear };
    let texture = Texture::build(shape, image.width, image.height, image.depth, image.pixels.clone(), space)?;
    let mut levels = texture.levels;
    if !opts.mips {
        levels.truncate(1);
    }
    let srgb = opts.format.is_srgb() || opts.ycocg;
    let reference: Vec<Level> = levels
        .into_iter()
        .map(|l| {
            let texels = l
                .texels
                .iter()
                .map(|t| {
                    let rgb = if srgb {
                        [0, 1, 2].map(|k| patina_compiler::color::linear_to_srgb(t[k]))
                    } else {
                        [t[0], t[1], t[2]]
                    };
                    if opts.ycocg {
                        to_ycocg(rgb)
                    } else {
                        [rgb[0], rgb[1], rgb[2], t[3]]
                    }
                })
                .collect();
            Level { texels, ..l }
        })
        .collect();
    let total = reference.len();
    let mut encoded = Vec::with_capacity(total);
    for (i, l) in reference.iter().enumerate() {
        encoded.push(encode_level(opts.format, l)?);
        progress(i + 1, total);
    }
    Ok(Baked {
        format: opts.format,
        ycocg: opts.ycocg,
        width: image.width,
        height: image.height,
        depth: image.depth,
        levels: encoded,
        reference,
    })
}

/// Quantizes to 8 bits, rounding to nearest.
fn unorm8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// Slice `z` of `l` (all of a 2D level) padded by repeating its last row and
/// column to whole 4 x 4 blocks, each texel's bytes written by `texel`.
fn padded_slice(l: &Level, z: u32, texel: impl Fn(&[f32; 4], &mut Vec<u8>)) -> (u32, u32, Vec<u8>) {
    let (pw, ph) = (l.width.div_ceil(4) * 4, l.height.div_ceil(4) * 4);
    let mut out = Vec::new();
    for y in 0..ph {
        for x in 0..pw {
            let (sx, sy) = (x.min(l.width - 1), y.min(l.height - 1));
            texel(&l.texels[((z * l.height + sy) * l.width + sx) as usize], &mut out);
        }
    }
    (pw, ph, out)
}

/// A texel's first `n` channels as 8-bit unorm bytes.
fn unorm8_channels(n: usize) -> impl Fn(&[f32; 4], &mut Vec<u8>) {
    move |t, out| out.extend(t[..n].iter().map(|&c| unorm8(c)))
}

fn encode_level(format: Format, l: &Level) -> Result<Vec<u8>, String> {
    use intel_tex_2::{bc1, bc3, bc4, bc5, bc6h, bc7, RSurface, RgSurface, RgbaSurface};
    let mut out = Vec::with_capacity(format.level_bytes(l.width, l.height) * l.depth as usize);
    match format {
        Format::Rgba8 | Format::Rgba8Srgb => {
            out.extend(l.texels.iter().flat_map(|t| t.map(unorm8)));
        }
        Format::Rgba16f => {
            out.extend(l.texels.iter().flat_map(|t| t.map(|c| half::f16::from_f32(c).to_le_bytes())).flatten());
        }
        Format::Rgba32f => {
            out.extend(l.texels.iter().flat_map(|t| t.map(f32::to_le_bytes)).flatten());
        }
        _ => {
            for z in 0..l.depth {
                let blocks = match format {
                    Format::Bc4 => {
                        let (w, h, data) = padded_slice(l, z, unorm8_channels(1));
                        bc4::compress_blocks(&RSurface { data: &data, width: w, height: h, stride: w })
                    }
                    Format::Bc5 => {
                        let (w, h, data) = padded_slice(l, z, unorm8_channels(2));
                        bc5::compress_blocks(&RgSurface { data: &data, width: w, height: h, stride: w * 2 })
                    }
                    Format::Bc6h => {
                        // Half floats, 8 bytes a texel; BC6H's unsigned variant keeps values from 0 up.
                        let (w, h, data) = padded_slice(l, z, |t, out| {
                            for c in t {
                                out.extend_from_slice(&half::f16::from_f32(c.max(0.0)).to_le_bytes());
                            }
                        });
                        let s = RgbaSurface { data: &data, width: w, height: h, stride: w * 8 };
                        bc6h::compress_blocks(&bc6h::basic_settings(), &s)
                    }
                    _ => {
                        let (w, h, data) = padded_slice(l, z, unorm8_channels(4));
                        let s = RgbaSurface { data: &data, width: w, height: h, stride: w * 4 };
                        match format {
                            Format::Bc1 | Format::Bc1Srgb => bc1::compress_blocks(&s),
                            Format::Bc3 | Format::Bc3Srgb => bc3::compress_blocks(&s),
                            _ => bc7::compress_blocks(&bc7::alpha_basic_settings(), &s),
                        }
                    }
                };
                out.extend_from_slice(&blocks);
            }
        }
    }
    let want = format.level_bytes(l.width, l.height) * l.depth as usize;
    if out.len() != want {
        return Err(format!(
            "internal error: a {}x{} level encoded to {} bytes, not {want}",
            l.width,
            l.height,
            out.len()
        ));
    }
    Ok(out)
}

/// Level `i` of `baked` decoded again to the values it stores.
pub(crate) fn decode_level(baked: &Baked, i: usize) -> Result<Vec<[f32; 4]>, String> {
    let r = &baked.reference[i];
    let data = &baked.levels[i];
    Ok(match baked.format.block() {
        Some(b) => crate::blocks::decode(b, r.width, r.height, r.depth, data)?,
        None => match baked.format {
            Format::Rgba16f => data
                .chunks_exact(8)
                .map(|c| [0, 1, 2, 3].map(|k| half::f16::from_le_bytes([c[2 * k], c[2 * k + 1]]).to_f32()))
                .collect(),
            Format::Rgba32f => data
                .chunks_exact(16)
                .map(|c| [0, 1, 2, 3].map(|k| f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])))
                .collect(),
            _ => data.chunks_exact(4).map(|c| [0, 1, 2, 3].map(|k| f32::from(c[k]) / 255.0)).collect(),
        },
    })
}

/// PSNR, size and bits per texel of every level. For YCoCg the PSNR is of
/// the sRGB-encoded colour the texels decode to, so it compares with BC1's.
pub(crate) fn report(baked: &Baked) -> Result<Vec<LevelReport>, String> {
    let channels: Vec<usize> = if baked.ycocg { vec![0, 1, 2] } else { (0..baked.format.channels()).collect() };
    let colour = |t: &[f32; 4]| {
        let [r, g, b] = from_ycocg(*t);
        [r, g, b, 1.0]
    };
    let mut out = Vec::new();
    for (i, r) in baked.reference.iter().enumerate() {
        let mut decoded = decode_level(baked, i)?;
        let mut reference = r.texels.clone();
        if baked.ycocg {
            decoded = decoded.iter().map(colour).collect();
            reference = reference.iter().map(colour).collect();
        }
        let mut sq = 0.0f64;
        for (a, b) in reference.iter().zip(&decoded) {
            for &k in &channels {
                // The reference as the format can hold it: clamped to 0..1 unless it stores floats.
                let want = match baked.format {
                    Format::Rgba16f | Format::Rgba32f => a[k],
                    Format::Bc6h => a[k].max(0.0),
                    _ => a[k].clamp(0.0, 1.0),
                };
                let e = f64::from(want) - f64::from(b[k]);
                sq += e * e;
            }
        }
        let count = (reference.len() * channels.len()) as f64;
        let ssim = if r.depth == 1 && r.width >= 8 && r.height >= 8 {
            ssim(r.width, r.height, &reference, &decoded, channels.len())
        } else {
            None
        };
        let mse = sq / count;
        let texels = r.width as usize * r.height as usize * r.depth as usize;
        out.push(LevelReport {
            level: i,
            width: r.width,
            height: r.height,
            depth: r.depth,
            bytes: baked.levels[i].len(),
            bits_per_texel: baked.levels[i].len() as f64 * 8.0 / texels as f64,
            psnr: if mse == 0.0 { f64::INFINITY } else { 10.0 * (1.0 / mse).log10() },
            ssim,
        });
    }
    Ok(out)
}

/// SSIM of two images' first `channels` channels, quantized to 8 bits: grey
/// for one channel, else the lowest of red, green and blue (channels the
/// format does not keep are set to zero in both).
fn ssim(w: u32, h: u32, a: &[[f32; 4]], b: &[[f32; 4]], channels: usize) -> Option<f64> {
    use image_compare::Algorithm;
    if channels == 1 {
        let grey = |t: &[[f32; 4]]| image::GrayImage::from_raw(w, h, t.iter().map(|p| unorm8(p[0])).collect());
        let (x, y) = (grey(a)?, grey(b)?);
        return image_compare::gray_similarity_structure(&Algorithm::MSSIMSimple, &x, &y).ok().map(|s| s.score);
    }
    let rgb = |t: &[[f32; 4]]| {
        let kept = |p: &[f32; 4], k: usize| if k < channels { unorm8(p[k]) } else { 0 };
        image::RgbImage::from_raw(w, h, t.iter().flat_map(|p| [0, 1, 2].map(|k| kept(p, k))).collect())
    };
    let (x, y) = (rgb(a)?, rgb(b)?);
    image_compare::rgb_similarity_structure(&Algorithm::MSSIMSimple, &x, &y).ok().map(|s| s.score)
}

/// The baked texture as a DDS file (DX10 header; a volume as a 3D texture).
pub(crate) fn to_dds(baked: &Baked) -> Result<Vec<u8>, String> {
    use ddsfile::{AlphaMode, Caps2, D3D10ResourceDimension, Dds, NewDxgiParams};
    let volume = baked.depth > 1;
    let mut dds = Dds::new_dxgi(NewDxgiParams {
        height: baked.height,
        width: baked.width,
        depth: volume.then_some(baked.depth),
        format: baked.format.dxgi(),
        mipmap_levels: Some(baked.levels.len() as u32),
        array_layers: None,
        caps2: volume.then_some(Caps2::VOLUME),
        is_cubemap: false,
        resource_dimension: if volume { D3D10ResourceDimension::Texture3D } else { D3D10ResourceDimension::Texture2D },
        alpha_mode: AlphaMode::Unknown,
    })
    .map_err(|e| format!("cannot make a DDS header: {e}"))?;
    dds.data = baked.levels.concat();
    let mut out = Vec::new();
    dds.write(&mut out).map_err(|e| format!("cannot write DDS: {e}"))?;
    Ok(out)
}

/// The baked texture as a KTX2 file.
pub(crate) fn to_ktx2(baked: &Baked) -> Result<Vec<u8>, String> {
    let size = crate::ktx2_file::Extent {
        width: baked.width,
        height: baked.height,
        depth: if baked.depth > 1 { baked.depth } else { 0 },
    };
    crate::ktx2_file::encode(baked.format.ktx2(), size, &baked.levels)
}

/// The stored values of level 0 back to linear RGBA, as a texture bound from
/// the file would give them (YCoCg decoded), for writing a PNG or EXR.
pub(crate) fn level0_linear(baked: &Baked) -> Result<Vec<[f32; 4]>, String> {
    let decoded = decode_level(baked, 0)?;
    Ok(decoded
        .into_iter()
        .map(|t| {
            if baked.ycocg {
                let [r, g, b] = from_ycocg(t);
                [srgb_to_linear(r), srgb_to_linear(g), srgb_to_linear(b), 1.0]
            } else if baked.format.is_srgb() {
                [srgb_to_linear(t[0]), srgb_to_linear(t[1]), srgb_to_linear(t[2]), t[3]]
            } else {
                t
            }
        })
        .collect())
}
