//! `patina bake`: every format written as DDS and KTX2 and read back by the
//! `ddsfile` and `ktx2` crates and by the runtime's own loader; PSNR floors
//! measured on the marble example; YCoCg and two-channel normal maps decoded
//! in Patina code; volumes; tileable mip levels; coverage kept for cutouts.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
use common::check;

use common::render_cpu;
use patina_compiler::tir::ColorSpace;
use patina_runtime::Texture;
use patina_runtime::{BakeFormat as Format, BakeOptions as Options, Baked};
use patina_runtime::{Image, Request};
use std::path::Path;

fn example(name: &str, w: u32, h: u32, d: u32) -> Image {
    let src = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(name)).unwrap();
    let m = check(&src);
    render_cpu(&m, &Request { depth: d, ..Request::new(0, w, h) }).unwrap()
}

fn baked(image: &Image, format: Format, mips: bool) -> Baked {
    Baked::new(image, &Options { format, mips, ycocg: false, cutout: false }, &|_, _| {}).unwrap()
}

const ALL: [Format; 13] = [
    Format::Rgba8,
    Format::Rgba8Srgb,
    Format::Rgba16f,
    Format::Rgba32f,
    Format::Bc1,
    Format::Bc1Srgb,
    Format::Bc3,
    Format::Bc3Srgb,
    Format::Bc4,
    Format::Bc5,
    Format::Bc6h,
    Format::Bc7,
    Format::Bc7Srgb,
];

#[test]
fn every_format_is_written_as_dds_and_ktx2_and_read_back() {
    // An odd size: levels of 36x20, 18x10, 9x5, 4x2, 2x1, 1x1, so partial blocks and tiny levels occur.
    let image = example("marble.ptn", 36, 20, 1);
    let dir = std::env::temp_dir().join(format!("patina-bake-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for format in ALL {
        let b = baked(&image, format, true);
        assert_eq!(b.levels.len(), 6, "{format:?}");
        // DDS: the header ddsfile reads says what was baked, and the data holds every level.
        let dds_bytes = b.to_dds().unwrap();
        let dds = ddsfile::Dds::read(&mut &dds_bytes[..]).unwrap();
        assert_eq!((dds.get_width(), dds.get_height(), dds.get_num_mipmap_levels()), (36, 20, 6), "{format:?}");
        assert_eq!(dds.get_dxgi_format(), Some(format.dxgi()), "{format:?}");
        assert_eq!(dds.data.len(), b.levels.iter().map(Vec::len).sum::<usize>(), "{format:?}");
        // KTX2: the ktx2 crate reads the header and every level.
        let ktx_bytes = b.to_ktx2().unwrap();
        let ktx = ktx2::Reader::new(&ktx_bytes[..]).unwrap();
        let h = ktx.header();
        assert_eq!((h.pixel_width, h.pixel_height, h.level_count, h.format), (36, 20, 6, Some(format.ktx2())));
        for (i, level) in ktx.levels().enumerate() {
            assert_eq!(level.data, &b.levels[i][..], "{format:?} level {i}");
        }
        // The runtime's loader binds both files and reads the texels the bake stored.
        for (ext, bytes) in [("dds", &dds_bytes), ("ktx2", &ktx_bytes)] {
            let path = dir.join(format!("{}.{ext}", format.name()));
            std::fs::write(&path, bytes).unwrap();
            let t = Texture::load(&path, ColorSpace::Linear).unwrap_or_else(|e| panic!("{format:?} {ext}: {e}"));
            assert_eq!((t.width(), t.height(), t.levels.len()), (36, 20, 6), "{format:?} {ext}");
            let stored = b.decode_level(0).unwrap();
            let srgb = format.is_srgb();
            for (got, want) in t.levels[0].texels.iter().zip(&stored) {
                for k in 0..format.channels() {
                    // The loader decodes sRGB formats to linear values.
                    let w = if srgb && k < 3 { patina_runtime::color::srgb_to_linear(want[k]) } else { want[k] };
                    assert!((got[k] - w).abs() < 1e-3, "{format:?} {ext}: {got:?} vs {want:?}");
                }
            }
        }
    }
}

#[test]
fn compressed_marble_keeps_its_quality_floors() {
    // Floors set from measurement (`patina bake examples/marble.ptn --size 512 --format F --report`, and
    // `--ycocg`), about 2 dB below what was measured on the veined marble: BC7 54.2 dB, BC1 40.8, BC3 42.1,
    // YCoCg in BC3 43.8, rgba8 60.2 (sRGB formats); SSIM measured 0.988, 0.923, 0.923, 0.947, 1.000.
    let image = example("marble.ptn", 512, 512, 1);
    for (format, ycocg, floor, ssim_floor) in [
        (Format::Bc7Srgb, false, 52.0, 0.98),
        (Format::Bc1Srgb, false, 38.5, 0.90),
        (Format::Bc3Srgb, false, 40.0, 0.90),
        (Format::Bc3, true, 41.5, 0.93),
        (Format::Rgba8Srgb, false, 58.0, 0.999),
    ] {
        let b = Baked::new(&image, &Options { format, mips: true, ycocg, cutout: false }, &|_, _| {}).unwrap();
        let r = b.report().unwrap();
        assert!(r[0].psnr > floor, "{format:?} ycocg {ycocg}: {:.2} dB at level 0, floor {floor}", r[0].psnr);
        let ssim = r[0].ssim.unwrap();
        assert!(ssim > ssim_floor, "{format:?} ycocg {ycocg}: SSIM {ssim:.4}, floor {ssim_floor}");
        // Smaller levels are still compressed reasonably (they are smoother, but have fewer texels per block).
        assert!(r[3].psnr > floor - 6.0, "{format:?}: level 3 {:.2} dB", r[3].psnr);
        let bits = if format == Format::Bc1Srgb {
            4.0
        } else if format == Format::Rgba8Srgb {
            32.0
        } else {
            8.0
        };
        assert_eq!(r[0].bits_per_texel, bits);
    }
    // YCoCg beats BC1 and plain BC3 on colour at the same or twice BC1's size.
    let psnr = |format, ycocg| {
        (Baked::new(&image, &Options { format, mips: false, ycocg, cutout: false }, &|_, _| {}).unwrap())
            .report()
            .unwrap()[0]
            .psnr
    };
    assert!(psnr(Format::Bc3, true) > psnr(Format::Bc3Srgb, false));
}

#[test]
fn ycocg_and_two_channel_normals_decode_in_patina_code() {
    // A YCoCg bake bound `in linear` and decoded by `tex::decode_ycocg` gives the colour back.
    let image = example("marble.ptn", 64, 64, 1);
    let b = Baked::new(&image, &Options { format: Format::Rgba8, mips: false, ycocg: true, cutout: false }, &|_, _| {})
        .unwrap();
    let texels = b.decode_level(0).unwrap();
    let t = std::sync::Arc::new(Texture::from_texels(64, 64, texels, ColorSpace::Linear).unwrap());
    let m =
        check("use tex::*;\ntexture t(img: texture2d) -> vec4 { decode_ycocg(texel_fetch(img, ivec2(uv * 64.0), 0)) }");
    let got = render_cpu(&m, &Request { textures: vec![(0, t)], ..Request::new(0, 64, 64) }).unwrap();
    let worst = got
        .pixels
        .iter()
        .zip(&image.pixels)
        .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
        .fold(0.0f32, f32::max);
    // 8-bit YCoCg of sRGB-encoded colour: about 2 steps of 1/255 in the encoding, less in linear terms.
    assert!(worst < 0.02, "worst {worst}");
    // A normal map's x and y in BC5; z comes back from `surface::decode_normal_xy`.
    let m = check(
        "texture n() -> vec3 { let v = normalize(vec3(sin(uv.x * 6.0) * 0.6, cos(uv.y * 5.0) * 0.5, 1.0)); v * 0.5 + 0.5 }",
    );
    let normals = render_cpu(&m, &Request::new(0, 64, 64)).unwrap();
    let b = baked(&normals, Format::Bc5, false);
    // The report compares the two channels BC5 keeps.
    let r = b.report().unwrap();
    assert!(r[0].psnr > 40.0 && r[0].ssim.unwrap() > 0.95, "{r:?}");
    let texels = b.decode_level(0).unwrap();
    assert!(texels.iter().all(|t| t[2] == 0.0), "BC5 keeps two channels");
    let t = std::sync::Arc::new(Texture::from_texels(64, 64, texels, ColorSpace::Linear).unwrap());
    let m = check(
        "use surface::*;\ntexture t(img: texture2d) -> vec3 { decode_normal_xy(texel_fetch(img, ivec2(uv * 64.0), 0).rg) }",
    );
    let got = render_cpu(&m, &Request { textures: vec![(0, t)], ..Request::new(0, 64, 64) }).unwrap();
    for (a, want) in got.pixels.iter().zip(&normals.pixels) {
        let w = [0, 1, 2].map(|k| want[k] * 2.0 - 1.0);
        let cos = a[0] * w[0] + a[1] * w[1] + a[2] * w[2];
        assert!(cos > 0.999, "{a:?} vs {w:?}");
    }
}

#[test]
fn volumes_bake_to_3d_textures_whose_levels_halve_the_depth() {
    let image = example("smoke.ptn", 16, 16, 8);
    let b = baked(&image, Format::Bc4, true);
    assert_eq!(
        b.reference.iter().map(|l| (l.width, l.height, l.depth)).collect::<Vec<_>>(),
        vec![(16, 16, 8), (8, 8, 4), (4, 4, 2), (2, 2, 1), (1, 1, 1)]
    );
    let ktx = b.to_ktx2().unwrap();
    let r = ktx2::Reader::new(&ktx[..]).unwrap();
    assert_eq!((r.header().pixel_depth, r.header().level_count), (8, 5));
    // BC4 slices: 16 blocks of 8 bytes per 16x16 slice.
    assert_eq!(r.levels().next().unwrap().data.len(), 8 * 16 * 8);
    let dds_bytes = b.to_dds().unwrap();
    let dds = ddsfile::Dds::read(&mut &dds_bytes[..]).unwrap();
    assert_eq!((dds.get_depth(), dds.get_num_mipmap_levels()), (8, 5));
    // Both files bind back as 3D textures holding the same texels.
    let t = Texture::decode(&ktx, ColorSpace::Linear).unwrap();
    assert_eq!((t.width(), t.height(), t.depth(), t.levels.len()), (16, 16, 8, 5));
    let from_dds = Texture::decode(&dds_bytes, ColorSpace::Linear).unwrap();
    assert_eq!((from_dds.width(), from_dds.height(), from_dds.depth()), (16, 16, 8));
    assert_eq!(from_dds.levels[0].texels, t.levels[0].texels);
}

#[test]
fn tileable_textures_stay_tileable_at_every_level() {
    let image = example("tileable.ptn", 128, 128, 1);
    let b = baked(&image, Format::Rgba32f, true);
    for l in &b.reference[..5] {
        let (w, h) = (l.width as usize, l.height as usize);
        let at = |x: usize, y: usize| l.texels[y * w + x][0];
        // The step across the wrap (last column to the first) is like the steps inside the image.
        let wrap: f32 = (0..h).map(|y| (at(w - 1, y) - at(0, y)).abs()).sum::<f32>() / h as f32;
        let inside: f32 = (0..h).map(|y| (at(w / 2, y) - at(w / 2 - 1, y)).abs()).sum::<f32>() / h as f32;
        assert!(wrap < 2.5 * inside + 1e-3, "{w}x{h}: wrap step {wrap}, inside {inside}");
    }
}

#[test]
fn cutout_bakes_keep_their_coverage_at_every_level() {
    let src =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/images/leaf.ptn")).unwrap();
    let image = render_cpu(&check(&src), &Request::new(0, 64, 64)).unwrap();
    let coverage =
        |l: &patina_runtime::Level| l.texels.iter().filter(|t| t[3] >= 0.5).count() as f32 / l.texels.len() as f32;
    let kept =
        Baked::new(&image, &Options { format: Format::Bc7Srgb, mips: true, ycocg: false, cutout: true }, &|_, _| {})
            .unwrap();
    let plain = baked(&image, Format::Bc7Srgb, true);
    let top = coverage(&kept.reference[0]);
    // Level 3 is 8x8: the correction keeps its coverage near the top's; plain averaging loses most of it.
    let (k3, p3) = (coverage(&kept.reference[3]), coverage(&plain.reference[3]));
    assert!((k3 - top).abs() < 0.05, "corrected {k3} vs {top}");
    assert!(p3 < 0.5 * top, "plain {p3} vs {top}");
}
