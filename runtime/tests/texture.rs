//! Image textures: loading and its limits, the colour space, mip levels, and
//! the standard library's `tex` filters and wrap modes checked against
//! references written here in Rust, evaluated by the interpreter.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
use common::check;

use common::{eval_points_with, render_cpu};
use patina_compiler::tir::{ColorSpace, ConstValue};
use patina_runtime::Request;
use patina_runtime::{Texture, TextureShape as Shape};
use std::sync::Arc;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("patina-texture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Texels as little-endian f32 RGBA bytes.
fn f32_bytes(texels: &[[f32; 4]]) -> Vec<u8> {
    texels.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

/// A DDS file (DX10 header) of a `width x height` 2D texture in `format`
/// with `data` as its payload: `mips` levels (or level 0 only), each of the
/// six faces in turn for a cube map.
fn dds_file(
    width: u32,
    height: u32,
    format: ddsfile::DxgiFormat,
    mips: Option<u32>,
    cube: bool,
    data: Vec<u8>,
) -> Vec<u8> {
    let mut dds = ddsfile::Dds::new_dxgi(ddsfile::NewDxgiParams {
        height,
        width,
        depth: None,
        format,
        mipmap_levels: mips,
        // ddsfile counts a cube map's faces as layers.
        array_layers: cube.then_some(6),
        caps2: None,
        is_cubemap: cube,
        resource_dimension: ddsfile::D3D10ResourceDimension::Texture2D,
        alpha_mode: ddsfile::AlphaMode::Unknown,
    })
    .unwrap();
    assert_eq!(dds.data.len(), data.len(), "the DDS payload's size");
    dds.data = data;
    let mut bytes = Vec::new();
    dds.write(&mut bytes).unwrap();
    bytes
}

/// A small test image: texel (x, y) has red x / w, green y / h, blue a hash, alpha 1.
fn test_texels(w: u32, h: u32) -> Vec<[f32; 4]> {
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let hash = (x.wrapping_mul(73_856_093) ^ y.wrapping_mul(19_349_663)) % 97;
            [x as f32 / w as f32, y as f32 / h as f32, hash as f32 / 97.0, 1.0]
        })
        .collect()
}

fn texture(w: u32, h: u32) -> Arc<Texture> {
    Arc::new(Texture::from_texels(w, h, test_texels(w, h), ColorSpace::Linear).unwrap())
}

/// Evaluates `body` (a vec4 expression of `uv` with `t` bound) at points.
fn eval(body: &str, t: &Arc<Texture>, pts: &[[f32; 3]]) -> Vec<[f32; 4]> {
    let m = check(&format!("use tex::*;\ntexture s(t: texture2d) -> vec4 {{ {body} }}"));
    eval_points_with(&m, 0, pts, &[], &[(0, t.clone())])
        .unwrap()
        .into_iter()
        .map(|v| [v[0], v[1], v[2], v[3]])
        .collect()
}

fn points(n: usize, lo: f32, hi: f32) -> Vec<[f32; 3]> {
    let mut x = 0x2545_f491u32;
    let mut r = move || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        lo + (hi - lo) * (x as f32 / u32::MAX as f32)
    };
    (0..n).map(|_| [r(), r(), 0.0]).collect()
}

fn close(a: [f32; 4], b: [f32; 4], tol: f32) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

/// The wrap modes, as the standard library's constants number them.
fn wrap_ref(i: i32, n: i32, mode: i32) -> i32 {
    match mode {
        0 => i.rem_euclid(n),
        1 => {
            let m = i.rem_euclid(2 * n);
            if m >= n {
                2 * n - 1 - m
            } else {
                m
            }
        }
        2 => i.clamp(0, n - 1),
        3 => {
            if i < 0 || i >= n {
                -1
            } else {
                i
            }
        }
        _ => (if i < 0 { -1 - i } else { i }).clamp(0, n - 1),
    }
}

#[test]
fn wrap_modes_match_their_definitions() {
    let m = check(
        "use tex::*;\ntexture s() -> vec4 { let i = int(floor(uv.x)); let n = int(uv.y); \
         vec4(float(wrap_index(i, n, REPEAT)), float(wrap_index(i, n, MIRROR)), float(wrap_index(i, n, CLAMP)), \
         float(wrap_index(i, n, BORDER)) + 100.0 * float(wrap_index(i, n, MIRROR_ONCE))) }",
    );
    let mut pts = Vec::new();
    for n in [1, 2, 5] {
        for i in -13..14 {
            pts.push([i as f32 + 0.5, n as f32, 0.0]);
        }
    }
    let got = common::eval_points(&m, 0, &pts, &[]).unwrap();
    for (p, v) in pts.iter().zip(got) {
        let (i, n) = (p[0].floor() as i32, p[1] as i32);
        let want = [wrap_ref(i, n, 0), wrap_ref(i, n, 1), wrap_ref(i, n, 2)];
        for k in 0..3 {
            assert_eq!(v[k] as i32, want[k], "mode {k}, i {i}, n {n}");
        }
        assert_eq!(v[3], (wrap_ref(i, n, 3) + 100 * wrap_ref(i, n, 4)) as f32, "border/mirror-once, i {i}, n {n}");
    }
}

/// Bilinear filtering of level 0 by the formula of the lecture notes: texel
/// centres at (i + 0.5) / size, weights (1 - f) and f per axis, repeat wrap.
fn bilinear_ref(tx: &[[f32; 4]], w: u32, h: u32, u: f32, v: f32, fade: bool) -> [f32; 4] {
    let (sx, sy) = (u * w as f32 - 0.5, v * h as f32 - 0.5);
    let (x0, y0) = (sx.floor(), sy.floor());
    let (mut fx, mut fy) = (sx - x0, sy - y0);
    if fade {
        fx = fx * fx * fx * (fx * (fx * 6.0 - 15.0) + 10.0);
        fy = fy * fy * fy * (fy * (fy * 6.0 - 15.0) + 10.0);
    }
    let at = |x: i32, y: i32| tx[(y.rem_euclid(h as i32) * w as i32 + x.rem_euclid(w as i32)) as usize];
    let (x0, y0) = (x0 as i32, y0 as i32);
    let mut out = [0.0; 4];
    for (k, o) in out.iter_mut().enumerate() {
        let top = at(x0, y0)[k] * (1.0 - fx) + at(x0 + 1, y0)[k] * fx;
        let bottom = at(x0, y0 + 1)[k] * (1.0 - fx) + at(x0 + 1, y0 + 1)[k] * fx;
        *o = top * (1.0 - fy) + bottom * fy;
    }
    out
}

#[test]
fn magnification_filters_match_references() {
    let (w, h) = (7, 5);
    let t = texture(w, h);
    let tx = test_texels(w, h);
    let pts = points(400, -1.3, 2.2);
    for (filter, fade) in [("BILINEAR", false), ("QUINTIC", true)] {
        let got = eval(&format!("sample_level(t, uv, 0.0, filter = {filter})"), &t, &pts);
        for (p, g) in pts.iter().zip(got) {
            let want = bilinear_ref(&tx, w, h, p[0], p[1], fade);
            assert!(close(g, want, 2e-6), "{filter} at {p:?}: {g:?} vs {want:?}");
        }
    }
    // Nearest: the texel the point falls in.
    let got = eval("sample_level(t, uv, 0.0, filter = NEAREST)", &t, &pts);
    for (p, g) in pts.iter().zip(got) {
        let (x, y) = ((p[0] * w as f32).floor() as i32, (p[1] * h as f32).floor() as i32);
        let want = tx[(y.rem_euclid(h as i32) * w as i32 + x.rem_euclid(w as i32)) as usize];
        assert!(close(g, want, 0.0), "NEAREST at {p:?}");
    }
    // Catmull-Rom interpolates (texel centres give the texels) and, like the
    // B-spline, reproduces a linear ramp exactly.
    let centres: Vec<[f32; 3]> =
        (0..w * h).map(|i| [((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32, 0.0]).collect();
    let got = eval("sample_level(t, uv, 0.0, filter = BICUBIC)", &t, &centres);
    for (i, g) in got.iter().enumerate() {
        assert!(close(*g, tx[i], 2e-6), "BICUBIC at texel {i}: {g:?} vs {:?}", tx[i]);
    }
    let ramp: Vec<[f32; 4]> = (0..64).map(|i| [(i % 8) as f32, (i / 8) as f32, 0.0, 1.0]).collect();
    let rt = Arc::new(Texture::from_texels(8, 8, ramp, ColorSpace::Linear).unwrap());
    let inner = points(200, 0.25, 0.75);
    for filter in ["BICUBIC", "BSPLINE"] {
        let got = eval(&format!("sample_level(t, uv, 0.0, filter = {filter}, wrap = CLAMP)"), &rt, &inner);
        for (p, g) in inner.iter().zip(got) {
            let want = [p[0] * 8.0 - 0.5, p[1] * 8.0 - 0.5];
            assert!((g[0] - want[0]).abs() < 1e-4 && (g[1] - want[1]).abs() < 1e-4, "{filter} ramp at {p:?}: {g:?}");
        }
    }
}

#[test]
fn border_and_clamp_outside_the_image() {
    let t = texture(4, 4);
    let out = [[-0.3, 0.5, 0.0], [1.4, 0.2, 0.0], [0.5, -2.0, 0.0]];
    let got = eval("sample_level(t, uv, 0.0, wrap = BORDER, border = vec4(9.0))", &t, &out);
    assert!(got.iter().all(|g| *g == [9.0; 4]), "{got:?}");
    let got = eval("sample_level(t, uv, 0.0, filter = NEAREST, wrap = CLAMP)", &t, &[[-5.0, -5.0, 0.0]]);
    assert_eq!(got[0], test_texels(4, 4)[0], "clamp to the corner texel");
    // Per-axis modes: u repeats while v clamps.
    let got = eval("sample_level(t, uv, 0.0, filter = NEAREST, wrap = REPEAT, wrap_v = CLAMP)", &t, &[[1.1, 3.0, 0.0]]);
    assert_eq!(got[0], test_texels(4, 4)[3 * 4], "u = 1.1 repeats to texel 0, v clamps to row 3");
}

#[test]
fn srgb_images_are_decoded_before_mip_levels_are_built() {
    // A black and white checker in sRGB: its half-size level is mid grey in linear light (0.5), not 0.5 in sRGB (0.214).
    let texels: Vec<[f32; 4]> =
        (0..16).map(|i| if (i % 4 + i / 4) % 2 == 0 { [1.0, 1.0, 1.0, 1.0] } else { [0.0, 0.0, 0.0, 1.0] }).collect();
    let t = Texture::from_texels(4, 4, texels, ColorSpace::Srgb).unwrap();
    assert!((t.levels[1].texels[0][0] - 0.5).abs() < 1e-6, "{:?}", t.levels[1].texels[0]);
    assert!((patina_runtime::color::srgb_to_linear(188.0 / 255.0) - 0.5029).abs() < 1e-3);
    // Loading an 8-bit PNG in each colour space.
    let path = scratch("grey.png");
    image::GrayImage::from_pixel(3, 2, image::Luma([188])).save(&path).unwrap();
    let lin = Texture::load(&path, ColorSpace::Linear).unwrap();
    let srgb = Texture::load(&path, ColorSpace::Srgb).unwrap();
    assert_eq!((lin.width(), lin.height()), (3, 2));
    assert!((lin.levels[0].texels[0][0] - 188.0 / 255.0).abs() < 1e-6);
    assert!((srgb.levels[0].texels[0][0] - 0.5029).abs() < 1e-3, "{:?}", srgb.levels[0].texels[0]);
    assert_eq!(srgb.levels[0].texels[0][3], 1.0, "alpha is never decoded");
}

#[test]
fn image_formats_load_and_bad_files_are_errors() {
    let rgba16 = scratch("deep.png");
    image::ImageBuffer::<image::Rgba<u16>, _>::from_pixel(2, 2, image::Rgba([65535, 32768, 0, 65535]))
        .save(&rgba16)
        .unwrap();
    let t = Texture::load(&rgba16, ColorSpace::Linear).unwrap();
    assert!((t.levels[0].texels[0][1] - 32768.0 / 65535.0).abs() < 1e-6);
    let exr = scratch("hdr.exr");
    image::Rgba32FImage::from_pixel(2, 1, image::Rgba([4.5, -1.0, 0.25, 1.0])).save(&exr).unwrap();
    assert_eq!(Texture::load(&exr, ColorSpace::Linear).unwrap().levels[0].texels[1], [4.5, -1.0, 0.25, 1.0]);
    // JPEG (lossy: close to the grey written) and Radiance HDR (float).
    let jpeg = scratch("grey.jpg");
    image::RgbImage::from_pixel(8, 8, image::Rgb([100, 100, 100])).save(&jpeg).unwrap();
    let t = Texture::load(&jpeg, ColorSpace::Linear).unwrap();
    assert!((t.levels[0].texels[9][1] - 100.0 / 255.0).abs() < 0.02, "{:?}", t.levels[0].texels[9]);
    let hdr = scratch("bright.hdr");
    image::Rgb32FImage::from_pixel(4, 2, image::Rgb([6.0, 0.5, 0.125])).save(&hdr).unwrap();
    let t = Texture::load(&hdr, ColorSpace::Linear).unwrap();
    let px = t.levels[0].texels[5];
    assert!((px[0] - 6.0).abs() < 0.05 && (px[2] - 0.125).abs() < 0.01 && px[3] == 1.0, "{px:?}");
    // The format is read from the contents: a PNG named .jpg still loads.
    let renamed = scratch("really-a-png.jpg");
    std::fs::copy(&rgba16, &renamed).unwrap();
    assert!(Texture::load(&renamed, ColorSpace::Linear).is_ok());

    let bytes = std::fs::read(&rgba16).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated.png", bytes[..bytes.len() / 2].to_vec(), "cannot decode"),
        ("text.png", b"not an image at all".to_vec(), "not an image"),
        ("empty.png", Vec::new(), "not an image"),
        // A PNG header claiming 0 x 0, and one claiming 60000 x 60000 (a decompression bomb).
        ("zero.png", png_header(0, 0), "cannot"),
        ("huge.png", png_header(60000, 60000), "cannot"),
        ("big.png", png_header(16000, 16000), "cannot"),
    ];
    for (name, data, expect) in cases {
        let path = scratch(name);
        std::fs::write(&path, &data).unwrap();
        let err = Texture::load(&path, ColorSpace::Linear).expect_err(name).to_string();
        assert!(err.contains(expect), "{name}: {err}");
    }
    let missing =
        Texture::load(std::path::Path::new("/no/such/image.png"), ColorSpace::Linear).unwrap_err().to_string();
    assert!(missing.contains("cannot read"), "{missing}");
    assert!(Texture::from_texels(0, 4, Vec::new(), ColorSpace::Linear).unwrap_err().to_string().contains("empty"));
    assert!(Texture::new(Shape::D3, 20000, 1, 1, Vec::new(), ColorSpace::Linear)
        .unwrap_err()
        .to_string()
        .contains("limit"));
}

/// The signature and IHDR chunk of a PNG of the given size, with no image data.
fn png_header(w: u32, h: u32) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
    out.extend_from_slice(&13u32.to_be_bytes());
    out.extend_from_slice(&ihdr);
    let crc = crc32(&ihdr);
    out.extend_from_slice(&crc.to_be_bytes());
    out
}

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in data {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 == 1 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

#[test]
fn atlas_tiles_do_not_bleed_at_any_level() {
    // A 2x2 atlas of 8x8 tiles, each one solid colour.
    let colours = [[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 1.0]];
    let texels: Vec<[f32; 4]> = (0..256).map(|i| colours[(i % 16 / 8) + 2 * (i / 16 / 8)]).collect();
    let t = Arc::new(Texture::from_texels(16, 16, texels, ColorSpace::Linear).unwrap());
    let mut pts = points(300, -0.2, 1.2);
    pts.extend([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.999, 0.5, 0.0]]);
    for lod in ["0.0", "1.0", "2.5", "3.0"] {
        for (tile, colour) in [("ivec2(1, 0)", colours[1]), ("ivec2(0, 1)", colours[2])] {
            let got = eval(&format!("sample_atlas(t, uv, {tile}, ivec2(2, 2), lod = {lod})"), &t, &pts);
            assert!(got.iter().all(|g| close(*g, colour, 1e-6)), "tile {tile} at lod {lod}: {:?}", got[0]);
        }
    }
    // Without the atlas clamp, plain bilinear sampling near the tile edge does bleed.
    let got = eval("sample_level(t, uv * 0.5 + vec2(0.5, 0.0), 0.0)", &t, &[[0.999, 0.5, 0.0]]);
    assert!(!close(got[0], colours[1], 1e-3), "the control should bleed: {:?}", got[0]);
}

/// Root-mean-square error of a checkerboard plane receding to the horizon
/// rendered with `body` (sampling `t` at `p`) against the checkerboard
/// integrated over each pixel by 16 x 16 supersampling.
fn minification_error(body: &str, t: &Arc<Texture>, n: u32) -> f64 {
    let plane = "let z = 1.0 / max(1.02 - uv.y, 0.02); let p = vec2((uv.x - 0.5) * z, z) * 0.5;";
    let space = if t.summed_area { " in sat" } else { "" };
    let m = check(&format!("use tex::*;\ntexture s(t: texture2d{space}) -> float {{ {plane} {body}.r }}"));
    let img = render_cpu(&m, &Request { textures: vec![(0, t.clone())], ..Request::new(0, n, n) }).unwrap();
    let fine = check(&format!(
        "texture s() -> float {{ {plane} let c = ivec2(floor(p * 8.0)); float(((c.x + c.y) % 2 + 2) % 2) }}"
    ));
    let ss = 16;
    let reference = render_cpu(&fine, &Request::new(0, n * ss, n * ss)).unwrap();
    let mut sq = 0.0;
    for y in 0..n {
        for x in 0..n {
            let mut s = 0.0;
            for j in 0..ss {
                for i in 0..ss {
                    s += f64::from(reference.pixels[((y * ss + j) * n * ss + x * ss + i) as usize][0]);
                }
            }
            let e = f64::from(img.pixels[(y * n + x) as usize][0]) - s / f64::from(ss * ss);
            sq += e * e;
        }
    }
    (sq / f64::from(n * n)).sqrt()
}

#[test]
fn minification_filters_alias_less_in_the_expected_order() {
    // An 8x8 checker of 8x8-texel squares, repeated: 64 x 64 texels with 7 mip levels.
    let texels: Vec<[f32; 4]> =
        (0..64 * 64).map(|i| if (i % 64 / 8 + i / 64 / 8) % 2 == 0 { [0.0; 4] } else { [1.0; 4] }).collect();
    let t = Arc::new(Texture::from_texels(64, 64, texels, ColorSpace::Linear).unwrap());
    let nearest = minification_error("sample(t, p, filter = NEAREST, mip = MIP_NONE)", &t, 48);
    let trilinear = minification_error("sample(t, p)", &t, 48);
    let aniso = minification_error("sample(t, p, aniso = 16)", &t, 48);
    let ewa = minification_error("sample(t, p, mip = MIP_EWA)", &t, 48);
    let sat_tex = Arc::new(t.summed_area().unwrap());
    let sat = minification_error("sample_sat(t, p)", &sat_tex, 48);
    eprintln!(
        "checker plane, RMS error against 16x16 supersampling: nearest {nearest:.4}, trilinear {trilinear:.4}, \
         16x anisotropic {aniso:.4}, summed-area table {sat:.4}, EWA {ewa:.4}"
    );
    assert!(trilinear < 0.8 * nearest, "trilinear {trilinear} vs nearest {nearest}");
    assert!(aniso < trilinear, "anisotropic {aniso} vs trilinear {trilinear}");
    assert!(sat < trilinear, "summed-area table {sat} vs trilinear {trilinear}");
    // The Gaussian of EWA against a box-filtered reference: better than trilinear and the
    // summed-area table, not than equal-weight (box) probes, which match the reference's box.
    assert!(ewa < sat && ewa < 0.7 * trilinear, "EWA {ewa} vs trilinear {trilinear} and the table {sat}");
}

#[test]
fn array_layers_and_volumes_are_sampled_trilinearly() {
    // A 4x4x4 volume whose value is its x index plus 10 times its z index.
    let texels: Vec<[f32; 4]> = (0..64).map(|i| [(i % 4) as f32 + 10.0 * (i / 16) as f32, 0.0, 0.0, 1.0]).collect();
    let vol = Arc::new(Texture::new(Shape::D3, 4, 4, 4, texels.clone(), ColorSpace::Linear).unwrap());
    let m = check("use tex::*;\nvolume s(t: texture3d) -> float { sample_level(t, position, 0.0).r }");
    let pts = [[0.5, 0.5, 0.5], [0.375, 0.9, 0.625], [0.125, 0.1, 0.125]];
    let got = eval_points_with(&m, 0, &pts, &[], &[(0, vol)]).unwrap();
    for (p, g) in pts.iter().zip(got) {
        // Linear in x and z between texel centres (clamped at the edges).
        let want = (p[0] * 4.0 - 0.5).clamp(0.0, 3.0) + 10.0 * (p[2] * 4.0 - 0.5).clamp(0.0, 3.0);
        assert!((g[0] - want).abs() < 1e-5, "{p:?}: {} vs {want}", g[0]);
    }
    let arr = Arc::new(Texture::new(Shape::D2Array, 4, 4, 4, texels, ColorSpace::Linear).unwrap());
    let m = check("use tex::*;\ntexture s(t: texture2d_array) -> float { sample_level(t, uv, 2, 0.0).r + float(texture_layers(t)) * 1000.0 }");
    let got = eval_points_with(&m, 0, &[[0.375, 0.5, 0.0]], &[], &[(0, arr)]).unwrap();
    assert!((got[0][0] - (4000.0 + 1.0 + 20.0)).abs() < 1e-4, "layer 2 at x = 1: {}", got[0][0]);
}

#[test]
fn a_texture_of_the_wrong_shape_is_an_error() {
    let m = check("use tex::*;\ntexture s(t: texture3d) -> float { sample_level(t, vec3(uv, 0.5), 0.0).r }");
    let err = render_cpu(&m, &Request { textures: vec![(0, texture(2, 2))], ..Request::new(0, 4, 4) })
        .unwrap_err()
        .to_string();
    assert!(err.contains("texture parameter `t` is a texture3d but the image bound to it is a texture2d"), "{err}");
}

#[test]
fn summed_area_tables_average_boxes_exactly_and_keep_precision() {
    // A 512 x 512 image of hashed values in [0, 1]: raw sums would reach 131072,
    // where an f32 step (1/64) is coarser than a texel's value.
    let (w, h) = (512u32, 512u32);
    let texels: Vec<[f32; 4]> = (0..w * h)
        .map(|i| {
            let v = (i.wrapping_mul(2_654_435_761) >> 8) as f32 / 16_777_216.0;
            [v, 1.0 - v, 0.5, 1.0]
        })
        .collect();
    let img = Texture::from_texels(w, h, texels.clone(), ColorSpace::Linear).unwrap();
    let sat = Arc::new(img.summed_area().unwrap());
    assert_eq!((sat.width(), sat.height()), (w + 1, h + 2));
    // Boxes given as centre and half extent in texels, some crossing the image's repeat.
    let boxes: [(f64, f64, f64, f64); 4] =
        [(100.5, 200.5, 3.0, 2.0), (256.0, 256.0, 40.25, 17.5), (5.0, 500.0, 9.0, 30.0), (300.3, 12.7, 0.5, 0.5)];
    let pts: Vec<[f32; 3]> =
        boxes.iter().map(|b| [(b.0 / f64::from(w)) as f32, (b.1 / f64::from(h)) as f32, 0.0]).collect();
    for (b, p) in boxes.iter().zip(&pts) {
        let body = format!(
            "use tex::*;\ntexture s(t: texture2d in sat) -> vec4 {{ sample_sat(t, uv, vec2({}, 0.0), vec2(0.0, {})) }}",
            2.0 * b.2 / f64::from(w),
            2.0 * b.3 / f64::from(h)
        );
        let got = eval_points_with(&check(&body), 0, &[*p], &[], &[(0, sat.clone())]).unwrap()[0].clone();
        // The exact average over the box of the repeated image, with partial texels weighted by coverage.
        let (x0, x1, y0, y1) = (b.0 - b.2, b.0 + b.2, b.1 - b.3, b.1 + b.3);
        let mut sum = 0.0f64;
        for ty in (y0.floor() as i64)..(y1.ceil() as i64) {
            let cy = (y1.min(ty as f64 + 1.0) - y0.max(ty as f64)).max(0.0);
            for tx in (x0.floor() as i64)..(x1.ceil() as i64) {
                let cx = (x1.min(tx as f64 + 1.0) - x0.max(tx as f64)).max(0.0);
                let t = texels[(ty.rem_euclid(h as i64) * w as i64 + tx.rem_euclid(w as i64)) as usize];
                sum += cx * cy * f64::from(t[0]);
            }
        }
        let want = sum / ((x1 - x0) * (y1 - y0));
        assert!((f64::from(got[0]) - want).abs() < 2e-4, "box {b:?}: {} vs {want}", got[0]);
    }
    // Binding an image where a table is declared, or the reverse, is an error.
    let m = check("use tex::*;\ntexture s(t: texture2d in sat) -> vec4 { sample_sat(t, uv) }");
    let err = render_cpu(&m, &Request { textures: vec![(0, texture(4, 4))], ..Request::new(0, 4, 4) })
        .unwrap_err()
        .to_string();
    assert!(err.contains("takes a summed-area table"), "{err}");
}

/// One BC1 block: red (colour 0) and blue (colour 1), texel indices by row:
/// row 0 all colour 0, row 1 all colour 1, rows 2 and 3 the two blends.
fn bc1_block() -> [u8; 8] {
    let (c0, c1) = (0xf800u16, 0x001fu16);
    let rows: u32 = 0b11_11_11_11 << 24 | 0b10_10_10_10 << 16 | 0b01_01_01_01 << 8;
    let mut b = [0u8; 8];
    b[..2].copy_from_slice(&c0.to_le_bytes());
    b[2..4].copy_from_slice(&c1.to_le_bytes());
    b[4..].copy_from_slice(&rows.to_le_bytes());
    b
}

#[test]
fn block_compressed_dds_and_ktx2_files_are_decoded() {
    // An 8 x 4 image: two BC1 blocks.
    let blocks: Vec<u8> = [bc1_block(), bc1_block()].concat();
    let ktx = patina_runtime::encode_ktx2(
        ktx2::Format::BC1_RGBA_UNORM_BLOCK,
        patina_runtime::Ktx2Extent { width: 8, height: 4, depth: 0 },
        std::slice::from_ref(&blocks),
    )
    .unwrap();
    let dds_bytes = dds_file(8, 4, ddsfile::DxgiFormat::BC1_UNorm, None, false, blocks.clone());
    for (what, bytes) in [("KTX2", ktx), ("DDS", dds_bytes)] {
        let t = Texture::decode(&bytes, ColorSpace::Linear).unwrap();
        assert_eq!((t.width(), t.height()), (8, 4), "{what}");
        let at = |x: i32, y: i32| t.fetch(0, x, y, 0);
        assert_eq!(at(5, 0), [1.0, 0.0, 0.0, 1.0], "{what}: colour 0 is red");
        assert_eq!(at(2, 1), [0.0, 0.0, 1.0, 1.0], "{what}: colour 1 is blue");
        // The blends: two thirds of one endpoint and one third of the other, to within 8-bit rounding.
        assert!(
            (at(0, 2)[0] - 2.0 / 3.0).abs() < 0.01 && (at(0, 2)[2] - 1.0 / 3.0).abs() < 0.01,
            "{what}: {:?}",
            at(0, 2)
        );
        assert!(
            (at(7, 3)[0] - 1.0 / 3.0).abs() < 0.01 && (at(7, 3)[2] - 2.0 / 3.0).abs() < 0.01,
            "{what}: {:?}",
            at(7, 3)
        );
    }
    // A truncated block stream is an error, not a panic.
    let short = patina_runtime::encode_ktx2(
        ktx2::Format::BC1_RGBA_UNORM_BLOCK,
        patina_runtime::Ktx2Extent { width: 8, height: 8, depth: 0 },
        &[blocks],
    )
    .unwrap();
    let err = Texture::decode(&short, ColorSpace::Linear).unwrap_err().to_string();
    assert!(err.contains("bytes"), "{err}");
}

#[test]
fn the_embedding_api_binds_images_by_name() {
    use patina_runtime::{Backend, Program, Runtime};
    let mut program = Program::compile(
        "api.ptn",
        "use tex::*;\ntexture show(img: texture2d in srgb, gain: float = 1.0) -> vec4 { texel_fetch(img, ivec2(0), 0) * gain }",
    )
    .unwrap();
    let request = program.request("show", 2, 2).unwrap();
    let runtime = Runtime::cpu();
    let err = program.render(&runtime, Backend::Cpu, &request).unwrap_err();
    assert!(matches!(err, patina_runtime::Error::UnboundTexture { .. }), "{err:?}");
    assert!(err.to_string().contains("texture parameter `img` of `show` has no image bound"), "{err}");
    let path = scratch("api.png");
    image::RgbaImage::from_pixel(2, 2, image::Rgba([255, 188, 0, 128])).save(&path).unwrap();
    program.bind("img", &path).unwrap();
    let image = program.render(&runtime, Backend::Cpu, &program.request("show", 2, 2).unwrap()).unwrap();
    let px = image.pixels[0];
    assert!(
        (px[0] - 1.0).abs() < 1e-6 && (px[1] - 0.5029).abs() < 1e-3 && (px[3] - 128.0 / 255.0).abs() < 1e-6,
        "{px:?}"
    );
    assert!(program.bind("gain", &path).unwrap_err().to_string().contains("not a texture"));
    assert!(program.bind("nothing", &path).unwrap_err().to_string().contains("no entry point"));
    assert!(program.bind("img", "/missing.png").unwrap_err().to_string().contains("cannot read"));
    program.bind_texture("img", Texture::from_texels(1, 1, vec![[0.25; 4]], ColorSpace::Linear).unwrap()).unwrap();
    let image = program.render(&runtime, Backend::Cpu, &program.request("show", 1, 1).unwrap()).unwrap();
    assert_eq!(image.pixels[0], [0.25; 4]);
}

#[test]
fn alpha_tested_textures_keep_their_coverage_in_every_mip_level() {
    // Foliage-like alpha: thin soft-edged strands over transparency, a few texels wide, in a 256 x 256 image.
    let (w, h) = (256u32, 256u32);
    let texels: Vec<[f32; 4]> = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            let v = (x * 0.9 + (y * 0.05).sin() * 6.0).sin() * (y * 0.21 + x * 0.03).sin();
            [0.2, 0.6, 0.1, ((v - 0.55) * 4.0).clamp(0.0, 1.0)]
        })
        .collect();
    let plain = Texture::from_texels(w, h, texels.clone(), ColorSpace::Linear).unwrap();
    let kept = Texture::from_texels(w, h, texels, ColorSpace::Cutout).unwrap();
    let cov = |t: &Texture| t.levels.iter().map(|l| l.coverage(0.5)).collect::<Vec<f32>>();
    let (before, after) = (cov(&plain), cov(&kept));
    eprintln!("coverage per level at alpha >= 0.5, plain box mips: {before:.3?}");
    eprintln!("coverage per level, coverage-preserving mips:       {after:.3?}");
    let want = before[0];
    // Levels of at least 8 x 8 texels can match the top's coverage closely; the smallest cannot, having few texels.
    for (k, l) in kept.levels.iter().enumerate().filter(|(_, l)| l.width >= 8) {
        assert!((after[k] - want).abs() < 0.02, "level {k} ({}x{}): {} vs {want}", l.width, l.height, after[k]);
    }
    // Without the correction the cutout thins out with distance.
    assert!(before[2] < 0.5 * want && before[4] < 0.05, "{before:?}");
    // Colour is untouched; only alpha is rescaled.
    assert_eq!(kept.levels[3].texels[5][..3], plain.levels[3].texels[5][..3]);
    let m = check("use surface::*;\ntexture s(leaf: texture2d in srgb_cutout) -> float { alpha_test(texel_fetch(leaf, ivec2(0), 2).a) }");
    assert_eq!(m.entry_points[0].params[0].color_space, ColorSpace::SrgbCutout);
}

#[test]
fn cube_maps_are_looked_up_by_direction_on_six_array_layers() {
    // Six 4x4 faces: each layer's red is its index, green the texel's column, blue its row.
    let texels: Vec<[f32; 4]> =
        (0..6 * 16).map(|i| [(i / 16) as f32, (i % 4) as f32, (i % 16 / 4) as f32, 1.0]).collect();
    let cube = Arc::new(Texture::new(Shape::D2Array, 4, 4, 6, texels, ColorSpace::Linear).unwrap());
    let m = check("use tex::*;\ntexture t(cube: texture2d_array, d: vec3) -> vec4 { sample_cube(cube, d) }");
    let at = |d: [f32; 3]| {
        let v =
            ConstValue::Composite(m.entry_points[0].params[1].ty, d.iter().map(|&x| ConstValue::Float(x)).collect());
        eval_points_with(&m, 0, &[[0.0; 3]], &[(1, v)], &[(0, cube.clone())]).unwrap()[0].clone()
    };
    // The six axes land on the centres of faces +x, -x, +y, -y, +z, -z (layers 0 to 5).
    for (face, d) in
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
            .iter()
            .enumerate()
    {
        let v = at(*d);
        // The centre of a 4x4 face is between texels 1 and 2: bilinear gives 1.5 in column and row.
        assert_eq!(v, vec![face as f32, 1.5, 1.5, 1.0], "face {face}");
    }
    // Orientation as Direct3D and Vulkan define it, seen from inside: on +x, -z runs to the right and -y down.
    let v = at([1.0, -0.75, -0.75]);
    assert!(v[1] > 2.5 && v[2] > 2.5, "toward the bottom right of +x: {v:?}");
    let v = at([-0.75, 0.75, 1.0]);
    assert!(v[0] == 4.0 && v[1] < 0.5 && v[2] < 0.5, "toward the top left of +z: {v:?}");
    let v = at([0.75, 1.0, 0.75]);
    assert!(v[0] == 2.0 && v[1] > 2.5 && v[2] > 2.5, "+y: +x right, +z down: {v:?}");
}

#[test]
fn grey_images_read_as_grey_in_every_colour_channel_with_alpha_one() {
    // The documented rule (docs/CLI.md, Images): grey g reads (g, g, g, 1), grey with alpha (g, g, g, a).
    let grey = scratch("grey.png");
    image::GrayImage::from_fn(3, 2, |x, y| image::Luma([(40 * x + 90 * y) as u8])).save(&grey).unwrap();
    let grey_alpha = scratch("grey_alpha.png");
    image::GrayAlphaImage::from_fn(3, 2, |x, y| image::LumaA([(40 * x) as u8, (60 + 80 * y) as u8]))
        .save(&grey_alpha)
        .unwrap();
    for (path, has_alpha) in [(&grey, false), (&grey_alpha, true)] {
        let t = Texture::load(path, ColorSpace::Linear).unwrap();
        for (i, px) in t.levels[0].texels.iter().enumerate() {
            let (x, y) = (i as u32 % 3, i as u32 / 3);
            let g = if has_alpha { (40 * x) as f32 / 255.0 } else { (40 * x + 90 * y) as f32 / 255.0 };
            let a = if has_alpha { (60 + 80 * y) as f32 / 255.0 } else { 1.0 };
            for (k, want) in [g, g, g, a].into_iter().enumerate() {
                assert!(
                    (px[k] - want).abs() < 1e-6,
                    "{}: texel ({x}, {y}) is {px:?}, not ({g}, {g}, {g}, {a})",
                    path.display()
                );
            }
        }
    }
}

#[test]
fn width_scales_the_footprint_and_blur_widens_it_by_a_fraction_of_the_texture() {
    let t = texture(64, 64);
    let pts = points(64, 0.05, 0.95);
    let (dx, dy) = ("vec2(0.004, 0.001)", "vec2(-0.0005, 0.003)");
    // width = (2, 3) is the derivatives scaled per axis (to the rounding of the product, done
    // at compile time on one side).
    let widened = eval(&format!("sample_grad(t, uv, {dx}, {dy}, aniso = 4, width = vec2(2.0, 3.0))"), &t, &pts);
    let scaled =
        eval(&format!("sample_grad(t, uv, {dx} * vec2(2.0, 3.0), {dy} * vec2(2.0, 3.0), aniso = 4)"), &t, &pts);
    assert!(widened.iter().zip(&scaled).all(|(a, b)| close(*a, *b, 1e-6)), "width differs from scaled derivatives");
    // And it matters: the footprint is larger.
    let plain = eval(&format!("sample_grad(t, uv, {dx}, {dy}, aniso = 4)"), &t, &pts);
    assert!(widened.iter().zip(&plain).any(|(a, b)| !close(*a, *b, 1e-3)));
    // blur adds to the longer component along each axis: ddx.x (0.004) and ddy.y (0.003) here.
    let blurred = eval(&format!("sample_grad(t, uv, {dx}, {dy}, blur = vec2(0.1, 0.2))"), &t, &pts);
    let by_hand = eval("sample_grad(t, uv, vec2(0.104, 0.001), vec2(-0.0005, 0.203))", &t, &pts);
    assert!(blurred.iter().zip(&by_hand).all(|(a, b)| close(*a, *b, 1e-6)), "blur is not where the rule puts it");
    // A blur of the whole texture reads its coarsest level: the mean.
    let mean = t.levels.last().unwrap().texels[0];
    for v in eval(&format!("sample_grad(t, uv, {dx}, {dy}, blur = vec2(1.0))"), &t, &pts) {
        assert!(close(v, mean, 1e-6), "{v:?} is not the mean {mean:?}");
    }
    // `sample` takes them too, on the screen derivatives.
    let m =
        check("use tex::*;\ntexture s(t: texture2d) -> vec4 { sample(t, uv, width = vec2(2.0), blur = vec2(0.01)) }");
    assert_eq!(m.entry_points.len(), 1);
}

#[test]
fn smartcubic_is_the_bspline_at_level_zero_and_small_levels_and_bilinear_between() {
    let t = texture(64, 64);
    let pts = points(32, 0.05, 0.95);
    let at = |level: u32, filter: &str| eval(&format!("sample_level(t, uv, {level}.0, filter = {filter})"), &t, &pts);
    // 64 x 64 has levels 64, 32, 16, 8, 4, 2, 1: the B-spline at 0 and at 5 (2 x 2) and 6, bilinear at 1 to 4.
    for level in 0..7 {
        let expected = if level == 0 || level >= 5 { "BSPLINE" } else { "BILINEAR" };
        assert_eq!(at(level, "SMARTCUBIC"), at(level, expected), "level {level}");
    }
    // And it differs from plain bilinear where the B-spline applies.
    assert_ne!(at(0, "SMARTCUBIC"), at(0, "BILINEAR"));
}

/// A 4 x 4 file of three levels unlike a box filter's: level 0 a black-and-white
/// checker, level 1 solid red, level 2 solid green (a box filter gives grey).
fn own_levels() -> [Vec<[f32; 4]>; 3] {
    let checker = (0..16).map(|i| if (i % 4 + i / 4) % 2 == 0 { [0.0, 0.0, 0.0, 1.0] } else { [1.0; 4] }).collect();
    [checker, vec![[1.0, 0.0, 0.0, 1.0]; 4], vec![[0.0, 1.0, 0.0, 1.0]]]
}

/// The file `own_levels` makes, in `format`: `ktx2`, `dds`, `exr` or `tiff`; `levels` of them.
fn own_levels_file(format: &str, levels: usize) -> Vec<u8> {
    let all = own_levels();
    let all = &all[..levels];
    match format {
        "ktx2" => {
            let bytes: Vec<Vec<u8>> = all.iter().map(|l| f32_bytes(l)).collect();
            let size = patina_runtime::Ktx2Extent { width: 4, height: 4, depth: 0 };
            patina_runtime::encode_ktx2(ktx2::Format::R32G32B32A32_SFLOAT, size, &bytes).unwrap()
        }
        "dds" => {
            let data = all.iter().flat_map(|l| f32_bytes(l)).collect();
            dds_file(4, 4, ddsfile::DxgiFormat::R32G32B32A32_Float, Some(levels as u32), false, data)
        }
        "exr" => {
            use exr::prelude::*;
            let channel = |c: usize, name: &str| {
                let level_data = all.iter().map(|l| FlatSamples::F32(l.iter().map(|t| t[c]).collect())).collect();
                AnyChannel::new(name, Levels::Mip { level_data, rounding_mode: exr::math::RoundingMode::Down })
            };
            let channels =
                AnyChannels::sort(vec![channel(0, "R"), channel(1, "G"), channel(2, "B"), channel(3, "A")].into());
            let encoding = Encoding {
                compression: Compression::Uncompressed,
                blocks: Blocks::Tiles(Vec2(4, 4)),
                line_order: LineOrder::Increasing,
            };
            let layer = Layer::new(Vec2(4, 4), LayerAttributes::default(), encoding, channels);
            let image = Image::from_layer(layer);
            let mut out = std::io::Cursor::new(Vec::new());
            image.write().to_buffered(&mut out).unwrap();
            out.into_inner()
        }
        "tiff" => {
            let mut out = std::io::Cursor::new(Vec::new());
            let mut encoder = tiff::encoder::TiffEncoder::new(&mut out).unwrap();
            for (k, l) in all.iter().enumerate() {
                let side = 4 >> k;
                let samples: Vec<f32> = l.iter().flatten().copied().collect();
                encoder.write_image::<tiff::encoder::colortype::RGBA32Float>(side, side, &samples).unwrap();
            }
            out.into_inner()
        }
        other => unreachable!("{other}"),
    }
}

#[test]
fn a_files_own_mip_chain_is_sampled_as_given_on_both_backends() {
    let m = check("use tex::*;\ntexture s(t: texture2d) -> vec4 { sample_level(t, uv, select(1.0, 2.0, uv.x > 0.5)) }");
    for format in ["ktx2", "dds", "exr", "tiff"] {
        let path = scratch(&format!("own_levels.{format}"));
        std::fs::write(&path, own_levels_file(format, 3)).unwrap();
        let t = Arc::new(Texture::load(&path, ColorSpace::Linear).unwrap());
        assert_eq!(t.levels.len(), 3, "{format}");
        assert!(t.has_file_levels(), "{format}");
        assert_eq!(t.levels[0].texels, own_levels()[0], "{format}: level 0");
        assert!(t.levels[1].texels.iter().all(|p| *p == [1.0, 0.0, 0.0, 1.0]), "{format}: {:?}", t.levels[1].texels);
        assert_eq!(t.levels[2].texels, vec![[0.0, 1.0, 0.0, 1.0]], "{format}");
        // Asked to rebuild, the chain is built from level 0 (grey).
        let rebuilt = Texture::load_with(&path, ColorSpace::Linear, true).unwrap();
        assert!(!rebuilt.has_file_levels() && (rebuilt.levels[2].texels[0][0] - 0.5).abs() < 1e-6, "{format}");
        assert_eq!(rebuilt.levels[0].texels, own_levels()[0], "{format}: level 0 rebuilt");
        // Sampling reads the file's levels, on the CPU and the GPU alike.
        let r = Request { textures: vec![(0, t.clone())], ..Request::new(0, 8, 8) };
        let cpu = render_cpu(&m, &r).unwrap();
        assert_eq!(cpu.pixels[0], [1.0, 0.0, 0.0, 1.0], "{format}: level 1 is the file's red");
        assert_eq!(cpu.pixels[7], [0.0, 1.0, 0.0, 1.0], "{format}: level 2 is the file's green");
        if let Some(gpu) = common::gpu() {
            let (g, _) = common::render_gpu(gpu, &m, &r).unwrap();
            for (a, b) in cpu.pixels.iter().zip(&g.pixels) {
                assert!(close(*a, *b, 1e-5), "{format}: CPU {a:?}, GPU {b:?}");
            }
        }
    }
    // Level 0 alone, or a partial chain: the chain is built from level 0.
    for (format, levels) in [("ktx2", 1), ("ktx2", 2), ("dds", 1), ("dds", 2), ("tiff", 1), ("tiff", 2)] {
        let path = scratch(&format!("own_levels_{levels}.{format}"));
        std::fs::write(&path, own_levels_file(format, levels)).unwrap();
        let built = Texture::load(&path, ColorSpace::Linear).unwrap();
        assert!(!built.has_file_levels() && (built.levels[2].texels[0][0] - 0.5).abs() < 1e-6, "{format} {levels}");
    }
}

/// Writes a UDIM tile set into a fresh directory: each listed tile a 4 x 4
/// PNG whose top half is `top` and bottom half `bottom`; returns the pattern.
fn udim_set(name: &str, tiles: &[(u32, [u8; 3], [u8; 3])], side: u32) -> std::path::PathBuf {
    let dir = scratch(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for &(tile, top, bottom) in tiles {
        let img = image::RgbImage::from_fn(side, side, |_, y| image::Rgb(if y < side / 2 { top } else { bottom }));
        img.save(dir.join(format!("paint.{tile}.png"))).unwrap();
    }
    dir.join("paint.<UDIM>.png")
}

#[test]
fn a_udim_tile_set_reads_each_tile_upright_and_missing_tiles_as_the_missing_colour_on_both_backends() {
    use patina_runtime::{Backend, Program, Runtime};
    let pattern = udim_set(
        "udim",
        &[(1001, [255, 0, 0], [0, 0, 255]), (1002, [0, 255, 0], [255, 255, 0]), (1012, [255, 0, 255], [0, 255, 255])],
        4,
    );
    let src = "use tex::*;\ntexture s(t: texture2d_array) -> vec4 { sample_udim_level(t, uv, 0.0, filter = NEAREST) }";
    let v = |c: [u8; 3]| [f32::from(c[0]) / 255.0, f32::from(c[1]) / 255.0, f32::from(c[2]) / 255.0, 1.0];
    for missing in [None, Some([0.25, 0.5, 0.75, 1.0])] {
        let mut p = Program::compile("s.ptn", src).unwrap();
        p.set_missing_texture(missing);
        p.bind("t", &pattern).unwrap();
        let fill = missing.unwrap_or([0.0; 4]);
        let at = |st: [f32; 2]| {
            let r = p.request("s", 1, 1).unwrap();
            let out = p.eval_points(&r, &[[st[0], st[1], 0.0]]).unwrap();
            [out[0][0], out[0][1], out[0][2], out[0][3]]
        };
        // v runs up: the lower part of tile 1001 is its image's bottom half.
        assert_eq!(at([0.5, 0.25]), v([0, 0, 255]), "1001, bottom");
        assert_eq!(at([0.5, 0.75]), v([255, 0, 0]), "1001, top");
        assert_eq!(at([1.5, 0.75]), v([0, 255, 0]), "1002, top");
        assert_eq!(at([1.2, 1.1]), v([0, 255, 255]), "1012, bottom");
        assert_eq!(at([1.2, 1.9]), v([255, 0, 255]), "1012, top");
        for st in [[0.5, 1.5], [2.5, 0.5], [-0.5, 0.5], [10.5, 0.5], [0.5, -0.5], [0.5, 2.5], [3.5, 1.5]] {
            assert_eq!(at(st), fill, "missing tile at {st:?}");
        }
        // Clamped at the tile's edge: just inside 1001's right edge reads 1001, not 1002.
        let r = p.request("s", 1, 1).unwrap();
        let edge = p.eval_points(&r, &[[0.999, 0.25, 0.0]]).unwrap();
        assert_eq!(edge[0][2], 1.0, "1001's edge: {:?}", edge[0]);
        // The CPU and the GPU agree over the layout, filtered.
        let mut p = Program::compile(
            "s.ptn",
            "use tex::*;\ntexture s(t: texture2d_array) -> vec4 { sample_udim(t, uv * vec2(4.0, 3.0) - vec2(0.3)) }",
        )
        .unwrap();
        p.set_missing_texture(missing);
        p.bind("t", &pattern).unwrap();
        let r = p.request("s", 32, 24).unwrap();
        let cpu = p.render(&Runtime::cpu(), Backend::Cpu, &r).unwrap();
        if let Some(gpu) = common::gpu() {
            let g = p.render(gpu, Backend::Gpu, &r).unwrap();
            for (a, b) in cpu.pixels.iter().zip(&g.pixels) {
                assert!(close(*a, *b, 1e-4), "CPU {a:?}, GPU {b:?}");
            }
        }
    }
}

#[test]
fn udim_tile_sets_refuse_what_they_cannot_hold() {
    use patina_runtime::Program;
    let array = "texture s(t: texture2d_array) -> vec4 { texel_fetch(t, ivec2(0), 0, 0) }";
    let bind = |src: &str, pattern: &std::path::Path| {
        let mut p = Program::compile("s.ptn", src).unwrap();
        p.bind("t", pattern).map(|_| p).map_err(|e| e.to_string())
    };
    let mixed = udim_set("udim_sizes", &[(1001, [0; 3], [0; 3])], 4);
    let big = image::RgbImage::new(8, 8);
    big.save(mixed.with_file_name("paint.1002.png")).unwrap();
    let e = bind(array, &mixed).unwrap_err();
    assert!(e.contains("4x4") && e.contains("8x8"), "{e}");
    let far = udim_set("udim_far", &[(1001, [0; 3], [0; 3]), (1300, [0; 3], [0; 3])], 2);
    let e = bind(array, &far).unwrap_err();
    assert!(e.contains("1300") && e.contains("255 tiles"), "{e}");
    let none = scratch("udim_none").join("paint.<UDIM>.png");
    let e = bind(array, &none).unwrap_err();
    assert!(e.contains("no tile"), "{e}");
    let one = udim_set("udim_one", &[(1001, [0; 3], [0; 3])], 2);
    let e = bind("texture s(t: texture2d) -> vec4 { texel_fetch(t, ivec2(0), 0) }", &one).unwrap_err();
    assert!(e.contains("texture2d_array"), "{e}");
    // With a missing-texture colour, a set with no tile is that colour.
    let mut p = Program::compile("s.ptn", array).unwrap();
    p.set_missing_texture(Some([1.0, 0.0, 0.0, 1.0]));
    p.bind("t", &none).unwrap();
    assert_eq!(p.substitutions().len(), 1);
}

/// The direction through point (u, v) of a cube face, as `tex::cube_face` places faces.
fn face_direction(face: usize, u: f32, v: f32) -> [f32; 3] {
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

fn normalized(d: [f32; 3]) -> [f32; 3] {
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    d.map(|c| c / l)
}

/// A smooth colour of direction: the unit direction, mapped into [0, 1].
fn sky(d: [f32; 3]) -> [f32; 4] {
    let n = normalized(d);
    [0.5 + 0.5 * n[0], 0.5 + 0.5 * n[1], 0.5 + 0.5 * n[2], 1.0]
}

/// A cube map of `n` texels a side whose texels are `sky` at their centres.
fn sky_cube(n: u32) -> Arc<Texture> {
    let mut texels = Vec::new();
    for face in 0..6 {
        for y in 0..n {
            for x in 0..n {
                texels.push(sky(face_direction(face, (x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32)));
            }
        }
    }
    Arc::new(Texture::new(Shape::Cube, n, n, 6, texels, ColorSpace::Linear).unwrap())
}

#[test]
fn seamless_cube_addressing_joins_every_edge_texel_to_its_neighbour_across_the_edge() {
    // For every face and every texel one beyond an edge, `cube_texel` names a
    // texel of the neighbouring face whose centre is within a texel of the
    // out-of-range texel's centre, and addressing is symmetric across the edge.
    let n = 4i32;
    let m = check(&format!(
        "use tex::*;\nvolume s() -> vec4 {{ let p = ivec2(floor(position.xy)); vec4(vec3(cube_texel(int(position.z), p, {n})), 0.0) }}"
    ));
    let mut pts = Vec::new();
    for face in 0..6 {
        for k in 0..n {
            for (x, y) in [(-1, k), (n, k), (k, -1), (k, n)] {
                pts.push([x as f32 + 0.5, y as f32 + 0.5, face as f32]);
            }
        }
    }
    let out = common::eval_points(&m, 0, &pts, &[]).unwrap();
    let centre =
        |face: usize, x: f32, y: f32| normalized(face_direction(face, (x + 0.5) / n as f32, (y + 0.5) / n as f32));
    let texel_angle = 2.0 / n as f32;
    for (p, o) in pts.iter().zip(&out) {
        let (face, x, y) = (p[2] as usize, p[0].floor(), p[1].floor());
        let (gx, gy, g) = (o[0], o[1], o[2] as usize);
        assert!(g != face && (0.0..n as f32).contains(&gx) && (0.0..n as f32).contains(&gy), "{p:?} -> {o:?}");
        let a = centre(face, x, y);
        let b = centre(g, gx, gy);
        let angle = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0).acos();
        assert!(angle < texel_angle, "face {face} ({x}, {y}) -> face {g} ({gx}, {gy}): {angle} rad apart");
    }
    // Symmetry: stepping out of the face from the texel found, across an edge it lies on,
    // comes back to the texel the step started beside.
    let mut steps = Vec::new();
    let mut want = Vec::new();
    for (p, o) in pts.iter().zip(&out) {
        let inside = [p[0].floor().clamp(0.0, (n - 1) as f32), p[1].floor().clamp(0.0, (n - 1) as f32), p[2]];
        let (gx, gy) = (o[0] as i32, o[1] as i32);
        let mut outward = Vec::new();
        if gx == 0 {
            outward.push((-1, gy));
        }
        if gx == n - 1 {
            outward.push((n, gy));
        }
        if gy == 0 {
            outward.push((gx, -1));
        }
        if gy == n - 1 {
            outward.push((gx, n));
        }
        assert!(!outward.is_empty(), "{o:?} is on an edge");
        for (x, y) in outward {
            steps.push([x as f32 + 0.5, y as f32 + 0.5, o[2]]);
            want.push(inside);
        }
    }
    let across = common::eval_points(&m, 0, &steps, &[]).unwrap();
    for (k, inside) in want.iter().enumerate() {
        // An edge texel next to a corner has two edges; one of the two steps leads back.
        let back = across
            .iter()
            .zip(&want)
            .enumerate()
            .any(|(j, (a, w))| w == inside && steps[j][2] == steps[k][2] && [a[0], a[1], a[2]] == *inside);
        assert!(back, "no way back to {inside:?} from face {}", steps[k][2]);
    }
}

#[test]
fn cube_maps_filter_seamlessly_across_edges_and_corners_on_both_backends() {
    let t = sky_cube(8);
    // Directions either side of the +x/+z edge, and near the +x/+y/+z corner.
    let eps = 1e-3;
    let pairs = [
        ([1.0, 0.3, 1.0 - eps], [1.0 - eps, 0.3, 1.0]),
        ([1.0, -0.6, 1.0 - eps], [1.0 - eps, -0.6, 1.0]),
        ([1.0, 1.0 - eps, 0.2], [1.0 - eps, 1.0, 0.2]),
        ([1.0, 1.0 - eps, 1.0 - eps], [1.0 - eps, 1.0 - eps, 1.0]),
        ([1.0 - eps, 1.0, 1.0 - eps], [1.0 - eps, 1.0 - eps, 1.0]),
    ];
    let pts: Vec<[f32; 3]> = pairs.iter().flat_map(|(a, b)| [*a, *b]).collect();
    let eval = |body: &str, t: &Arc<Texture>, ty: &str| {
        let m = check(&format!("use tex::*;\nvolume s(c: {ty}) -> vec4 {{ {body} }}"));
        eval_points_with(&m, 0, &pts, &[], &[(0, t.clone())]).unwrap()
    };
    let seamless = eval("sample_cube_level(c, position, 0.0)", &t, "texturecube");
    let mut clamped_t = (*t).clone();
    clamped_t.shape = Shape::D2Array;
    let clamped = eval("sample_cube(c, position, 0.0)", &Arc::new(clamped_t), "texture2d_array");
    for (k, (a, b)) in pairs.iter().enumerate() {
        let jump = |v: &[Vec<f32>]| (0..3).map(|c| (v[2 * k][c] - v[2 * k + 1][c]).abs()).fold(0.0, f32::max);
        // The function changes by about 1e-3 between the two directions; a seam jumps by a texel's worth.
        assert!(jump(&seamless) < 0.01, "{a:?} | {b:?}: seamless {:?} vs {:?}", seamless[2 * k], seamless[2 * k + 1]);
        assert!(jump(&clamped) > 0.02, "{a:?} | {b:?}: the array lookup clamps at the edge, a visible seam");
        // And the filtered value is the function, to within the bilinear error of an 8-texel face.
        let want = sky(*a);
        assert!((0..3).all(|c| (seamless[2 * k][c] - want[c]).abs() < 0.03), "{:?} vs {want:?}", seamless[2 * k]);
    }
    // Texel centres read their texels exactly.
    let centres: Vec<[f32; 3]> = (0..8).map(|x| face_direction(4, (x as f32 + 0.5) / 8.0, 0.5 / 8.0)).collect();
    let m = check("use tex::*;\nvolume s(c: texturecube) -> vec4 { sample_cube_level(c, position, 0.0) }");
    let got = eval_points_with(&m, 0, &centres, &[], &[(0, t.clone())]).unwrap();
    for (x, g) in got.iter().enumerate() {
        assert_eq!(&g[..4], &t.fetch(0, x as i32, 0, 4)[..], "texel {x} of +z");
    }
    // The CPU and the GPU agree over every direction of a sphere, every level, derivatives included.
    let m = check(
        "use tex::*;\nuse math::PI;\ntexture s(c: texturecube) -> vec4 {\n\
         let a = vec2(uv.x * 2.0 * PI, uv.y * PI);\n\
         let d = vec3(sin(a.y) * cos(a.x), cos(a.y), sin(a.y) * sin(a.x));\n\
         mix(sample_cube(c, d), sample_cube_level(c, d, uv.x * 4.0), 0.5) }",
    );
    let r = Request { textures: vec![(0, t.clone())], ..Request::new(0, 64, 32) };
    let cpu = render_cpu(&m, &r).unwrap();
    if let Some(gpu) = common::gpu() {
        let (g, _) = common::render_gpu(gpu, &m, &r).unwrap();
        for (a, b) in cpu.pixels.iter().zip(&g.pixels) {
            assert!(close(*a, *b, 1e-4), "CPU {a:?}, GPU {b:?}");
        }
    }
}

#[test]
fn cube_maps_bind_from_dds_ktx2_six_faces_and_lat_long_images() {
    use patina_runtime::Program;
    let t = sky_cube(4);
    let src = "use tex::*;\nvolume s(c: texturecube) -> vec4 { sample_cube_level(c, position, 0.0) }";
    let dirs: Vec<[f32; 3]> =
        vec![[1.0, 0.2, 0.3], [-0.4, -1.0, 0.1], [0.3, 0.5, -1.0], [0.7, 0.7, 0.7], [-1.0, 0.99, -0.98]];
    let want = {
        let m = check(src);
        eval_points_with(&m, 0, &dirs, &[], &[(0, t.clone())]).unwrap()
    };
    let read = |path: &std::path::Path| {
        let mut p = Program::compile("s.ptn", src).unwrap();
        p.bind("c", path).unwrap();
        let r = p.request("s", 1, 1).unwrap();
        p.eval_points(&r, &dirs).unwrap()
    };
    let agree = |what: &str, got: Vec<Vec<f32>>, tol: f32| {
        for (g, w) in got.iter().zip(&want) {
            assert!(g.iter().zip(w).all(|(a, b)| (a - b).abs() <= tol), "{what}: {g:?} vs {w:?}");
        }
    };
    // DDS: a cube map's six faces.
    // The faces are the layers of level 0, in order.
    let bytes = dds_file(4, 4, ddsfile::DxgiFormat::R32G32B32A32_Float, None, true, f32_bytes(&t.levels[0].texels));
    let path = scratch("sky.dds");
    std::fs::write(&path, &bytes).unwrap();
    assert_eq!(Texture::load(&path, ColorSpace::Linear).unwrap().shape, Shape::Cube);
    agree("DDS", read(&path), 0.0);
    // KTX2: faceCount 6 (the header's field at byte 36), level 0 holding the six faces.
    let mut ktx = patina_runtime::encode_ktx2(
        ktx2::Format::R32G32B32A32_SFLOAT,
        patina_runtime::Ktx2Extent { width: 4, height: 4, depth: 0 },
        &[f32_bytes(&t.levels[0].texels)],
    )
    .unwrap();
    ktx[36..40].copy_from_slice(&6u32.to_le_bytes());
    let path = scratch("sky.ktx2");
    std::fs::write(&path, &ktx).unwrap();
    agree("KTX2", read(&path), 0.0);
    // Six images, named by <FACE>.
    let dir = scratch("sky_faces");
    std::fs::create_dir_all(&dir).unwrap();
    for (face, name) in ["px", "nx", "py", "ny", "pz", "nz"].iter().enumerate() {
        let texels = &t.levels[0].texels[face * 16..(face + 1) * 16];
        let img = image::Rgba32FImage::from_fn(4, 4, |x, y| image::Rgba(texels[(y * 4 + x) as usize]));
        image::DynamicImage::ImageRgba32F(img).save(dir.join(format!("sky_{name}.exr"))).unwrap();
    }
    agree("six faces", read(&dir.join("sky_<FACE>.exr")), 0.0);
    // A latitude-longitude image of the same function, resampled into faces: close, not exact.
    let (w, h) = (64u32, 32u32);
    let img = image::Rgba32FImage::from_fn(w, h, |x, y| {
        let (u, v) = ((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
        // scene::direction_uv's inverse: u = atan2(-x, z) / 2pi + 0.5, v = acos(y) / pi.
        let (lon, lat) = ((u - 0.5) * std::f32::consts::TAU, v * std::f32::consts::PI);
        image::Rgba(sky([-lat.sin() * lon.sin(), lat.cos(), lat.sin() * lon.cos()]))
    });
    let path = scratch("sky_latlong.exr");
    image::DynamicImage::ImageRgba32F(img).save(&path).unwrap();
    agree("lat-long", read(&path), 0.08);
    // Refusals: faces of two sizes, a missing face, six faces for a 2D texture.
    std::fs::copy(dir.join("sky_px.exr"), dir.join("bad_px.exr")).unwrap();
    let e = Program::compile("s.ptn", src).unwrap().bind("c", dir.join("bad_<FACE>.exr")).unwrap_err().to_string();
    assert!(e.contains("bad_nx.exr"), "{e}");
    let e = Program::compile("s.ptn", "texture s(c: texture2d) -> vec4 { texel_fetch(c, ivec2(0), 0) }")
        .unwrap()
        .bind("c", dir.join("sky_<FACE>.exr"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("texturecube"), "{e}");
}
