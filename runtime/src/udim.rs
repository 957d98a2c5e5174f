//! UDIM tile sets: one texture stored as many image files, one per unit
//! square of texture space, named by tile number (`albedo.1001.png`,
//! `albedo.1002.png`, ...), as Mari, Substance and most DCC tools export
//! them and as OSL and MaterialX read them through `<UDIM>` in a file name.
//!
//! Tile `1001 + u + 10 v` covers `[u, u + 1) x [v, v + 1)`, ten tiles to a
//! row. A set binds to a `texture2d_array` parameter: layer `k` holds tile
//! `1001 + k`, densely from 1001 to the highest tile present, and one more
//! layer at the end holds the colour of missing tiles, which every tile the
//! set lacks reads as well (transparent black, or the missing-texture colour
//! when one is set). `tex::sample_udim` does the lookup.

use crate::texture::{decoded, Shape, Texture};
use patina_compiler::tir::ColorSpace;
use std::path::{Path, PathBuf};

/// What a file name holds where the tile number goes.
pub(crate) const TOKEN: &str = "<UDIM>";

/// The most tiles of a set: a texture array's layers, as WebGPU's default
/// limit (256) counts them, less the missing tiles' layer.
pub(crate) const MAX_TILES: u32 = 255;

/// Whether `path` names a UDIM tile set.
pub(crate) fn is_pattern(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(TOKEN))
}

/// The tiles of the set `pattern` names that exist, as (tile number, file),
/// in tile order. Only the file name may hold the token, once.
pub(crate) fn tiles(pattern: &Path) -> Result<Vec<(u32, PathBuf)>, String> {
    let name = pattern.file_name().and_then(|n| n.to_str()).ok_or("a UDIM path needs a file name")?;
    let (prefix, suffix) = name.split_once(TOKEN).ok_or("a UDIM path holds <UDIM> in its file name")?;
    if suffix.contains(TOKEN) {
        return Err(format!("{name} holds <UDIM> more than once"));
    }
    let dir = pattern.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(format!("cannot list {}: {e}", dir.display())),
    };
    let mut found = Vec::new();
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(file) = file.to_str() else { continue };
        let Some(digits) = file.strip_prefix(prefix).and_then(|rest| rest.strip_suffix(suffix)) else { continue };
        if digits.len() != 4 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Ok(tile) = digits.parse::<u32>() else { continue };
        // Tile numbers start at 1001.
        if tile > 1000 {
            found.push((tile, entry.path()));
        }
    }
    found.sort();
    Ok(found)
}

/// The tile set `pattern` names, decoded in `space`, as a texture array of
/// its tiles (see the module docs); `missing` is the colour of the tiles it
/// lacks (transparent black when `None`). Every tile must have the same
/// size. `Ok(None)` when no file of the set exists. Each tile is read as
/// [`Texture::load`] reads a file; the array's mip chain is built from the
/// tiles' level 0s.
pub(crate) fn load(pattern: &Path, space: ColorSpace, missing: Option<[f32; 4]>) -> Result<Option<Texture>, String> {
    if space.is_summed_area() {
        return Err("a UDIM tile set binds as a texture2d_array, which has mip levels, not a summed-area table".into());
    }
    let tiles = tiles(pattern)?;
    let Some(&(last, _)) = tiles.last() else { return Ok(None) };
    if last - 1001 >= MAX_TILES {
        return Err(format!(
            "tile {last} is beyond the {MAX_TILES} tiles from 1001 that a set holds (a texture array of 256 layers)"
        ));
    }
    let count = last - 1000 + 1;
    let mut size = None;
    let mut texels = Vec::new();
    let mut next = 1001;
    let fill = missing.unwrap_or([0.0; 4]);
    for (tile, path) in &tiles {
        let t = Texture::read(path, space, true)?;
        let (w, h) = (t.width(), t.height());
        match size {
            None => {
                crate::blocks::check_size(w, h, count)?;
                texels.reserve(w as usize * h as usize * count as usize);
                size = Some((w, h, path.clone()));
            }
            Some((sw, sh, ref first)) if (sw, sh) != (w, h) => {
                return Err(format!(
                    "the tiles of a set have one size: {} is {sw}x{sh}, {} is {w}x{h}",
                    first.display(),
                    path.display()
                ))
            }
            Some(_) => {}
        }
        let n = w as usize * h as usize;
        while next < *tile {
            texels.extend(std::iter::repeat_n(fill, n));
            next += 1;
        }
        texels.extend_from_slice(&t.levels[0].texels);
        next += 1;
    }
    let Some((w, h, _)) = size else { return Ok(None) };
    texels.extend(std::iter::repeat_n(fill, w as usize * h as usize));
    Texture::build(Shape::D2Array, w, h, count, texels, decoded(space)).map(Some)
}
