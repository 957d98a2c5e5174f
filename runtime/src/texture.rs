//! Image textures as the interpreter and the GPU executor see them: linear
//! RGBA float texels in a full chain of mip levels, built when the image is
//! bound.
//!
//! Every value a program reads from a texture comes from [`Texture::fetch`]
//! (the `texel_fetch` intrinsic) or from the GPU's `textureLoad` of the same
//! levels, uploaded as `Rgba32Float`; filtering is done by the standard
//! library's `texture` module in Patina code, so the CPU and the GPU compute
//! it the same way.
//!
//! Mip levels are built in linear space: an sRGB image is decoded first. Each
//! level halves every side (rounding down, never below 1) with a box filter; an
//! odd side uses the three-tap filter whose weights make every source texel
//! count equally, so the mean of each level equals the mean of the image.

use crate::blocks::{check_size, full_chain, Blocks, MAX_FILE_BYTES, MAX_SIDE, MAX_TEXELS};
use crate::error::Error;
use image::ImageReader;
pub use patina_compiler::color::srgb_to_linear;
use patina_compiler::tir::{ColorSpace, TextureKind};
use std::path::Path;

/// The shape of a texture, matching the language's texture types.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// A 2D image (`texture2d`).
    D2,
    /// A volume (`texture3d`); mip levels halve its depth too.
    D3,
    /// A 2D array; `depth` counts layers, which mip levels do not reduce.
    D2Array,
    /// A cube map (`texturecube`): six square faces as the layers of an
    /// array, in the order +x, -x, +y, -y, +z, -z (see [`crate::cube`]).
    Cube,
}

impl Shape {
    /// The shape of a texture of the language's `kind`.
    pub fn of(kind: TextureKind) -> Shape {
        match kind {
            TextureKind::Texture2d => Shape::D2,
            TextureKind::Texture3d => Shape::D3,
            TextureKind::Texture2dArray => Shape::D2Array,
            TextureKind::TextureCube => Shape::Cube,
        }
    }

    /// The language's texture type of this shape.
    pub fn kind(self) -> TextureKind {
        match self {
            Shape::D2 => TextureKind::Texture2d,
            Shape::D3 => TextureKind::Texture3d,
            Shape::D2Array => TextureKind::Texture2dArray,
            Shape::Cube => TextureKind::TextureCube,
        }
    }
}

/// One mip level: `width x height x depth` texels, x fastest, then y (from the
/// top), then z or the layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    /// Texels across.
    pub width: u32,
    /// Texels down.
    pub height: u32,
    /// Slices of a volume or layers of an array; 1 for a 2D image.
    pub depth: u32,
    /// Linear RGBA texels.
    pub texels: Vec<[f32; 4]>,
}

/// A bound texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Which texture type of the language it binds to.
    pub shape: Shape,
    /// Level 0 first, down to 1 x 1 (x 1); a summed-area table has one level.
    pub levels: Vec<Level>,
    /// This is the summed-area table of an image (see [`Texture::summed_area`]).
    pub summed_area: bool,
    /// The block-compressed levels this texture was decoded from, kept for
    /// GPUs that decode BC formats themselves (see [`Blocks`]).
    pub(crate) blocks: Option<Blocks>,
    /// The levels below level 0 are the file's own, not built at bind time.
    pub(crate) file_levels: bool,
}

/// `space`, made sRGB when the file says its texels are sRGB-encoded.
fn with_srgb(space: ColorSpace, srgb: bool) -> ColorSpace {
    match (srgb, space) {
        (false, _) => space,
        (true, ColorSpace::SummedArea) => ColorSpace::SrgbSummedArea,
        (true, ColorSpace::Cutout) => ColorSpace::SrgbCutout,
        (true, ColorSpace::Linear) => ColorSpace::Srgb,
        (true, other) => other,
    }
}

/// An IEEE half-precision float's value.
fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let frac = f32::from(h & 0x3ff);
    sign * match exp {
        0 => frac * (2.0f32).powi(-24),
        31 if frac == 0.0 => f32::INFINITY,
        31 => f32::NAN,
        e => (1.0 + frac / 1024.0) * (2.0f32).powi(e - 15),
    }
}

impl Texture {
    /// A 2D texture from `width x height` texels, decoded from sRGB first when `space` says so.
    pub(crate) fn texels_2d(
        width: u32,
        height: u32,
        texels: Vec<[f32; 4]>,
        space: ColorSpace,
    ) -> Result<Texture, String> {
        Texture::build(Shape::D2, width, height, 1, texels, space)
    }

    /// A texture of any shape from its top level's texels.
    pub(crate) fn build(
        shape: Shape,
        width: u32,
        height: u32,
        depth: u32,
        mut texels: Vec<[f32; 4]>,
        space: ColorSpace,
    ) -> Result<Texture, String> {
        check_size(width, height, depth)?;
        if shape == Shape::D2 && depth != 1 {
            return Err("a 2D texture has depth 1".into());
        }
        if shape == Shape::Cube && (depth != 6 || width != height) {
            return Err(format!("a cube map has six square faces, not {depth} of {width}x{height}"));
        }
        let n = width as usize * height as usize * depth as usize;
        if texels.len() != n {
            return Err(format!("{width}x{height}x{depth} needs {n} texels, not {}", texels.len()));
        }
        if space.is_srgb() {
            for t in &mut texels {
                for c in &mut t[..3] {
                    *c = srgb_to_linear(*c);
                }
            }
        }
        let mut levels = vec![Level { width, height, depth, texels }];
        if space.is_summed_area() {
            return Texture { shape, levels, summed_area: false, blocks: None, file_levels: false }.build_summed_area();
        }
        loop {
            let last = &levels[levels.len() - 1];
            let reduce_depth = shape == Shape::D3;
            if last.width == 1 && last.height == 1 && (!reduce_depth || last.depth == 1) {
                break;
            }
            let next = downsample(last, reduce_depth);
            levels.push(next);
        }
        if let Some(threshold) = space.cutout_threshold() {
            preserve_coverage(&mut levels, threshold);
        }
        Ok(Texture { shape, levels, summed_area: false, blocks: None, file_levels: false })
    }

    /// The summed-area table of this 2D texture's level 0, as one level of
    /// `(w + 1) x (h + 2)` texels: texel `(x, y)` for `y <= h` holds the sum of
    /// the image's texels left of `x` and above `y`, minus their count times the
    /// image's mean; texel `(0, h + 1)` holds the mean. Summing deviations from
    /// the mean keeps the sums near zero, so f32 keeps their precision over
    /// large images (sums of raw values reach w * h, where an f32 step is
    /// coarser than one texel's value). The sums are accumulated in f64.
    pub(crate) fn build_summed_area(&self) -> Result<Texture, String> {
        if self.shape != Shape::D2 {
            return Err("a summed-area table is built from a 2D texture".into());
        }
        let l = &self.levels[0];
        let (w, h) = (l.width as usize, l.height as usize);
        if (w + 1) * (h + 2) > MAX_TEXELS as usize {
            return Err("the summed-area table would be over the texel limit".into());
        }
        let mut mean = [0f64; 4];
        for t in &l.texels {
            for c in 0..4 {
                mean[c] += f64::from(t[c]);
            }
        }
        let n = (w * h) as f64;
        mean.iter_mut().for_each(|m| *m /= n);
        let mut sums = vec![[0f64; 4]; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = [0f64; 4];
            for x in 0..w {
                let t = l.texels[y * w + x];
                for c in 0..4 {
                    row[c] += f64::from(t[c]) - mean[c];
                    sums[(y + 1) * (w + 1) + x + 1][c] = sums[y * (w + 1) + x + 1][c] + row[c];
                }
            }
        }
        let mut texels: Vec<[f32; 4]> = sums.iter().map(|s| s.map(|v| v as f32)).collect();
        let mut extra = vec![[0f32; 4]; w + 1];
        extra[0] = mean.map(|m| m as f32);
        texels.extend(extra);
        let level = Level { width: w as u32 + 1, height: h as u32 + 2, depth: 1, texels };
        Ok(Texture { shape: Shape::D2, levels: vec![level], summed_area: true, blocks: None, file_levels: false })
    }

    /// Reads an image file: PNG, JPEG, OpenEXR or Radiance HDR as a 2D texture,
    /// a KTX2 texture of any shape (see [`Texture::decode_ktx2`]), or a DDS
    /// image or array (BC1-BC7 or float; see [`crate::blocks`]).
    /// Sizes, allocations and the file itself are limited, so a broken or
    /// hostile file is an error, not a crash or an exhausted machine.
    pub(crate) fn read(path: &Path, space: ColorSpace, rebuild: bool) -> Result<Texture, String> {
        let shown = path.display();
        let meta = std::fs::metadata(path).map_err(|e| format!("cannot read {shown}: {e}"))?;
        if !meta.is_file() {
            return Err(format!("{shown} is not a file"));
        }
        if meta.len() > MAX_FILE_BYTES {
            return Err(format!("{shown} is {} bytes, over the limit of {MAX_FILE_BYTES}", meta.len()));
        }
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read {shown}: {e}"))?;
        Texture::decode_bytes(&bytes, space, rebuild).map_err(|e| format!("{shown}: {e}"))
    }

    /// Decodes a KTX2 texture (2D, 3D or a 2D array; `R32G32B32A32_SFLOAT`,
    /// `R16G16B16A16_SFLOAT`, `R8G8B8A8_UNORM` or `R8G8B8A8_SRGB`, which is
    /// decoded from sRGB whatever `space` says). A file with its whole mip
    /// chain (down to 1 x 1) is sampled with the levels it carries, as
    /// OpenImageIO uses a file's own levels; a file with level 0 only, or a
    /// partial chain, gets its chain built from level 0 (as does a summed-area
    /// table, and every file when `rebuild` is set).
    pub(crate) fn decode_ktx2(bytes: &[u8], space: ColorSpace, rebuild: bool) -> Result<Texture, String> {
        let reader = ktx2::Reader::new(bytes).map_err(|e| format!("not a valid KTX2 file: {e:?}"))?;
        let h = reader.header();
        if h.supercompression_scheme.is_some() {
            return Err("supercompressed KTX2 files are not read".into());
        }
        let (w, ht) = (h.pixel_width, h.pixel_height.max(1));
        let (shape, d) = match (h.pixel_depth, h.layer_count, h.face_count) {
            (0, 0, 1) => (Shape::D2, 1),
            (d, 0, 1) => (Shape::D3, d),
            (0, n, 1) => (Shape::D2Array, n),
            (0, 0, 6) => (Shape::Cube, 6),
            (_, _, 6) => return Err("KTX2 cube map arrays are not read".into()),
            (_, _, 1) => return Err("a KTX2 array of 3D textures is not read".into()),
            (_, _, n) => return Err(format!("a KTX2 file of {n} faces is not a texture (1, or 6 for a cube map)")),
        };
        check_size(w, ht, d)?;
        let level = reader.levels().next().ok_or("the KTX2 file has no levels")?;
        let n = w as usize * ht as usize * d as usize;
        if let Some((block, srgb)) = h.format.and_then(crate::blocks::ktx2_block) {
            let levels = reader.levels().map(|l| l.data.to_vec()).collect();
            return Texture::from_blocks(shape, (w, ht, d), block, levels, with_srgb(space, srgb), rebuild);
        }
        let (texel_bytes, space) = match h.format {
            Some(ktx2::Format::R32G32B32A32_SFLOAT) => (16, space),
            Some(ktx2::Format::R16G16B16A16_SFLOAT) => (8, space),
            Some(ktx2::Format::R8G8B8A8_UNORM) => (4, space),
            Some(ktx2::Format::R8G8B8A8_SRGB) => (4, with_srgb(space, true)),
            other => {
                return Err(format!("KTX2 format {other:?} is not read (RGBA 8-bit, 16- or 32-bit float, BC1-BC7)"))
            }
        };
        if level.data.len() != n * texel_bytes {
            return Err(format!(
                "level 0 holds {} bytes, not the {} of {w}x{ht}x{d} texels",
                level.data.len(),
                n * texel_bytes
            ));
        }
        let decode = |data: &[u8]| -> Vec<[f32; 4]> {
            data.chunks_exact(texel_bytes)
                .map(|t| {
                    std::array::from_fn(|c| match texel_bytes {
                        16 => f32::from_le_bytes([t[4 * c], t[4 * c + 1], t[4 * c + 2], t[4 * c + 3]]),
                        8 => half_to_f32(u16::from_le_bytes([t[2 * c], t[2 * c + 1]])),
                        _ => f32::from(t[c]) / 255.0,
                    })
                })
                .collect()
        };
        // Only levels that may be kept are decoded: level 0 alone when the file's
        // chain is not whole (by count here, by sizes in `from_file_levels`).
        let sizes = chain_sizes(shape, w, ht, d);
        let keep = reader.levels().count() == sizes.len() && keeps_file_levels(&sizes, space, rebuild);
        let levels = reader
            .levels()
            .zip(&sizes)
            .take(if keep { sizes.len() } else { 1 })
            .take_while(|(l, (lw, lh, ld))| l.data.len() == (lw * lh * ld) as usize * texel_bytes)
            .map(|(l, &(width, height, depth))| Level { width, height, depth, texels: decode(l.data) })
            .collect();
        Texture::from_file_levels(shape, levels, space, rebuild)
    }

    /// A texture from a file's levels (level 0 first): sampled as given when
    /// they are the whole chain [`Texture::build`] would make, of the same
    /// sizes, and `rebuild` is not set; otherwise the chain is built from level 0.
    fn from_file_levels(
        shape: Shape,
        mut levels: Vec<Level>,
        space: ColorSpace,
        rebuild: bool,
    ) -> Result<Texture, String> {
        let first = levels.first().ok_or("the file has no levels")?;
        let (w, h, d) = (first.width, first.height, first.depth);
        check_size(w, h, d)?;
        let sizes = chain_sizes(shape, w, h, d);
        let whole = levels.len() == sizes.len()
            && levels
                .iter()
                .zip(&sizes)
                .all(|(l, &s)| (l.width, l.height, l.depth) == s && l.texels.len() == (s.0 * s.1 * s.2) as usize);
        if whole && keeps_file_levels(&sizes, space, rebuild) {
            return Texture::with_levels(shape, levels, space);
        }
        levels.truncate(1);
        let Some(top) = levels.pop() else { return Err("the file has no levels".into()) };
        Texture::build(shape, w, h, d, top.texels, space)
    }

    /// Reads a mip-mapped, tiled OpenEXR file's levels with the `exr` crate,
    /// when the file has them (`None` for any other OpenEXR file, which the
    /// `image` crate reads). Channels `R`, `G`, `B`, `A` (or `Y`, grey) are read;
    /// a missing alpha is 1.
    fn exr_levels(bytes: &[u8]) -> Result<Option<Vec<Level>>, String> {
        use exr::meta::attribute::LevelMode;
        use exr::prelude::ReadChannels as _;
        use exr::prelude::ReadLayers as _;
        let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
            .map_err(|e| format!("cannot read the OpenEXR header: {e}"))?;
        let Some(header) = meta.headers.first() else { return Ok(None) };
        let exr::meta::BlockDescription::Tiles(tiles) = header.blocks else { return Ok(None) };
        if tiles.level_mode != LevelMode::MipMap || header.deep {
            return Ok(None);
        }
        let (w, h) = (header.layer_size.0, header.layer_size.1);
        if w > MAX_SIDE as usize || h > MAX_SIDE as usize {
            return Err(format!("{w}x{h} is over the limit of {MAX_SIDE} texels a side"));
        }
        check_size(w as u32, h as u32, 1)?;
        let image = exr::prelude::read()
            .no_deep_data()
            .all_resolution_levels()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .non_parallel()
            .from_buffered(std::io::Cursor::new(bytes))
            .map_err(|e| format!("cannot decode the OpenEXR file: {e}"))?;
        let layer = &image.layer_data;
        let find = |name: &str| layer.channel_data.list.iter().find(|c| c.name.eq(name));
        let grey = find("Y");
        let channels = [find("R").or(grey), find("G").or(grey), find("B").or(grey), find("A")];
        let Some(first) = channels.iter().flatten().next() else { return Ok(None) };
        let mut levels: Vec<Level> = layer
            .levels_with_resolution(&first.sample_data)
            .map(|(_, size)| Level {
                width: size.0 as u32,
                height: size.1 as u32,
                depth: 1,
                texels: vec![[0.0, 0.0, 0.0, 1.0]; size.0 * size.1],
            })
            .collect();
        for (c, channel) in channels.iter().enumerate() {
            let Some(channel) = channel else { continue };
            for (level, (samples, _)) in levels.iter_mut().zip(layer.levels_with_resolution(&channel.sample_data)) {
                for (t, v) in level.texels.iter_mut().zip(samples.values_as_f32()) {
                    t[c] = v;
                }
            }
        }
        Ok(Some(levels))
    }

    /// Reads every directory of a multi-directory TIFF file (a `.tx` file's
    /// levels, as OpenImageIO's `maketx` writes them) when each is the next
    /// level of Patina's chain; `None` for a single-directory file (which the
    /// `image` crate reads) or directories of other sizes.
    fn tiff_levels(bytes: &[u8]) -> Result<Option<Vec<Level>>, String> {
        use tiff::decoder::{Decoder, DecodingResult, Limits};
        let bad = |e: tiff::TiffError| format!("cannot decode the TIFF file: {e}");
        let mut limits = Limits::default();
        limits.decoding_buffer_size = MAX_TEXELS as usize * 16;
        let mut decoder = Decoder::new(std::io::Cursor::new(bytes)).map_err(bad)?.with_limits(limits);
        if !decoder.more_images() {
            return Ok(None);
        }
        let (w, h) = decoder.dimensions().map_err(bad)?;
        check_size(w, h, 1)?;
        let sizes = chain_sizes(Shape::D2, w, h, 1);
        let mut levels = Vec::new();
        for &(lw, lh, _) in &sizes {
            if decoder.dimensions().map_err(bad)? != (lw, lh) {
                return Ok(None);
            }
            let channels = match decoder.colortype().map_err(bad)? {
                tiff::ColorType::Gray(_) => 1,
                tiff::ColorType::GrayA(_) => 2,
                tiff::ColorType::RGB(_) => 3,
                tiff::ColorType::RGBA(_) => 4,
                other => {
                    return Err(format!("TIFF colour type {other:?} is not read (grey, RGB, with or without alpha)"))
                }
            };
            let samples: Vec<f32> = match decoder.read_image().map_err(bad)? {
                DecodingResult::U8(v) => v.iter().map(|&x| f32::from(x) / 255.0).collect(),
                DecodingResult::U16(v) => v.iter().map(|&x| f32::from(x) / 65535.0).collect(),
                DecodingResult::F16(v) => v.iter().map(|x| x.to_f32()).collect(),
                DecodingResult::F32(v) => v,
                _ => return Err("TIFF samples are read as 8 or 16 bits or 16- or 32-bit floats".into()),
            };
            if samples.len() != lw as usize * lh as usize * channels {
                return Err(format!("a TIFF level of {lw}x{lh} holds {} samples", samples.len()));
            }
            let texels = samples
                .chunks_exact(channels)
                .map(|s| match *s {
                    [g] => [g, g, g, 1.0],
                    [g, a] => [g, g, g, a],
                    [r, g, b] => [r, g, b, 1.0],
                    [r, g, b, a] => [r, g, b, a],
                    _ => [0.0; 4],
                })
                .collect();
            levels.push(Level { width: lw, height: lh, depth: 1, texels });
            if levels.len() == sizes.len() || !decoder.more_images() {
                break;
            }
            decoder.next_image().map_err(bad)?;
        }
        Ok(Some(levels))
    }

    /// A texture of the levels a file carries (its whole chain, level 0
    /// first), decoded in `space` as [`Texture::build`] decodes level 0.
    fn with_levels(shape: Shape, mut levels: Vec<Level>, space: ColorSpace) -> Result<Texture, String> {
        if space.is_srgb() {
            for l in &mut levels {
                for t in &mut l.texels {
                    for c in &mut t[..3] {
                        *c = srgb_to_linear(*c);
                    }
                }
            }
        }
        // The levels are used as given: `in cutout` does not rework a file's own alpha.
        Ok(Texture { shape, levels, summed_area: false, blocks: None, file_levels: true })
    }

    /// Decodes an image file's bytes; the format is told from its contents, not its name.
    /// With `rebuild`, a file's own mip levels are replaced by a chain built from its level 0.
    pub(crate) fn decode_bytes(bytes: &[u8], space: ColorSpace, rebuild: bool) -> Result<Texture, String> {
        if bytes.starts_with(b"\xABKTX 20\xBB") {
            return Texture::decode_ktx2(bytes, space, rebuild);
        }
        if bytes.starts_with(b"DDS ") {
            let dds = crate::blocks::read_dds(bytes)?;
            let shape = match (dds.depth > 1, dds.layers > 1) {
                (true, _) => Shape::D3,
                (false, true) if dds.cube && dds.layers == 6 && dds.width == dds.height => Shape::Cube,
                (false, true) => Shape::D2Array,
                (false, false) => Shape::D2,
            };
            let space = with_srgb(space, dds.srgb);
            let size = (dds.width, dds.height, dds.layers.max(dds.depth));
            return match dds.content {
                crate::blocks::DdsContent::Blocks(block, levels) => {
                    Texture::from_blocks(shape, size, block, levels, space, rebuild)
                }
                crate::blocks::DdsContent::Float(texels) => {
                    let levels = chain_sizes(shape, size.0, size.1, size.2)
                        .into_iter()
                        .zip(texels)
                        .map(|((width, height, depth), texels)| Level { width, height, depth, texels })
                        .collect();
                    Texture::from_file_levels(shape, levels, space, rebuild)
                }
            };
        }
        if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
            if let Some(levels) = Texture::exr_levels(bytes)? {
                return Texture::from_file_levels(Shape::D2, levels, space, rebuild);
            }
        }
        if bytes.starts_with(b"II*\0") || bytes.starts_with(b"MM\0*") {
            if let Some(levels) = Texture::tiff_levels(bytes)? {
                return Texture::from_file_levels(Shape::D2, levels, space, rebuild);
            }
        }
        let mut reader = ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| format!("cannot read the image: {e}"))?;
        if reader.format().is_none() {
            return Err(
                "not an image in a format patina reads (PNG, JPEG, OpenEXR, Radiance HDR, TIFF, KTX2, DDS)".into()
            );
        }
        // The limits are checked from the header, before anything is allocated.
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_SIDE);
        limits.max_image_height = Some(MAX_SIDE);
        limits.max_alloc = Some(MAX_TEXELS * 16);
        reader.limits(limits);
        let img = reader.decode().map_err(|e| format!("cannot decode the image: {e}"))?;
        let (w, h) = (img.width(), img.height());
        check_size(w, h, 1)?;
        let rgba = img.to_rgba32f();
        let texels = rgba.pixels().map(|p| p.0).collect();
        Texture::texels_2d(w, h, texels, space)
    }

    /// A texture from a block-compressed file's levels (each holding all its
    /// layers). With a full mip chain, a level 0 of whole blocks, and a 2D
    /// shape, every level is decoded and the blocks are kept for the GPU;
    /// otherwise (or with `rebuild`) level 0 is decoded and the chain rebuilt,
    /// as for any image.
    pub(crate) fn from_blocks(
        shape: Shape,
        (w, h, layers): (u32, u32, u32),
        block: crate::blocks::Block,
        levels: Vec<Vec<u8>>,
        space: ColorSpace,
        rebuild: bool,
    ) -> Result<Texture, String> {
        check_size(w, h, layers)?;
        let level0 = levels.first().ok_or("the file has no levels")?;
        let native = shape != Shape::D3
            && !rebuild
            && !space.is_summed_area()
            && levels.len() == full_chain(w, h)
            && w % 4 == 0
            && h % 4 == 0;
        if !native {
            let texels = crate::blocks::decode(block, w, h, layers, level0)?;
            return Texture::build(shape, w, h, layers, texels, space);
        }
        let mut decoded = Vec::with_capacity(levels.len());
        for (k, data) in levels.iter().enumerate() {
            let (lw, lh) = ((w >> k).max(1), (h >> k).max(1));
            let mut texels = crate::blocks::decode(block, lw, lh, layers, data)?;
            if space.is_srgb() {
                for t in &mut texels {
                    for c in &mut t[..3] {
                        *c = srgb_to_linear(*c);
                    }
                }
            }
            decoded.push(Level { width: lw, height: lh, depth: layers, texels });
        }
        Ok(Texture {
            shape,
            levels: decoded,
            summed_area: false,
            blocks: Some(Blocks { block, srgb: space.is_srgb(), levels }),
            file_levels: true,
        })
    }

    /// This texture as one of `shape`, for a parameter of that type: a cube
    /// map's six faces as the layers of an array and back (a file's cube map
    /// binds to either), and a 2D image as a cube map by reading it as a
    /// latitude-longitude environment ([`crate::cube::from_lat_long`]);
    /// anything else is returned as it is, for the render's check to refuse.
    pub(crate) fn into_shape(mut self, shape: Shape, space: ColorSpace) -> Result<Texture, String> {
        match (self.shape, shape) {
            (Shape::Cube, Shape::D2Array) => {
                self.shape = shape;
                Ok(self)
            }
            (Shape::D2Array, Shape::Cube) if self.depth() == 6 && self.width() == self.height() => {
                self.shape = shape;
                Ok(self)
            }
            (Shape::D2Array, Shape::Cube) => Err(format!(
                "a cube map has six square faces; this array has {} layers of {}x{}",
                self.depth(),
                self.width(),
                self.height()
            )),
            (Shape::D2, Shape::Cube) if !self.summed_area => crate::cube::from_lat_long(&self.levels[0], space),
            _ => Ok(self),
        }
    }

    /// Width of level 0.
    pub fn width(&self) -> u32 {
        self.levels[0].width
    }

    /// Height of level 0.
    pub fn height(&self) -> u32 {
        self.levels[0].height
    }

    /// Depth of a 3D texture, layers of an array, 1 for a 2D texture.
    pub fn depth(&self) -> u32 {
        self.levels[0].depth
    }

    /// The texel at `(x, y, z)` of `level` (`z` is the layer of an array), with
    /// the level, then the layer and the coordinates clamped into range, as the
    /// generated GPU code clamps them.
    pub fn fetch(&self, level: i32, x: i32, y: i32, z: i32) -> [f32; 4] {
        let l = &self.levels[level.clamp(0, self.levels.len() as i32 - 1) as usize];
        let cx = x.clamp(0, l.width as i32 - 1) as usize;
        let cy = y.clamp(0, l.height as i32 - 1) as usize;
        let cz = z.clamp(0, l.depth as i32 - 1) as usize;
        l.texels[(cz * l.height as usize + cy) * l.width as usize + cx]
    }
}

/// The texture API: every failure is an [`Error::Image`] with the reason.
impl Texture {
    /// A 2D texture from `width x height` texels (x fastest, then y from the
    /// top), decoded from sRGB first when `space` says so; the mip chain (or
    /// summed-area table) is built now.
    pub fn from_texels(width: u32, height: u32, texels: Vec<[f32; 4]>, space: ColorSpace) -> Result<Texture, Error> {
        Texture::texels_2d(width, height, texels, space).map_err(Error::Image)
    }

    /// A texture of any shape from its top level's texels.
    pub fn new(
        shape: Shape,
        width: u32,
        height: u32,
        depth: u32,
        texels: Vec<[f32; 4]>,
        space: ColorSpace,
    ) -> Result<Texture, Error> {
        Texture::build(shape, width, height, depth, texels, space).map_err(Error::Image)
    }

    /// The summed-area table of this texture's top level (a 2D texture).
    pub fn summed_area(&self) -> Result<Texture, Error> {
        self.build_summed_area().map_err(Error::Image)
    }

    /// Reads an image file: PNG, JPEG, OpenEXR, Radiance HDR, TIFF, KTX2 or
    /// DDS, under the size limits, decoded in colour space `space`. A file's own
    /// whole mip chain (KTX2, DDS, mip-mapped OpenEXR, multi-directory TIFF)
    /// is used as given.
    pub fn load(path: &Path, space: ColorSpace) -> Result<Texture, Error> {
        Texture::read(path, space, false).map_err(Error::Image)
    }

    /// [`Texture::load`], with the file's own mip levels replaced by a chain
    /// built from its level 0 when `rebuild_mips` is set (`--rebuild-mips`).
    pub fn load_with(path: &Path, space: ColorSpace, rebuild_mips: bool) -> Result<Texture, Error> {
        Texture::read(path, space, rebuild_mips).map_err(Error::Image)
    }

    /// Decodes an image file's bytes (any format [`Texture::load`] reads).
    pub fn decode(bytes: &[u8], space: ColorSpace) -> Result<Texture, Error> {
        Texture::decode_bytes(bytes, space, false).map_err(Error::Image)
    }

    /// Whether this texture's levels below level 0 are the file's own rather than built.
    pub fn has_file_levels(&self) -> bool {
        self.file_levels
    }

    /// The deterministic test image the test suites bind where no image is
    /// named: hashed colours over a gradient, on odd sizes (13 x 11, a
    /// 9 x 7 x 5 volume, 3 layers of 8 x 6) so odd mip levels are exercised.
    pub fn test_pattern(shape: Shape) -> Texture {
        match test_pattern(shape) {
            Ok(t) => t,
            // The pattern's sizes are far inside the limits.
            Err(e) => unreachable!("the test pattern is within the limits: {e}"),
        }
    }

    /// Whether a GPU that decodes BC formats is given this texture's blocks
    /// (a block-compressed file with its own full mip chain).
    pub fn keeps_blocks(&self) -> bool {
        self.blocks.is_some()
    }
}

impl Level {
    /// The share of this level's texels whose alpha reaches `threshold`.
    pub fn coverage(&self, threshold: f32) -> f32 {
        coverage(self, threshold)
    }
}

/// A deterministic test image for a texture parameter no image is bound to
/// in the test suites: hashed colours over a gradient, on odd sizes (13 x 11,
/// a 9 x 7 x 5 volume, 3 layers of 8 x 6) so odd mip levels are exercised.
pub(crate) fn test_pattern(shape: Shape) -> Result<Texture, String> {
    let (w, h, d) = match shape {
        Shape::D2 => (13, 11, 1),
        Shape::D3 => (9, 7, 5),
        Shape::D2Array => (8, 6, 3),
        Shape::Cube => (8, 8, 6),
    };
    let texels = (0..w * h * d)
        .map(|i: u32| {
            let hash = i.wrapping_mul(2_654_435_761) >> 8;
            let (x, y) = (i % w, i / w % h);
            [x as f32 / w as f32, y as f32 / h as f32, (hash & 255) as f32 / 255.0, ((hash >> 8) & 255) as f32 / 255.0]
        })
        .collect();
    Texture::build(shape, w, h, d, texels, ColorSpace::Linear)
}

/// The share of a level's texels whose alpha reaches `threshold`.
pub(crate) fn coverage(level: &Level, threshold: f32) -> f32 {
    level.texels.iter().filter(|t| t[3] >= threshold).count() as f32 / level.texels.len() as f32
}

/// Coverage-preserving mip levels for alpha-tested textures: averaging
/// shrinks alpha where thin features meet transparency, so more texels fall
/// below the test threshold at each level and foliage thins out with
/// distance. For each level, a binary search finds the threshold whose
/// coverage equals level 0's, and the level's alpha is scaled so that
/// threshold lands on the real one (the method of the lecture notes).
fn preserve_coverage(levels: &mut [Level], threshold: f32) {
    let Some((top, rest)) = levels.split_first_mut() else { return };
    let want = coverage(top, threshold);
    for level in rest {
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        for _ in 0..20 {
            let mid = 0.5 * (lo + hi);
            if coverage(level, mid) > want {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        // Coverage is a step function of the threshold: take the side of the step nearer the target.
        let found = if (coverage(level, lo) - want).abs() < (coverage(level, hi) - want).abs() { lo } else { hi };
        if found > 0.0 {
            let scale = threshold / found;
            for t in &mut level.texels {
                t[3] = (t[3] * scale).min(1.0);
            }
        }
    }
}

/// Weights of the source texels that make destination texel `i` along a side
/// of `n` source texels: two halves for an even side, three taps for an odd one.
fn taps(n: u32, i: u32) -> [(u32, f32); 3] {
    if n == 1 {
        return [(0, 1.0), (0, 0.0), (0, 0.0)];
    }
    if n.is_multiple_of(2) {
        return [(2 * i, 0.5), (2 * i + 1, 0.5), (2 * i, 0.0)];
    }
    let m = n / 2;
    let nf = n as f32;
    [(2 * i, (m - i) as f32 / nf), (2 * i + 1, m as f32 / nf), (2 * i + 2, (i + 1) as f32 / nf)]
}

/// The next mip level: every side halved (rounding down, at least 1), the
/// depth too for a 3D texture.
/// `space` for texels already decoded from sRGB: what is left of it is
/// how the levels are built (a summed-area table, alpha-test coverage).
pub(crate) fn decoded(space: ColorSpace) -> ColorSpace {
    match space {
        ColorSpace::Srgb => ColorSpace::Linear,
        ColorSpace::SrgbSummedArea => ColorSpace::SummedArea,
        ColorSpace::SrgbCutout => ColorSpace::Cutout,
        other => other,
    }
}

/// Whether a file's whole chain of `sizes` is used as given: not when it is
/// level 0 alone, nor for a summed-area table, nor when asked to rebuild.
fn keeps_file_levels(sizes: &[(u32, u32, u32)], space: ColorSpace, rebuild: bool) -> bool {
    sizes.len() > 1 && !space.is_summed_area() && !rebuild
}

/// The sizes of a whole mip chain from `w` x `h` x `d` down to 1 x 1 (and depth
/// 1 for a volume; an array keeps its layers), as [`downsample`] makes it.
fn chain_sizes(shape: Shape, w: u32, h: u32, d: u32) -> Vec<(u32, u32, u32)> {
    let mut sizes = vec![(w, h, d)];
    let reduce_depth = shape == Shape::D3;
    while let Some(&(lw, lh, ld)) = sizes.last() {
        if lw == 1 && lh == 1 && (!reduce_depth || ld == 1) {
            break;
        }
        let half = |n: u32| (n / 2).max(1);
        sizes.push((half(lw), half(lh), if reduce_depth { half(ld) } else { ld }));
    }
    sizes
}

fn downsample(src: &Level, reduce_depth: bool) -> Level {
    let half = |n: u32| (n / 2).max(1);
    let (w, h) = (half(src.width), half(src.height));
    let d = if reduce_depth { half(src.depth) } else { src.depth };
    let mut out = Vec::with_capacity(w as usize * h as usize * d as usize);
    for z in 0..d {
        let zt = if reduce_depth { taps(src.depth, z) } else { [(z, 1.0), (z, 0.0), (z, 0.0)] };
        for y in 0..h {
            let yt = taps(src.height, y);
            for x in 0..w {
                let xt = taps(src.width, x);
                let mut acc = [0.0f32; 4];
                for &(sz, wz) in &zt {
                    for &(sy, wy) in &yt {
                        for &(sx, wx) in &xt {
                            let wgt = wz * wy * wx;
                            if wgt == 0.0 {
                                continue;
                            }
                            let t = src.texels[((sz * src.height + sy) * src.width + sx) as usize];
                            for k in 0..4 {
                                acc[k] += wgt * t[k];
                            }
                        }
                    }
                }
                out.push(acc);
            }
        }
    }
    Level { width: w, height: h, depth: d, texels: out }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn mip_levels_keep_the_mean_for_odd_and_even_sides() {
        for (w, h) in [(8, 8), (7, 5), (5, 1), (1, 9), (6, 3)] {
            let texels: Vec<[f32; 4]> =
                (0..w * h).map(|i| [(i % 7) as f32, (i * i % 11) as f32, 1.0, (i % 2) as f32]).collect();
            let t = Texture::from_texels(w, h, texels, ColorSpace::Linear).unwrap();
            let mean = |l: &Level| l.texels.iter().map(|t| f64::from(t[0])).sum::<f64>() / l.texels.len() as f64;
            let top = mean(&t.levels[0]);
            let last = t.levels.last().unwrap();
            assert_eq!((last.width, last.height), (1, 1), "{w}x{h}");
            for l in &t.levels {
                assert!((mean(l) - top).abs() < 1e-5, "{w}x{h} level {}x{}: {} vs {top}", l.width, l.height, mean(l));
            }
        }
    }

    #[test]
    fn fetch_clamps_level_layer_and_texel() {
        let t = Texture::build(Shape::D2Array, 2, 2, 3, (0..12).map(|i| [i as f32; 4]).collect(), ColorSpace::Linear)
            .unwrap();
        assert_eq!(t.levels.len(), 2, "layers are not reduced");
        assert_eq!(t.fetch(0, 1, 1, 2)[0], 11.0);
        assert_eq!(t.fetch(-3, 5, -1, 9)[0], 9.0, "clamped to level 0, texel (1, 0), layer 2: 8 + 1");
        assert_eq!(t.fetch(7, 0, 0, 0)[0], 1.5, "the last level averages layer 0");
    }
}
