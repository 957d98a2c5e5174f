//! Cube maps (`texturecube`): six square faces, stored as the six layers of
//! an array in the order +x, -x, +y, -y, +z, -z, oriented as Direct3D,
//! Vulkan, DDS and KTX2 orient them (each face seen from inside the cube,
//! its image's top-left at `(0, 0)`). `tex::cube_face` in the standard
//! library maps a direction to a face and a point on it; [`direction`] here
//! is its inverse.
//!
//! A cube map binds from a DDS or KTX2 cube map, from six images named by a
//! path with `<FACE>` (replaced by `px`, `nx`, `py`, `ny`, `pz`, `nz`), or
//! from one latitude-longitude (equirectangular) image, resampled here into
//! faces with the orientation of `scene::direction_uv`.

use crate::texture::{decoded, Level, Shape, Texture};
use patina_compiler::tir::ColorSpace;
use std::path::{Path, PathBuf};

/// What a file name holds where the face's name goes.
pub(crate) const TOKEN: &str = "<FACE>";

/// The faces' names in a six-file path, in layer order.
pub(crate) const FACE_NAMES: [&str; 6] = ["px", "nx", "py", "ny", "pz", "nz"];

/// Whether `path` names six face images.
pub(crate) fn is_pattern(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(TOKEN))
}

/// The direction through point `(u, v)` of face `face` (`u`, `v` in [0, 1]
/// across the face image, (0, 0) at its top-left), not normalised: the
/// inverse of `tex::cube_face`.
pub(crate) fn direction(face: usize, u: f32, v: f32) -> [f32; 3] {
    let (s, t) = (2.0 * u - 1.0, 2.0 * v - 1.0);
    match face {
        0 => [1.0, -t, -s],
        1 => [-1.0, -t, s],
        2 => [s, 1.0, t],
        3 => [s, -1.0, -t],
        4 => [s, -t, 1.0],
        _ => [-s, -t, -1.0],
    }
}

/// The six files a `<FACE>` path names, in layer order.
pub(crate) fn face_paths(pattern: &Path) -> Vec<PathBuf> {
    let name = pattern.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    FACE_NAMES.iter().map(|f| pattern.with_file_name(name.replace(TOKEN, f))).collect()
}

/// A cube map from six face images (see [`face_paths`]), each read as
/// [`Texture::load`] reads a file, in `space`; the faces are square and of
/// one size, and the mip chain is built from their level 0s.
pub(crate) fn load_faces(pattern: &Path, space: ColorSpace) -> Result<Texture, String> {
    if space.is_summed_area() {
        return Err("a cube map has mip levels, not a summed-area table".into());
    }
    let mut texels = Vec::new();
    let mut side = None;
    for (face, path) in face_paths(pattern).iter().enumerate() {
        let t = Texture::read(path, space, true)?;
        if t.shape != Shape::D2 {
            return Err(format!("{}: a cube map's face is a 2D image", path.display()));
        }
        let (w, h) = (t.width(), t.height());
        if w != h {
            return Err(format!(
                "{}: a cube map's faces are square, and face {} is {w}x{h}",
                path.display(),
                FACE_NAMES[face]
            ));
        }
        match side {
            None => side = Some(w),
            Some(n) if n != w => {
                return Err(format!("{}: the faces of a cube map have one size: {n}x{n}, then {w}x{h}", path.display()))
            }
            Some(_) => {}
        }
        texels.extend_from_slice(&t.levels[0].texels);
    }
    let n = side.unwrap_or(1);
    Texture::build(Shape::Cube, n, n, 6, texels, decoded(space))
}

/// A cube map resampled from a latitude-longitude image's level 0 (already
/// linear): faces of a quarter of the image's width (at least 1), each
/// texel the mean of 2 x 2 bilinear samples of the image at the directions
/// through it, with longitude and latitude as `scene::direction_uv` gives
/// them (u = 0.5 toward +z, growing toward -x; v = 0 up), longitude wrapping
/// and latitude clamped. `space` says how the chain is built (the texels are
/// decoded already).
pub(crate) fn from_lat_long(image: &Level, space: ColorSpace) -> Result<Texture, String> {
    let (w, h) = (image.width as usize, image.height as usize);
    let n = (image.width / 4).max(1);
    crate::blocks::check_size(n, n, 6)?;
    let at = |x: i64, y: i64| {
        let x = x.rem_euclid(w as i64) as usize;
        let y = y.clamp(0, h as i64 - 1) as usize;
        image.texels[y * w + x]
    };
    let bilinear = |u: f32, v: f32| {
        let (x, y) = (u * w as f32 - 0.5, v * h as f32 - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (a, b, c, d) = (at(x0, y0), at(x0 + 1, y0), at(x0, y0 + 1), at(x0 + 1, y0 + 1));
        std::array::from_fn::<f32, 4, _>(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            top + (bottom - top) * fy
        })
    };
    let mut texels = Vec::with_capacity(n as usize * n as usize * 6);
    for face in 0..6 {
        for y in 0..n {
            for x in 0..n {
                let mut sum = [0f32; 4];
                for (sx, sy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                    let d = direction(face, (x as f32 + sx) / n as f32, (y as f32 + sy) / n as f32);
                    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    let u = (-d[0]).atan2(d[2]) / std::f32::consts::TAU + 0.5;
                    let v = (d[1] / len).clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
                    let s = bilinear(u, v);
                    for k in 0..4 {
                        sum[k] += 0.25 * s[k];
                    }
                }
                texels.push(sum);
            }
        }
    }
    Texture::build(Shape::Cube, n, n, 6, texels, decoded(space))
}
