//! KTX2 texture files (Khronos' container for GPU textures): 2D and 3D
//! textures with their mip levels, written with the `ktx2` crate's header,
//! level-index and data-format-descriptor encoders.
//!
//! Layout: the 80-byte header, the level index, the data format descriptor,
//! the key/value data (`KTXwriter`, `KTXorientation`), then the levels from
//! the smallest to the largest, each aligned to its texel block size, as the
//! specification requires.

use ktx2::dfd::{Basic, Block};
use ktx2::{Format, Header, Index, LevelIndex};

/// A texture's size: `depth` is 0 for a 2D texture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Extent {
    /// Texels across level 0.
    pub width: u32,
    /// Texels down level 0.
    pub height: u32,
    /// Slices of a 3D texture; 0 for a 2D one.
    pub depth: u32,
}

fn key_value(out: &mut Vec<u8>, key: &str, value: &str) {
    let len = key.len() + 1 + value.len() + 1;
    out.extend_from_slice(&(len as u32).to_le_bytes());
    out.extend_from_slice(key.as_bytes());
    out.push(0);
    out.extend_from_slice(value.as_bytes());
    out.push(0);
    while !out.len().is_multiple_of(4) {
        out.push(0);
    }
}

/// Encodes a texture of `format` whose mip levels (level 0 first) are
/// `levels`, each already in the format's bytes.
pub fn encode(format: Format, size: Extent, levels: &[Vec<u8>]) -> Result<Vec<u8>, String> {
    if levels.is_empty() || size.width == 0 || size.height == 0 {
        return Err("a KTX2 texture needs a nonzero size and at least one level".into());
    }
    let (basic, type_size) =
        Basic::from_format(format).map_err(|e| format!("no KTX2 data format descriptor for {format:?}: {e:?}"))?;
    let block_bytes = usize::from(basic.bytes_planes[0]).max(1);
    let dfd_block = Block::Basic(basic).to_vec();
    let mut dfd = ((dfd_block.len() + 4) as u32).to_le_bytes().to_vec();
    dfd.extend_from_slice(&dfd_block);
    let mut kvd = Vec::new();
    key_value(&mut kvd, "KTXorientation", if size.depth > 0 { "rdi" } else { "rd" });
    key_value(&mut kvd, "KTXwriter", concat!("patina ", env!("CARGO_PKG_VERSION")));

    let index_len = levels.len() * LevelIndex::LENGTH;
    let dfd_offset = Header::LENGTH + index_len;
    let kvd_offset = dfd_offset + dfd.len();
    let mut out = vec![0u8; kvd_offset];
    out[dfd_offset..].copy_from_slice(&dfd);
    out.extend_from_slice(&kvd);
    // Level data is aligned to the least common multiple of the block size and 4.
    let align = if block_bytes % 4 == 0 { block_bytes } else { block_bytes * 4 / gcd(block_bytes, 4) };
    let mut index = vec![LevelIndex { byte_offset: 0, byte_length: 0, uncompressed_byte_length: 0 }; levels.len()];
    for (i, data) in levels.iter().enumerate().rev() {
        while !out.len().is_multiple_of(align) {
            out.push(0);
        }
        let n = data.len() as u64;
        index[i] = LevelIndex { byte_offset: out.len() as u64, byte_length: n, uncompressed_byte_length: n };
        out.extend_from_slice(data);
    }
    let header = Header {
        format: Some(format),
        type_size,
        pixel_width: size.width,
        pixel_height: size.height,
        pixel_depth: size.depth,
        layer_count: 0,
        face_count: 1,
        level_count: levels.len() as u32,
        supercompression_scheme: None,
        index: Index {
            dfd_byte_offset: dfd_offset as u32,
            dfd_byte_length: dfd.len() as u32,
            kvd_byte_offset: kvd_offset as u32,
            kvd_byte_length: kvd.len() as u32,
            sgd_byte_offset: 0,
            sgd_byte_length: 0,
        },
    };
    out[..Header::LENGTH].copy_from_slice(&header.as_bytes());
    for (i, l) in index.iter().enumerate() {
        let at = Header::LENGTH + i * LevelIndex::LENGTH;
        out[at..at + LevelIndex::LENGTH].copy_from_slice(&l.as_bytes());
    }
    Ok(out)
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}
