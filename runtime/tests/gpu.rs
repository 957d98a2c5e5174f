//! GPU tests of the runtime: the embedding example against the interpreter,
//! the API on both backends, errors as values. Without an adapter they print
//! one line and pass, unless `PATINA_REQUIRE_GPU=1` (as in CI).

#![allow(clippy::expect_used, clippy::unwrap_used)]

#[path = "../examples/embed.rs"]
mod embed;

mod common;
use patina_runtime::compare;
use patina_runtime::{Backend, Program, Runtime};

/// A program checked without errors.
fn checked(src: &str) -> patina_compiler::Compilation {
    let c = patina_compiler::check("t.ptn", src, &mut patina_compiler::NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    c
}

fn gpu() -> Option<&'static Runtime> {
    common::gpu()
}

#[test]
fn the_embedding_example_computes_what_the_interpreter_does() {
    let Some(_) = gpu() else { return };
    let n = 48;
    // The host opens its own device: the runtime is not involved in running the spliced shader.
    let (device, queue) = embed::open_device().expect("a device");
    let pixels = embed::run(&device, &queue, n).expect("the host shader runs");
    let program = Program::compile("marble.ptn", include_str!("../../examples/marble.ptn")).unwrap();
    let mut request = patina_runtime::Request::new(0, 1, 1);
    for (name, v) in embed::host_params() {
        let text = v.iter().map(f32::to_string).collect::<Vec<_>>().join(",");
        program.set_text_for(&mut request, name, &text).expect("a valid value");
    }
    let points: Vec<[f32; 3]> = (0..n * n)
        .map(|i| {
            let [u, v] = embed::host_uv(i % n, i / n, n);
            [u, v, 0.0]
        })
        .collect();
    let want = program.eval_points(&request, &points).expect("evaluates");
    let mut worst = 0.0f32;
    for (got, want) in pixels.iter().zip(&want) {
        for k in 0..3 {
            worst = worst.max((got[k] - want[k]).abs());
        }
    }
    // The host's uv comes from its own WGSL arithmetic, so it may differ from the Rust
    // mapping by an ULP; marble is smooth, so that moves colours by far less than this.
    assert!(worst < 1e-3, "worst difference {worst}");
}

#[test]
fn the_api_renders_the_same_request_on_both_backends() {
    let Some(_) = gpu() else { return };
    let runtime = Runtime::new().expect("an adapter");
    let src = "texture rings(scale: float = 4.0 in 1.0..40.0, c: color = #ff8000) -> color { \
               c * fract(length(uv - 0.5) * scale) }";
    let mut program = Program::compile("rings.ptn", src).expect("compiles");
    program.set("scale", 9.0).expect("a float in range");
    assert!(program.set("scale", 400.0).is_err(), "outside the declared range");
    assert!(program.set("scale", [1.0f32, 2.0]).is_err(), "wrong shape");
    assert!(program.set("nope", 1.0).is_err(), "unknown name");
    let reflection = program.reflection().expect("reflects");
    assert_eq!(reflection["entry_points"][0]["params"]["members"][0]["name"], "scale");
    let r = program.request("rings", 96, 64).expect("an entry point");
    let cpu = program.render(&runtime, Backend::Cpu, &r).expect("CPU");
    let on_gpu = program.render(&runtime, Backend::Gpu, &r).expect("GPU");
    let again = program.render(&runtime, Backend::Auto, &r).expect("auto picks the GPU, cached pipeline");
    let c = compare(&cpu, &on_gpu);
    assert!(c.max_abs < 1e-4, "{c:?}");
    assert_eq!(on_gpu.pixels, again.pixels);
    // The value set is used: at scale 9 the ring at the corner is not what scale 4 gives.
    let default = Program::compile("rings.ptn", src).unwrap();
    let d = default.render(&runtime, Backend::Cpu, &default.request("rings", 96, 64).unwrap()).unwrap();
    assert_ne!(d.pixels, cpu.pixels);
}

#[test]
fn tall_images_are_rendered_in_bands_that_match_the_interpreter() {
    let Some(gpu) = gpu() else { return };
    let c = checked("texture t() -> vec4 { vec4(uv, fwidth(uv.x * 50.0), dy(uv.y * uv.y * 300.0)) }");
    let r = patina_runtime::Request::new(0, 16, 8001);
    let (img, timing) = common::render_gpu(gpu, &c.module, &r).expect("renders");
    assert!(timing.submissions > 1, "one band only: {timing:?}");
    let cpu = common::render_cpu(&c.module, &r).unwrap();
    let cmp = compare(&cpu, &img);
    assert!(cmp.max_abs < 1e-4, "{cmp:?}");
}

#[test]
fn gpu_errors_are_values() {
    let Some(gpu) = gpu() else { return };
    let c = checked("texture t(albedo: texture2d) -> float { 1.0 }");
    // The pipeline does not need the image; rendering without one is an error that names the parameter.
    let err = common::render_gpu(gpu, &c.module, &patina_runtime::Request::new(0, 4, 4)).expect_err("no image bound");
    assert!(matches!(err, patina_runtime::Error::UnboundTexture { .. }), "{err:?}");
    let err = err.to_string();
    assert!(err.contains("texture parameter `albedo` of `t` has no image bound"), "{err}");
    let c = checked("texture t() -> float { 1.0 }");
    let too_wide = patina_runtime::Request::new(0, 20_000, 2);
    assert!(common::render_gpu(gpu, &c.module, &too_wide).is_err());
}

#[test]
fn a_slice_range_renders_those_slices_of_the_volume_on_both_backends() {
    let Some(gpu) = gpu() else { return };
    let c = checked("use noise::{perlin};\nvolume v() -> float { perlin(position * 6.0) }");
    let full = patina_runtime::Request { depth: 4, ..patina_runtime::Request::new(0, 16, 12) };
    let part = patina_runtime::Request { slices: Some(1..3), ..full.clone() };
    let all = common::render_cpu(&c.module, &full).unwrap();
    let some = common::render_cpu(&c.module, &part).unwrap();
    assert_eq!(some.depth, 2);
    assert_eq!(some.pixels[..], all.pixels[16 * 12..3 * 16 * 12]);
    let (on_gpu, _) = common::render_gpu(gpu, &c.module, &part).unwrap();
    assert_eq!(on_gpu.depth, 2);
    let cmp = compare(&some, &on_gpu);
    assert!(cmp.max_abs < 1e-4, "{cmp:?}");
    let bad = patina_runtime::Request { slices: Some(3..5), ..full };
    assert!(common::render_cpu(&c.module, &bad).is_err());
}

/// A BC1 block with two endpoint colours and a different index in each texel.
fn bc1_block(c0: u16, c1: u16, seed: u32) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[..2].copy_from_slice(&c0.max(c1).to_le_bytes());
    b[2..4].copy_from_slice(&c0.min(c1).to_le_bytes());
    b[4..].copy_from_slice(&seed.wrapping_mul(2_654_435_761).to_le_bytes());
    b
}

#[test]
fn block_compressed_textures_with_their_own_mips_upload_natively_and_agree() {
    use common::render_cpu;
    use patina_compiler::tir::ColorSpace;
    use patina_runtime::{encode_ktx2 as encode, Ktx2Extent as Extent, Request, Texture};
    let Some(gpu) = gpu() else { return };
    // A 16 x 16 BC1 texture with its full chain: 16 blocks, 4, 1, 1, 1.
    let level = |blocks: u32, k: u32| -> Vec<u8> {
        (0..blocks).flat_map(|i| bc1_block(0xf800 ^ (i as u16 * 977), 0x07e0 | (k as u16 * 31), i * 7 + k)).collect()
    };
    let levels = vec![level(16, 0), level(4, 1), level(1, 2), level(1, 3), level(1, 4)];
    for (format, space) in [
        (patina_runtime::ktx2::Format::BC1_RGBA_UNORM_BLOCK, ColorSpace::Linear),
        (patina_runtime::ktx2::Format::BC1_RGBA_SRGB_BLOCK, ColorSpace::Linear),
        (patina_runtime::ktx2::Format::BC1_RGBA_UNORM_BLOCK, ColorSpace::Srgb),
    ] {
        let bytes = encode(format, Extent { width: 16, height: 16, depth: 0 }, &levels).unwrap();
        let t = std::sync::Arc::new(Texture::decode(&bytes, space).unwrap());
        assert!(t.keeps_blocks(), "a full chain keeps its blocks");
        assert_eq!(t.levels.len(), 5);
        let c = checked(
            "use tex::*;\ntexture t(img: texture2d) -> vec4 { let z = 1.0 / max(uv.y + 0.05, 0.05); \
             sample(img, vec2((uv.x - 0.5) * z, z) * 0.5, filter = NEAREST) * 0.5 + sample_level(img, uv, uv.x * 4.0) * 0.5 }",
        );
        let r = Request { textures: vec![(0, t)], ..Request::new(0, 48, 48) };
        let cpu = render_cpu(&c.module, &r).unwrap();
        let (on_gpu, timing) = common::render_gpu(gpu, &c.module, &r).unwrap();
        let bc = gpu.decodes_bc();
        assert_eq!(timing.native_textures, u32::from(bc), "native upload exactly where the adapter decodes BC");
        let cmp = compare(&cpu, &on_gpu);
        eprintln!("{format:?} {space:?}: native {bc}, max abs error {:.2e}", cmp.max_abs);
        // BC1 decoders may round the 1/3 and 2/3 blends to 8 bits differently:
        // 1/255 in the stored value, times the sRGB curve's steepest slope
        // (2.3, near white) for sRGB-encoded texels.
        let srgb = format == patina_runtime::ktx2::Format::BC1_RGBA_SRGB_BLOCK || space == ColorSpace::Srgb;
        let tolerance = match (bc, srgb) {
            (false, _) => 1e-4,
            (true, false) => 1.0 / 255.0 + 1e-6,
            (true, true) => 2.3 / 255.0,
        };
        assert!(cmp.max_abs <= tolerance, "{format:?} {space:?}: {cmp:?}");
    }
}

#[test]
fn every_scene_shape_renders_the_same_on_both_backends() {
    use patina_compiler::scene::{compose_scene, Light, LightKind, Scene, Shape};
    let Some(gpu) = gpu() else { return };
    // A textured, bump-mapped, partly metallic material under a spot with a gobo and a point light with a
    // cube map: every path of the scene renderer, and derivatives of the hit point's inputs.
    let c = checked(
        "use surface::*;\nuse noise::fbm;\nuse tex::*;\n\
         material m(img: texture2d in srgb) -> Surface { \
           let h = fbm(position * 6.0, 4); \
           let albedo = sample(img, uv * 2.0, wrap = REPEAT).rgb; \
           surface(albedo * (0.6 + 0.4 * h), roughness = 0.25 + 0.5 * h, metallic = smoothstep(0.3, 0.7, h), \
                   n = bump(normal, position, h, 0.03)) }\n\
         texture slats() -> float { select(0.2, 1.0, fract(uv.x * 6.0) < 0.5) }\n\
         texture bands() -> color { color(0.5 + 0.5 * sin(position.y * 20.0), 1.0, 0.8) }\n",
    );
    let img = std::sync::Arc::new(patina_runtime::Texture::test_pattern(patina_runtime::TextureShape::D2));
    let lights = vec![
        Light {
            kind: LightKind::Spot,
            position: [1.5, 2.0, 2.0],
            direction: [-1.5, -2.0, -2.0],
            color: [6.0, 5.5, 5.0],
            cone: [15.0, 30.0],
            filter: Some("slats".into()),
        },
        Light {
            kind: LightKind::Point,
            position: [-1.5, 1.5, 1.5],
            direction: [0.0; 3],
            color: [3.0, 3.0, 4.0],
            cone: [0.0, 1.0],
            filter: Some("bands".into()),
        },
    ];
    let mut report = Vec::new();
    for shape in Shape::ALL {
        let scene = Scene { lights: lights.clone(), ..Scene::new(shape) };
        let (module, entry) = compose_scene(&c.module, "m", &scene).unwrap();
        let r =
            patina_runtime::Request { textures: vec![(0, img.clone())], ..patina_runtime::Request::new(entry, 64, 64) };
        let cpu = common::render_cpu(&module, &r).unwrap();
        let (on_gpu, _) = common::render_gpu(gpu, &module, &r).unwrap();
        let cmp = patina_runtime::compare(&cpu, &on_gpu);
        // Lit pixels, not only background, are compared.
        let lit = cpu.pixels.iter().filter(|p| p[0] > 0.1).count();
        assert!(lit > 200, "{}: only {lit} lit pixels", shape.name());
        // At silhouettes a quad's screen derivatives of uv (from atan2 and acos on the sphere and torus, a few
        // ULP apart between libm and the GPU, and from neighbours that miss) choose the image's mip level:
        // measured up to 1.5e-3 there, 1e-5 elsewhere (as examples/projectors.ptn states).
        let tolerance = patina_runtime::Tolerance { max_abs: 2e-3, reason: "mip selection at silhouettes".into() };
        assert!(cmp.passes(&tolerance), "{}: {cmp:?}", shape.name());
        assert!(cmp.mean_abs < 1e-4, "{}: {cmp:?}", shape.name());
        report.push(format!("{} {:.1e}", shape.name(), cmp.max_abs));
    }
    println!("scene agreement: {}", report.join(", "));
}

#[test]
fn the_api_renders_a_material_in_a_scene_on_both_backends() {
    use patina_compiler::scene::{Scene, Shape};
    let Some(_) = gpu() else { return };
    let runtime = Runtime::new().unwrap();
    let mut program = Program::compile(
        "m.ptn",
        "use surface::*;\nmaterial m(tint: color = color(0.5)) -> Surface { surface(tint, roughness = 0.4) }",
    )
    .unwrap();
    program.set("tint", [0.9, 0.2, 0.1]).unwrap();
    let name = program.add_scene("m", &Scene::new(Shape::Torus)).unwrap();
    assert_eq!(name, "m_scene");
    // The scene's values are parameters like any other.
    program.set("light0_color", [2.0, 2.0, 2.0]).unwrap();
    let r = program.request(&name, 48, 48).unwrap();
    let cpu = program.render(&runtime, Backend::Cpu, &r).unwrap();
    let on_gpu = program.render(&runtime, Backend::Gpu, &r).unwrap();
    let c = compare(&cpu, &on_gpu);
    assert!(c.max_abs < 1e-4, "{c:?}");
    // The tint set before the scene was added carries over: red dominates where the torus is lit.
    let brightest = cpu.pixels.iter().max_by(|a, b| a[0].total_cmp(&b[0])).unwrap();
    assert!(brightest[0] > 2.0 * brightest[1], "{brightest:?}");
    let roughness = program.add_channel("m", "roughness").unwrap();
    let img = program.render(&runtime, Backend::Cpu, &program.request(&roughness, 4, 4).unwrap()).unwrap();
    assert!((img.pixels[0][0] - 0.4).abs() < 1e-6);
}

#[test]
fn baked_textures_bind_back_and_sample_alike_on_both_backends() {
    use patina_runtime::{BakeFormat as Format, BakeOptions as Options, Baked};
    let Some(gpu) = gpu() else { return };
    let marble = checked(include_str!("../../examples/marble.ptn"));
    let r = patina_runtime::Request::new(0, 64, 64);
    // The render that is baked is the GPU's here: it matches the interpreter's.
    let (image, _) = common::render_gpu(gpu, &marble.module, &r).unwrap();
    let on_cpu = common::render_cpu(&marble.module, &r).unwrap();
    assert!(compare(&on_cpu, &image).max_abs < 1e-4);
    let sampler =
        checked("use tex::*;\ntexture t(img: texture2d in srgb) -> color { sample(img, uv * 1.5 + 0.1).rgb }");
    for format in [Format::Bc7Srgb, Format::Bc1Srgb, Format::Rgba8Srgb] {
        let baked =
            Baked::new(&image, &Options { format, mips: true, ycocg: false, cutout: false }, &|_, _| {}).unwrap();
        let path = std::env::temp_dir().join(format!("patina-gpu-bake-{}-{}.ktx2", std::process::id(), format.name()));
        std::fs::write(&path, baked.to_ktx2().unwrap()).unwrap();
        let t = patina_runtime::Texture::load(&path, patina_compiler::tir::ColorSpace::Srgb).unwrap();
        let req = patina_runtime::Request {
            textures: vec![(0, std::sync::Arc::new(t))],
            ..patina_runtime::Request::new(0, 48, 48)
        };
        let cpu = common::render_cpu(&sampler.module, &req).unwrap();
        let (g, timing) = common::render_gpu(gpu, &sampler.module, &req).unwrap();
        let c = compare(&cpu, &g);
        // Blocks the GPU decodes itself may round blends by 1/255 (2.3/255 once sRGB-decoded), as stated for BC files.
        let tolerance = if format.is_compressed() && timing.native_textures > 0 { 2.5 / 255.0 } else { 1e-4 };
        assert!(c.max_abs <= tolerance, "{format:?}: {c:?}");
    }
}

#[test]
fn a_texture_bound_again_is_not_uploaded_again() {
    let Some(gpu) = gpu() else { return };
    let c = checked("use tex::*;\ntexture t(img: texture2d) -> vec4 { sample(img, uv) }");
    let img = std::sync::Arc::new(patina_runtime::Texture::test_pattern(patina_runtime::TextureShape::D2));
    let r = patina_runtime::Request { textures: vec![(0, img.clone())], ..patina_runtime::Request::new(0, 16, 16) };
    let (first, t1) = common::render_gpu(gpu, &c.module, &r).unwrap();
    let (second, t2) = common::render_gpu(gpu, &c.module, &r).unwrap();
    assert_eq!((t1.uploaded_textures, t2.uploaded_textures), (1, 0));
    assert_eq!(first.pixels, second.pixels);
    // A different texture (even with equal texels) is uploaded.
    let other = std::sync::Arc::new((*img).clone());
    let r = patina_runtime::Request { textures: vec![(0, other)], ..r };
    let (_, t3) = common::render_gpu(gpu, &c.module, &r).unwrap();
    assert_eq!(t3.uploaded_textures, 1);
}
