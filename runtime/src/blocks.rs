//! Block-compressed images (BC1-BC7) in DDS and KTX2 files, decoded on the
//! CPU with the `bcdec_rs` crate (and DDS headers read with `ddsfile`).
//!
//! The CPU decodes every block into linear float texels. A file with a full
//! mip chain (and whole blocks at level 0) keeps its own levels: the CPU
//! decodes each, and a GPU with BC support gets the blocks themselves, which
//! it decodes in hardware (4 to 8 bits a texel instead of 128; its rounding of
//! BC1-BC3 blends may differ from the CPU's by 1/255, a tolerance the tests
//! state). Otherwise level 0 is decoded and the chain rebuilt like any image's,
//! and the GPU gets `Rgba32Float` texels.

/// The largest side of a bound image, in texels.
pub const MAX_SIDE: u32 = 16384;
/// The most texels a bound image's top level may hold (1 GiB of f32 RGBA).
pub const MAX_TEXELS: u64 = 1 << 26;
/// The largest image file read, in bytes.
pub const MAX_FILE_BYTES: u64 = 512 << 20;

/// A block-compressed file's own full mip chain, which a GPU with BC support
/// is given as it is; `Texture::levels` then holds the CPU's decoding of the
/// same levels.
#[derive(Clone, Debug, PartialEq)]
pub struct Blocks {
    pub block: Block,
    /// Decoded with the sRGB transfer function (an sRGB format, or `in srgb`).
    pub srgb: bool,
    /// Level 0 first; each level's layers one after another.
    pub levels: Vec<Vec<u8>>,
}

/// Levels of a full mip chain for a `w x h` image.
pub fn full_chain(w: u32, h: u32) -> usize {
    (32 - w.max(h).max(1).leading_zeros()) as usize
}

pub(crate) fn check_size(width: u32, height: u32, depth: u32) -> Result<(), String> {
    if width == 0 || height == 0 || depth == 0 {
        return Err(format!("a texture cannot be empty ({width}x{height}x{depth})"));
    }
    if width > MAX_SIDE || height > MAX_SIDE || depth > MAX_SIDE {
        return Err(format!("{width}x{height}x{depth} has a side over the limit of {MAX_SIDE} texels"));
    }
    let n = u64::from(width) * u64::from(height) * u64::from(depth);
    if n > MAX_TEXELS {
        return Err(format!("{width}x{height}x{depth} is {n} texels, over the limit of {MAX_TEXELS}"));
    }
    Ok(())
}

/// The block formats, each 4 x 4 texels per block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Block {
    Bc1,
    Bc2,
    Bc3,
    Bc4 { signed: bool },
    Bc5 { signed: bool },
    Bc6h { signed: bool },
    Bc7,
}

impl Block {
    pub fn bytes(self) -> usize {
        match self {
            Block::Bc1 | Block::Bc4 { .. } => 8,
            _ => 16,
        }
    }
}

/// Decodes `layers` images of `w x h` texels stored one after another in
/// `data`, each as `ceil(w / 4) * ceil(h / 4)` blocks. One-channel formats
/// give (r, 0, 0, 1), two-channel ones (r, g, 0, 1), BC6H (r, g, b, 1).
pub fn decode(block: Block, w: u32, h: u32, layers: u32, data: &[u8]) -> Result<Vec<[f32; 4]>, String> {
    let (bw, bh) = (w.div_ceil(4) as usize, h.div_ceil(4) as usize);
    let per_layer = bw * bh * block.bytes();
    let need = per_layer * layers as usize;
    if data.len() < need {
        return Err(format!(
            "the image data holds {} bytes, {need} are needed for {w}x{h}x{layers} {block:?}",
            data.len()
        ));
    }
    let (w, h) = (w as usize, h as usize);
    let mut out = vec![[0.0f32, 0.0, 0.0, 1.0]; w * h * layers as usize];
    for layer in 0..layers as usize {
        for by in 0..bh {
            for bx in 0..bw {
                let at = layer * per_layer + (by * bw + bx) * block.bytes();
                let src = &data[at..at + block.bytes()];
                let texels = decode_block(block, src);
                for (k, t) in texels.iter().enumerate() {
                    let (x, y) = (bx * 4 + k % 4, by * 4 + k / 4);
                    if x < w && y < h {
                        out[(layer * h + y) * w + x] = *t;
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The 16 texels of one block, row by row.
fn decode_block(block: Block, src: &[u8]) -> [[f32; 4]; 16] {
    let mut out = [[0.0f32, 0.0, 0.0, 1.0]; 16];
    match block {
        Block::Bc1 | Block::Bc2 | Block::Bc3 | Block::Bc7 => {
            let mut rgba = [0u8; 64];
            match block {
                Block::Bc1 => bcdec_rs::bc1(src, &mut rgba, 16),
                Block::Bc2 => bcdec_rs::bc2(src, &mut rgba, 16),
                Block::Bc3 => bcdec_rs::bc3(src, &mut rgba, 16),
                _ => bcdec_rs::bc7(src, &mut rgba, 16),
            }
            for (k, t) in out.iter_mut().enumerate() {
                *t = std::array::from_fn(|c| f32::from(rgba[4 * k + c]) / 255.0);
            }
        }
        Block::Bc4 { signed } => {
            let mut r = [0.0f32; 16];
            bcdec_rs::bc4_float(src, &mut r, 4, signed);
            for (t, v) in out.iter_mut().zip(r) {
                t[0] = v;
            }
        }
        Block::Bc5 { signed } => {
            let mut rg = [0.0f32; 32];
            bcdec_rs::bc5_float(src, &mut rg, 8, signed);
            for (k, t) in out.iter_mut().enumerate() {
                t[0] = rg[2 * k];
                t[1] = rg[2 * k + 1];
            }
        }
        Block::Bc6h { signed } => {
            let mut rgb = [0.0f32; 48];
            bcdec_rs::bc6h_float(src, &mut rgb, 12, signed);
            for (k, t) in out.iter_mut().enumerate() {
                t[..3].copy_from_slice(&rgb[3 * k..3 * k + 3]);
            }
        }
    }
    out
}

/// The block format of a KTX2 `vkFormat`, and whether it is sRGB-encoded.
pub fn ktx2_block(format: ktx2::Format) -> Option<(Block, bool)> {
    use ktx2::Format as F;
    Some(match format {
        F::BC1_RGB_UNORM_BLOCK | F::BC1_RGBA_UNORM_BLOCK => (Block::Bc1, false),
        F::BC1_RGB_SRGB_BLOCK | F::BC1_RGBA_SRGB_BLOCK => (Block::Bc1, true),
        F::BC2_UNORM_BLOCK => (Block::Bc2, false),
        F::BC2_SRGB_BLOCK => (Block::Bc2, true),
        F::BC3_UNORM_BLOCK => (Block::Bc3, false),
        F::BC3_SRGB_BLOCK => (Block::Bc3, true),
        F::BC4_UNORM_BLOCK => (Block::Bc4 { signed: false }, false),
        F::BC4_SNORM_BLOCK => (Block::Bc4 { signed: true }, false),
        F::BC5_UNORM_BLOCK => (Block::Bc5 { signed: false }, false),
        F::BC5_SNORM_BLOCK => (Block::Bc5 { signed: true }, false),
        F::BC6H_UFLOAT_BLOCK => (Block::Bc6h { signed: false }, false),
        F::BC6H_SFLOAT_BLOCK => (Block::Bc6h { signed: true }, false),
        F::BC7_UNORM_BLOCK => (Block::Bc7, false),
        F::BC7_SRGB_BLOCK => (Block::Bc7, true),
        _ => return None,
    })
}

/// What a DDS file holds.
#[derive(Debug)]
pub enum DdsContent {
    /// Block-compressed levels, level 0 first, each with all its layers.
    Blocks(Block, Vec<Vec<u8>>),
    /// Float RGBA levels, level 0 first, each with all its layers (a volume's level 0 alone).
    Float(Vec<Vec<[f32; 4]>>),
}

/// A DDS file read by [`read_dds`].
#[derive(Debug)]
pub struct Dds {
    pub width: u32,
    pub height: u32,
    pub layers: u32,
    /// Slices of a volume texture; 1 otherwise. A volume's level 0 alone is read.
    pub depth: u32,
    /// The format is sRGB-encoded.
    pub srgb: bool,
    /// The file says it is a cube map (its six faces are the layers).
    pub cube: bool,
    pub content: DdsContent,
}

/// Bytes of level `k` of one layer of a `w x h` block-compressed image.
fn level_bytes(block: Block, w: u32, h: u32, k: u32) -> usize {
    let (lw, lh) = ((w >> k).max(1), (h >> k).max(1));
    lw.div_ceil(4) as usize * lh.div_ceil(4) as usize * block.bytes()
}

/// The uncompressed RGBA texel formats [`read_dds`] reads: bytes per texel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Plain {
    F32,
    F16,
    Unorm8,
}

/// Reads a DDS file: a 2D image, an array of them or a volume, block-compressed
/// (BC1-BC7, DXT1/3/5) or RGBA in 32-bit or 16-bit floats or 8-bit unorm;
/// every mip level the file has, a volume's level 0.
pub fn read_dds(bytes: &[u8]) -> Result<Dds, String> {
    use ddsfile::{D3DFormat, DxgiFormat};
    let dds = ddsfile::Dds::read(bytes).map_err(|e| format!("not a valid DDS file: {e}"))?;
    let (w, h) = (dds.get_width(), dds.get_height());
    let depth = dds.get_depth().max(1);
    let layers = dds.get_num_array_layers().max(1);
    if depth > 1 && layers > 1 {
        return Err("DDS arrays of volume textures are not read".into());
    }
    check_size(w, h, layers.max(depth))?;
    let mut plain = Plain::F32;
    let mut plain_srgb = false;
    let block = match (dds.get_dxgi_format(), dds.get_d3d_format()) {
        (Some(f), _) => match f {
            DxgiFormat::BC1_UNorm | DxgiFormat::BC1_Typeless => Some((Block::Bc1, false)),
            DxgiFormat::BC1_UNorm_sRGB => Some((Block::Bc1, true)),
            DxgiFormat::BC2_UNorm | DxgiFormat::BC2_Typeless => Some((Block::Bc2, false)),
            DxgiFormat::BC2_UNorm_sRGB => Some((Block::Bc2, true)),
            DxgiFormat::BC3_UNorm | DxgiFormat::BC3_Typeless => Some((Block::Bc3, false)),
            DxgiFormat::BC3_UNorm_sRGB => Some((Block::Bc3, true)),
            DxgiFormat::BC4_UNorm | DxgiFormat::BC4_Typeless => Some((Block::Bc4 { signed: false }, false)),
            DxgiFormat::BC4_SNorm => Some((Block::Bc4 { signed: true }, false)),
            DxgiFormat::BC5_UNorm | DxgiFormat::BC5_Typeless => Some((Block::Bc5 { signed: false }, false)),
            DxgiFormat::BC5_SNorm => Some((Block::Bc5 { signed: true }, false)),
            DxgiFormat::BC6H_UF16 | DxgiFormat::BC6H_Typeless => Some((Block::Bc6h { signed: false }, false)),
            DxgiFormat::BC6H_SF16 => Some((Block::Bc6h { signed: true }, false)),
            DxgiFormat::BC7_UNorm | DxgiFormat::BC7_Typeless => Some((Block::Bc7, false)),
            DxgiFormat::BC7_UNorm_sRGB => Some((Block::Bc7, true)),
            DxgiFormat::R32G32B32A32_Float => None,
            DxgiFormat::R16G16B16A16_Float => {
                plain = Plain::F16;
                None
            }
            DxgiFormat::R8G8B8A8_UNorm | DxgiFormat::R8G8B8A8_UNorm_sRGB => {
                plain = Plain::Unorm8;
                plain_srgb = f == DxgiFormat::R8G8B8A8_UNorm_sRGB;
                None
            }
            other => return Err(format!("DDS format {other:?} is not read (BC1-BC7, or RGBA in f32, f16 or 8 bits)")),
        },
        (None, Some(f)) => match f {
            D3DFormat::DXT1 => Some((Block::Bc1, false)),
            D3DFormat::DXT3 => Some((Block::Bc2, false)),
            D3DFormat::DXT5 => Some((Block::Bc3, false)),
            D3DFormat::A32B32G32R32F => None,
            other => return Err(format!("DDS format {other:?} is not read (BC1-BC7, or RGBA in f32, f16 or 8 bits)")),
        },
        (None, None) => return Err("the DDS file's pixel format is not one patina reads".into()),
    };
    // A volume's levels halve its depth too; only level 0 is read, and the chain is rebuilt.
    let mips = if depth > 1 { 1 } else { dds.get_num_mipmap_levels().max(1).min(full_chain(w, h) as u32) };
    let content = match block {
        Some((b, _)) => {
            let mut levels = vec![Vec::new(); mips as usize];
            for layer in 0..layers {
                let data = dds.get_data(layer).map_err(|e| format!("DDS layer {layer}: {e}"))?;
                let mut at = 0;
                for (k, level) in levels.iter_mut().enumerate() {
                    let n = level_bytes(b, w, h, k as u32) * depth as usize;
                    let bytes = data.get(at..at + n).ok_or("the DDS file is truncated")?;
                    level.extend_from_slice(bytes);
                    at += n;
                }
            }
            DdsContent::Blocks(b, levels)
        }
        None => {
            let size = match plain {
                Plain::F32 => 16,
                Plain::F16 => 8,
                Plain::Unorm8 => 4,
            };
            let mut levels = vec![Vec::new(); mips as usize];
            for layer in 0..layers {
                let data = dds.get_data(layer).map_err(|e| format!("DDS layer {layer}: {e}"))?;
                let mut at = 0;
                for (k, texels) in levels.iter_mut().enumerate() {
                    let n = (w >> k).max(1) as usize * (h >> k).max(1) as usize * depth as usize;
                    let bytes = data.get(at..at + n * size).ok_or("the DDS file is truncated")?;
                    at += n * size;
                    texels.extend(bytes.chunks_exact(size).map(|t| -> [f32; 4] {
                        std::array::from_fn(|c| match plain {
                            Plain::F32 => f32::from_le_bytes([t[4 * c], t[4 * c + 1], t[4 * c + 2], t[4 * c + 3]]),
                            Plain::F16 => half::f16::from_le_bytes([t[2 * c], t[2 * c + 1]]).to_f32(),
                            Plain::Unorm8 => f32::from(t[c]) / 255.0,
                        })
                    }));
                }
            }
            DdsContent::Float(levels)
        }
    };
    let cube = dds.header.caps2.contains(ddsfile::Caps2::CUBEMAP)
        || dds.header10.as_ref().is_some_and(|h| h.misc_flag.contains(ddsfile::MiscFlag::TEXTURECUBE));
    Ok(Dds { width: w, height: h, layers, depth, srgb: block.is_some_and(|(_, s)| s) || plain_srgb, cube, content })
}
