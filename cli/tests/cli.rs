//! The `patina` command line as a user runs it: exit codes, output formats
//! and IO errors.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn patina(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_patina")).args(args).output().expect("run patina")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn case(path: &str) -> String {
    repo().join("tests/cases").join(path).display().to_string()
}

fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("patina-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("write temp file");
    path
}

#[test]
fn clean_program_exits_zero_and_prints_nothing() {
    let out = patina(&["check", &repo().join("examples/marble.ptn").display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty() && out.stdout.is_empty());
}

#[test]
fn errors_exit_one_with_rendered_diagnostics() {
    let out = patina(&["check", &case("err/E0200_type_mismatch.ptn")]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("error[E0200]: expected `float`, found `vec2`"), "{err}");
    assert!(err.contains("^^^^^^^^^ this is `vec2`"), "{err}");
    assert!(err.contains("2 error(s), 0 warning(s)"), "{err}");
}

#[test]
fn warnings_alone_exit_zero() {
    let out = patina(&["check", &case("err/W0001_unused_variable.ptn")]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("warning[W0001]"));
}

#[test]
fn several_files_report_all_and_fail_if_any_fails() {
    let out = patina(&["check", &case("ok/loops.ptn"), &case("err/E0215_break_outside_loop.ptn")]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("E0215"));
}

#[test]
fn json_format_is_machine_readable() {
    let out = patina(&["check", "--format", "json", &case("err/E0100_unknown_name.ptn")]);
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let items = v.as_array().expect("an array");
    assert_eq!(items.len(), 3);
    let first = &items[0];
    assert_eq!(first["code"], "E0100");
    assert_eq!(first["severity"], "error");
    assert_eq!(first["message"], "unknown name `lenght`");
    assert_eq!(first["line"], 3);
    assert_eq!(first["column"], 5);
    assert!(first["end"].as_u64() > first["start"].as_u64());
    assert_eq!(first["notes"][0], "did you mean `length`?");
    assert!(first["file"].as_str().is_some_and(|f| f.ends_with("E0100_unknown_name.ptn")));
}

#[test]
fn json_labels_carry_positions() {
    let out = patina(&["check", "--format", "json", &case("err/E0104_duplicate_definition.ptn")]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let label = &v[0]["labels"][0];
    assert_eq!(label["message"], "first declared here");
    assert_eq!(label["line"], 3);
}

#[test]
fn emit_tir_prints_the_typed_ir() {
    let out = patina(&["check", "--emit", "tir", &case("ok/control_flow.ptn")]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("fn#1 main::pick(x#0: float) -> float {"), "{text}");
}

#[test]
fn missing_file_is_a_usage_error() {
    let out = patina(&["check", "/definitely/not/here.ptn"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("error[E1002]: cannot read /definitely/not/here.ptn"), "{err}");
}

#[test]
fn directory_is_a_usage_error() {
    let out = patina(&["check", &repo().join("examples").display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a directory"));
}

#[test]
fn non_utf8_source_is_e0009_at_the_first_bad_byte() {
    let path = scratch("latin1.ptn", b"texture t() -> float { 1.0 } // caf\xe9\n");
    let out = patina(&["check", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("error[E0009]: the file is not valid UTF-8: byte 35 starts a bad sequence"), "{err}");
    // The span points at the bad byte: line 1, column 36.
    assert!(err.contains("latin1.ptn:1:36"), "{err}");
}

#[test]
fn oversized_source_is_e0005() {
    let path = scratch("big.ptn", &vec![b' '; (1 << 20) + 10]);
    let out = patina(&["check", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains("error[E0005]: source file is 1048586 bytes, the limit is 1048576"));
}

#[test]
fn user_modules_load_from_the_importing_files_directory() {
    let dir = std::env::temp_dir().join(format!("patina-cli-mods-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    std::fs::write(dir.join("stripes.ptn"), "pub fn stripes(x: float) -> float { fract(x * 8.0) }\n").expect("write");
    std::fs::write(dir.join("main.ptn"), "use stripes::{stripes};\ntexture t() -> float { stripes(uv.x) }\n")
        .expect("write");
    let out = patina(&["check", &dir.join("main.ptn").display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let out = patina(&["check", &scratch("lonely.ptn", b"use nowhere::{x};\n").display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("error[E0102]: no module named `nowhere`"));
}

#[test]
fn bad_usage_exits_two() {
    assert_eq!(patina(&["check"]).status.code(), Some(2));
    assert_eq!(patina(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(patina(&["check", "--format", "yaml", "x.ptn"]).status.code(), Some(2));
    assert_eq!(patina(&["--help"]).status.code(), Some(0));
}

#[test]
fn every_example_checks_cleanly() {
    let examples = repo().join("examples");
    let mut n = 0;
    for entry in std::fs::read_dir(&examples).expect("examples dir").flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "ptn") {
            let out = patina(&["check", &path.display().to_string()]);
            assert_eq!(out.status.code(), Some(0), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
            n += 1;
        }
    }
    assert!(n >= 1);
}

#[test]
fn compile_emits_every_text_target() {
    let marble = repo().join("examples/marble.ptn").display().to_string();
    for (kind, needle) in [
        ("wgsl", "fn marble(uv: vec2<f32>, position: vec3<f32>, normal: vec3<f32>, time: f32, tangent: vec3<f32>, bitangent: vec3<f32>, view: vec3<f32>, light: vec3<f32>) -> vec3<f32>"),
        ("glsl", "#version 450 core"),
        ("msl", "#include <metal_stdlib>"),
        ("hlsl", "float3 marble("),
        ("naga", "entry_points: ["),
    ] {
        let out = patina(&["compile", &marble, "--emit", kind]);
        assert_eq!(out.status.code(), Some(0), "{kind}: {}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains(needle), "{kind} output lacks {needle:?}:\n{}", &text[..text.len().min(2000)]);
    }
}

#[test]
fn compile_reflect_describes_the_parameter_block() {
    let out = patina(&["compile", &repo().join("examples/marble.ptn").display().to_string(), "--emit", "reflect"]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let ep = &v["entry_points"][0];
    assert_eq!(ep["name"], "marble");
    assert_eq!(ep["fragment_entry"], "fs_marble");
    assert_eq!(ep["output"]["type"], "color");
    assert_eq!(ep["params"]["binding"], 1);
    let members = ep["params"]["members"].as_array().expect("members");
    let names: Vec<&str> = members.iter().map(|m| m["name"].as_str().unwrap_or("")).collect();
    assert_eq!(names, ["scale", "warp", "octaves", "base", "vein"]);
    assert_eq!(members[3]["offset"], 16);
    assert_eq!(members[4]["offset"], 32);
    assert_eq!(ep["params"]["size"], 48);
    assert_eq!(members[0]["default"], 4.0);
    assert_eq!(members[0]["range"][1], 64.0);
    assert_eq!(members[0]["doc"], "How many stripes fit across the texture.");
    assert_eq!(v["globals"]["binding"], 0);
}

#[test]
fn compile_spirv_needs_an_output_file_and_writes_a_module() {
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let out = patina(&["compile", &marble, "--emit", "spirv"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("-o FILE"));
    let path = scratch("marble.spv", b"");
    let out = patina(&["compile", &marble, "--emit", "spirv", "-o", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&path).expect("spv");
    assert_eq!(&bytes[..4], &0x0723_0203u32.to_le_bytes(), "SPIR-V magic number");
}

#[test]
fn compile_reports_entry_and_program_errors() {
    let multi = case("ok/multi_entry.ptn");
    let out = patina(&["compile", &multi, "--emit", "glsl"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("choose one with --entry"));
    let out = patina(&["compile", &multi, "--entry", "bands", "--emit", "glsl"]);
    assert_eq!(out.status.code(), Some(0));
    let out = patina(&["compile", &multi, "--entry", "nope", "--emit", "wgsl"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no entry point `nope`; the file has: clouds, bands, fog"));
    let out = patina(&["compile", &case("err/E0200_type_mismatch.ptn"), "--emit", "wgsl"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    assert!(String::from_utf8_lossy(&out.stderr).contains("error[E0200]"));
    let out =
        patina(&["compile", &repo().join("tests/cases/modules/shapes.ptn").display().to_string(), "--emit", "wgsl"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no `texture` or `volume` entry point"));
}

#[test]
fn render_writes_a_png_of_the_requested_size() {
    let out_path = scratch("marble.png", b"");
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let out = patina(&[
        "render",
        &marble,
        "--size",
        "48x32",
        "--set",
        "scale=8",
        "--set",
        "base=#ffffff",
        "-o",
        &out_path.display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&out_path).expect("a PNG").to_rgba8();
    assert_eq!(img.dimensions(), (48, 32));
    // Colour output is sRGB-encoded: the white base stays 255.
    assert!(img.pixels().any(|p| p.0[0] == 255 && p.0[1] == 255 && p.0[2] == 255));
}

#[test]
fn render_volumes_as_a_grid_of_slices() {
    let out_path = scratch("smoke.png", b"");
    let out = patina(&["render", &case("ok/volume.ptn"), "--size", "16x16x4", "-o", &out_path.display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&out_path).expect("a PNG");
    assert_eq!((img.width(), img.height()), (32, 32), "4 slices in a 2x2 grid");
}

#[test]
fn render_rejects_bad_requests_with_clear_errors() {
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let o = scratch("bad.png", b"").display().to_string();
    let cases: &[(&[&str], &str)] = &[
        (&["--set", "nope=1"], "has no parameter `nope`"),
        (&["--set", "scale=abc"], "`abc` is not a float"),
        (&["--set", "scale=1000"], "outside the parameter's range 0.1..64"),
        (&["--set", "base=1,2"], "expected 3 comma-separated components"),
        (&["--size", "99999"], "between 1 and 16384"),
        (&["--size", "12x"], "is not a size"),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["render", marble.as_str(), "-o", o.as_str()];
        args.extend_from_slice(extra);
        let out = patina(&args);
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(needle),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn eval_prints_values_at_points_and_of_expressions() {
    let out = patina(&["eval", &case("ok/control_flow.ptn"), "--at", "0.25,0.25", "--at", "0.75,0.75"]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(String::from_utf8_lossy(&out.stdout), "at(0.25, 0.25, 0) = 1.5625\nat(0.75, 0.75, 0) = 9.25\n");
    let out = patina(&["eval", "-e", "fract(3.75)"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout), "0.75\n");
    let out = patina(&["eval", "-e", "vec2(1.0, 2.0).yx", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["type"], "vec2");
    assert_eq!(v["value"], "vec2(2.0, 1.0)");
    let out = patina(&["eval", "-e", "sin(true)"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("E0201"));
}

#[test]
fn render_writes_volumes_as_3d_ktx2_textures_and_raw_texels() {
    let (ktx, raw) = (scratch("volume.ktx2", b""), scratch("volume.raw", b""));
    for path in [&ktx, &raw] {
        let out = patina(&["render", &case("ok/volume.ptn"), "--size", "16x8x4", "-o", &path.display().to_string()]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let raw = std::fs::read(&raw).expect("raw texels");
    assert_eq!(raw.len(), 16 * 8 * 4 * 16, "RGBA f32 per texel");
    // Read back with the `ktx2` crate, which validates the container and its data format descriptor.
    let bytes = std::fs::read(&ktx).expect("a KTX2 file");
    let reader = ktx2::Reader::new(&bytes[..]).expect("a valid KTX2 file");
    let h = reader.header();
    assert_eq!(h.format, Some(ktx2::Format::R32G32B32A32_SFLOAT));
    assert_eq!((h.pixel_width, h.pixel_height, h.pixel_depth, h.level_count, h.face_count), (16, 8, 4, 1, 1));
    assert_eq!(reader.transfer_function(), Some(ktx2::TransferFunction::Linear));
    assert_eq!(reader.writer().map(|w| w.starts_with("patina")), Some(true));
    let levels: Vec<_> = reader.levels().collect();
    assert_eq!(levels.len(), 1);
    assert_eq!(levels[0].data, &raw[..], "the texture holds the same texels as the raw file");
    // Texel (x, y, z) = (3, 5, 2) of the slice-by-slice layout agrees with evaluating there.
    let at = ((2 * 8 + 5) * 16 + 3) * 16;
    let r = f32::from_le_bytes(raw[at..at + 4].try_into().unwrap());
    let out = patina(&["eval", &case("ok/volume.ptn"), "--at", "0.21875,0.6875,0.625", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let want = v["value"][0].as_f64().expect("a number") as f32;
    assert!((r - want).abs() < 1e-6, "texel {r} vs eval {want}: {v}");
}

#[test]
fn render_writes_linear_float_exr() {
    let out_path = scratch("ramp.exr", b"");
    let src = scratch("ramp.ptn", b"texture ramp() -> float { uv.x * 4.0 }");
    let out = patina(&["render", &src.display().to_string(), "--size", "8x2", "-o", &out_path.display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&out_path).expect("an EXR").to_rgba32f();
    assert_eq!(img.dimensions(), (8, 2));
    // Unclamped and linear: the last pixel centre is at u = 7.5 / 8.
    assert!((img.get_pixel(7, 0).0[0] - 7.5 / 8.0 * 4.0).abs() < 1e-6);
}

/// Whether GPU commands can run here; `PATINA_REQUIRE_GPU=1` makes a missing adapter a failure.
fn have_gpu() -> bool {
    let out = patina(&["adapters"]);
    let ok = out.status.success();
    if !ok {
        assert_ne!(std::env::var("PATINA_REQUIRE_GPU").as_deref(), Ok("1"), "PATINA_REQUIRE_GPU=1 but no adapter");
        eprintln!("skipping GPU command tests: no adapter");
    }
    ok
}

#[test]
fn diff_reports_agreement_and_fails_beyond_the_tolerance() {
    if !have_gpu() {
        return;
    }
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let heat = std::env::temp_dir().join(format!("patina-heat-{}.png", std::process::id()));
    let out = patina(&["diff", &marble, "--size", "48", "--json", "--heatmap", &heat.display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["pass"], true);
    assert_eq!(v["pixels"]["stable"].as_u64().unwrap() + v["pixels"]["unstable"].as_u64().unwrap(), 48 * 48);
    assert!(v["bound_p99"].as_f64().unwrap() > 0.0);
    assert_eq!(image::open(&heat).expect("a heatmap PNG").width(), 48);
    // The interpreter's own image passes against itself; one moved far beyond its bound fails.
    let raw = std::env::temp_dir().join(format!("patina-against-{}.raw", std::process::id()));
    let out = patina(&["render", &marble, "--size", "16", "--backend", "cpu", "-o", &raw.display().to_string()]);
    assert!(out.status.success());
    let out = patina(&["diff", &marble, "--size", "16", "--against", &raw.display().to_string()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stdout));
    let mut bytes = std::fs::read(&raw).unwrap();
    let moved = f32::from_le_bytes(bytes[0..4].try_into().unwrap()) + 1e-3;
    bytes[0..4].copy_from_slice(&moved.to_le_bytes());
    std::fs::write(&raw, &bytes).unwrap();
    let out = patina(&["diff", &marble, "--size", "16", "--against", &raw.display().to_string()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("FAIL: 1 stable pixels") && text.contains("worst stable:   (0, 0) channel 0"), "{text}");
    // An image of another size is refused.
    let out = patina(&["diff", &marble, "--size", "8", "--against", &raw.display().to_string()]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    // A declared tolerance tighter than the drivers' sin overrides the bounds: the diff must fail and say so.
    let tight = scratch(
        "tight.ptn",
        b"// tolerance: 1e-30 tighter than any driver's sin\ntexture t() -> float { sin(uv.x * 1000.0 + 0.1) }\n",
    );
    let out = patina(&["diff", &tight.display().to_string(), "--size", "32"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("FAIL") && text.contains("declared"), "{text}");
    // A tolerance without a reason is refused.
    let bare = scratch("bare.ptn", b"// tolerance: 1e-3\ntexture t() -> float { uv.x }\n");
    let out = patina(&["diff", &bare.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs a reason"));
}

#[test]
fn render_on_the_gpu_writes_the_same_image_as_the_cpu() {
    if !have_gpu() {
        return;
    }
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let dir = std::env::temp_dir();
    let (c, g) = (dir.join("patina-cpu.png"), dir.join("patina-gpu.png"));
    let out = patina(&["render", &marble, "--size", "40", "--backend", "cpu", "-o", &c.display().to_string()]);
    assert!(out.status.success());
    let out =
        patina(&["render", &marble, "--size", "40", "--backend", "auto", "--verbose", "-o", &g.display().to_string()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("using GPU adapter") && err.contains("on the GPU"), "{err}");
    let (a, b) = (image::open(&c).unwrap().to_rgba8(), image::open(&g).unwrap().to_rgba8());
    let off = a.pixels().zip(b.pixels()).filter(|(p, q)| p.0.iter().zip(q.0).any(|(x, y)| x.abs_diff(y) > 1)).count();
    assert_eq!(off, 0, "8-bit pixels differing by more than one step");
}

/// `patina render` of the marble example at 16x16 with `--backend backend`,
/// wgpu limited to `WGPU_BACKEND=wgpu_backend`, into the scratch file `out`.
fn render_marble_on(wgpu_backend: &str, backend: &str, out: &str) -> std::process::Output {
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let o = scratch(out, b"").display().to_string();
    Command::new(env!("CARGO_BIN_EXE_patina"))
        .args(["render", &marble, "--size", "16", "--backend", backend, "-o", &o])
        .env("WGPU_BACKEND", wgpu_backend)
        .output()
        .unwrap()
}

#[test]
fn without_an_adapter_gpu_is_an_error_and_auto_falls_back() {
    // Metal exists only on Apple systems, so on others this hides every adapter.
    if cfg!(target_os = "macos") {
        return;
    }
    let run = |backend: &str| render_marble_on("metal", backend, "fallback.png");
    let out = run("gpu");
    // A missing GPU is the machine's fault, not the program's or the command line's.
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("error[E1201]: no GPU adapter found"));
    let out = run("auto");
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("note: rendering on the CPU"));
}

/// An adapter that cannot render to `Rgba32Float` (OpenGL through Mesa's llvmpipe
/// here, where EGL is installed) is passed over as if it were not there.
#[test]
fn an_adapter_that_cannot_render_float_targets_is_passed_over() {
    if cfg!(target_os = "macos") {
        return;
    }
    let run = |backend: &str| render_marble_on("gl", backend, "gl_fallback.png");
    let out = run("gpu");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    if out.status.success() {
        // A GL adapter that renders float targets (a real GPU's driver) is a fine choice.
        return;
    }
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("error[E1201]: no usable GPU adapter") || stderr.contains("error[E1201]: no GPU adapter found"),
        "{stderr}"
    );
    let out = run("auto");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("note: rendering on the CPU"));
}

/// `docs/STDLIB.md` is what `patina doc` prints; `PATINA_BLESS=1` rewrites it.
#[test]
fn the_stdlib_reference_is_current_and_complete() {
    let out = patina(&["doc"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let path = repo().join("docs/STDLIB.md");
    if std::env::var_os("PATINA_BLESS").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    assert!(
        std::fs::read_to_string(&path).unwrap_or_default() == text,
        "docs/STDLIB.md is out of date; run `patina doc -o docs/STDLIB.md`"
    );
    let missing = patina_compiler::doc::undocumented(patina_stdlib::MODULES);
    assert!(missing.is_empty(), "public items without doc comments: {missing:?}");
    for name in ["simplex", "worley", "fbm_filtered", "aastep", "checker_filtered", "bricks", "hsv_to_rgb", "ramp"] {
        assert!(text.contains(&format!("pub fn {name}(")), "{name} is not in the reference");
    }
}

#[test]
fn materials_render_in_scenes_and_bake_channels_from_the_command_line() {
    let dir = std::env::temp_dir().join(format!("patina-cli-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("m.ptn");
    std::fs::write(
        &src,
        "use surface::*;\nmaterial m() -> Surface { surface(color(0.8, 0.4, 0.2), roughness = uv.x) }\n",
    )
    .unwrap();
    let src = src.to_string_lossy().into_owned();
    let out = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let lit = out("lit.png");
    let o = patina(&[
        "render",
        &src,
        "--scene",
        "torus",
        "--size",
        "32",
        "--camera",
        "eye=0,2,2:fov=45",
        "--light",
        "spot:pos=0,2,1:dir=0,-2,-1:cone=20,35:intensity=6",
        "--light",
        "point:pos=1,1,1",
        "-o",
        &lit,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&lit).unwrap().width(), 32);
    let rough = out("rough.exr");
    let o = patina(&["render", &src, "--channel", "roughness", "--size", "8", "-o", &rough]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&rough).unwrap().to_rgba32f();
    assert!((img.get_pixel(3, 0)[0] - 3.5 / 8.0).abs() < 1e-6);
    // Mistakes are errors with exit code 2 that say what is accepted.
    for (args, says) in [
        (vec!["--scene", "teapot"], "sphere, plane, cube, torus, quad"),
        (vec!["--scene", "sphere", "--light", "laser:pos=0,0,0"], "directional, point, spot"),
        (vec!["--scene", "sphere", "--light", "spot:cone=40,30"], "inner < outer"),
        (vec!["--scene", "sphere", "--light", "point:filter=nothing"], "no entry point `nothing`"),
        (vec!["--scene", "sphere", "--camera", "eye=0,0,0:target=0,0,0"], "two different"),
        (vec!["--channel", "gloss"], "base_color, alpha"),
        (vec!["--scene", "sphere", "--channel", "alpha"], "not both"),
    ] {
        let mut a = vec!["render", src.as_str(), "--size", "8", "-o"];
        let o_path = out("bad.png");
        a.push(&o_path);
        a.extend(args.iter().copied());
        let o = patina(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    // A material example that declares a scene still bakes a channel flat, and scene details need a scene.
    let bricks = repo().join("examples/metal_bricks.ptn").to_string_lossy().into_owned();
    let o = patina(&["render", &bricks, "--channel", "roughness", "--size", "8", "-o", &out("r.png")]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let o = patina(&["render", &src, "--light", "point:pos=0,1,1", "--size", "8", "-o", &out("l.png")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("need a --scene"));
    // A scene needs a material.
    let o = patina(&["render", &case("ok/stripes.ptn"), "--scene", "sphere", "-o", &out("x.png")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a material"));
}

#[test]
fn bake_writes_textures_reports_their_quality_and_refuses_bad_options() {
    let dir = std::env::temp_dir().join(format!("patina-cli-bake-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let marble = repo().join("examples/marble.ptn").to_string_lossy().into_owned();
    // The default for colour in a DDS is BC7 with sRGB; the report has a line per level.
    let dds = out("m.dds");
    let o = patina(&["bake", &marble, "--size", "64", "--mips", "--report", "-o", &dds]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(report.contains("(bc7-srgb)") && report.lines().count() == 8, "{report}");
    let f = ddsfile::Dds::read(&mut &std::fs::read(&dds).unwrap()[..]).unwrap();
    assert_eq!((f.get_width(), f.get_num_mipmap_levels()), (64, 7));
    // A one-channel volume becomes a BC4 3D KTX2; it binds back.
    let smoke = repo().join("examples/smoke.ptn").to_string_lossy().into_owned();
    let ktx = out("s.ktx2");
    let o = patina(&["bake", &smoke, "--size", "16x16x8", "--mips", "-o", &ktx]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&ktx).unwrap();
    let r = ktx2::Reader::new(&bytes[..]).unwrap();
    assert_eq!((r.header().format, r.header().pixel_depth), (Some(ktx2::Format::BC4_UNORM_BLOCK), 8));
    // A PNG of a compressed bake shows what the blocks decode to.
    let png = out("m_bc1.png");
    let o = patina(&["bake", &marble, "--size", "32", "--format", "bc1-srgb", "-o", &png]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&png).unwrap().width(), 32);
    for (args, says) in [
        (vec!["--format", "bc9"], "bc1, bc1-srgb"),
        (vec!["--format", "bc7", "--ycocg"], "bc3"),
        (vec!["--format", "rgba16f", "-o", "x.png"], "8-bit"),
        (vec!["-o", "x.tga"], ".dds, .ktx2, .png or .exr"),
        (vec!["--channel", "roughness"], "not a material"),
        (vec!["--size", "16384"], "at most 67108864"),
    ] {
        let mut a = vec!["bake", marble.as_str()];
        if !args.contains(&"--size") {
            a.extend(["--size", "8"]);
        }
        let default_out = out("bad.dds");
        if !args.contains(&"-o") {
            a.extend(["-o", default_out.as_str()]);
        }
        let joined: Vec<String> =
            args.iter().map(|s| if s.starts_with("x.") { out(s) } else { s.to_string() }).collect();
        a.extend(joined.iter().map(String::as_str));
        let o = patina(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn the_gallery_readme_is_current() {
    let dir = repo().join("examples");
    let out = Command::new(env!("CARGO_BIN_EXE_patina"))
        .args(["gallery", "--markdown", "examples"])
        .current_dir(repo())
        .output()
        .unwrap();
    // The page names the directory it was made from.
    let elsewhere = patina(&["gallery", "--markdown", &dir.display().to_string()]);
    assert!(String::from_utf8_lossy(&elsewhere.stdout).contains(&format!("`patina gallery {}`", dir.display())));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let current = std::fs::read_to_string(dir.join("README.md")).unwrap_or_default();
    assert!(
        current == String::from_utf8_lossy(&out.stdout),
        "examples/README.md is out of date: run `patina gallery examples`"
    );
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "ptn"))
        .collect();
    files.sort();
    assert!(files.len() >= 12, "the gallery has {} examples", files.len());
    for f in &files {
        let src = std::fs::read_to_string(f).unwrap();
        assert!(src.starts_with("///"), "{} needs a header comment saying what it shows", f.display());
    }
}

/// The subcommands `patina --help` lists.
fn subcommands() -> Vec<String> {
    let help = String::from_utf8(patina(&["--help"]).stdout).unwrap();
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect()
}

/// The long flags (`--name`) a help text lists.
fn flags(help: &str) -> Vec<String> {
    help.lines()
        .filter(|l| l.trim_start().starts_with('-'))
        .flat_map(|l| l.split(|c: char| c.is_whitespace() || c == ',' || c == '=' || c == '<' || c == '['))
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(str::to_string)
        .collect()
}

#[test]
fn every_subcommand_and_flag_is_documented_in_cli_md() {
    let doc = std::fs::read_to_string(repo().join("docs/CLI.md")).unwrap();
    let commands = subcommands();
    assert!(commands.len() >= 9, "{commands:?}");
    let mut missing = Vec::new();
    for c in &commands {
        if !doc.contains(&format!("## patina {c}")) {
            missing.push(format!("the heading `## patina {c}`"));
        }
        let help = String::from_utf8(patina(&[c, "--help"]).stdout).unwrap();
        for f in flags(&help) {
            if !doc.contains(&format!("`{f}")) {
                missing.push(format!("`{f}` of `patina {c}`"));
            }
        }
    }
    assert!(missing.is_empty(), "docs/CLI.md does not document: {}", missing.join(", "));
}

/// Every message `patina` prints as an error carries a stable code, and the
/// exit status says what kind of failure it was: 1 the program (or its
/// comparison), 2 the command line or an input, 3 the GPU.
#[test]
fn every_error_has_a_code_and_its_kind_of_exit_status() {
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let bad = scratch("bad.ptn", b"texture t() -> float { 1 + }\n").display().to_string();
    let fns = scratch("fns.ptn", b"fn f() -> float { 1.0 }\n").display().to_string();
    let png = scratch("code.png", b"").display().to_string();
    let cases: &[(&[&str], i32)] = &[
        (&["check", &bad], 1),
        (&["render", &marble, "--nope"], 2),
        (&["render", &marble, "--size", "0", "-o", &png], 2),
        (&["render", &marble, "--set", "warp=99", "-o", &png], 2),
        (&["render", &marble, "--set", "nope=1", "-o", &png], 2),
        (&["render", &marble, "--bind", "nope=x.png", "-o", &png], 2),
        (&["render", &marble, "-o", "out.unknown"], 2),
        (&["render", &marble, "--entry", "nope", "-o", &png], 2),
        (&["compile", &fns, "--emit", "wgsl"], 2),
        (&["compile", &marble, "--emit", "spirv"], 2),
        (&["eval", &marble, "--at", "x"], 2),
        (&["bake", &marble, "--format", "nope", "-o", &scratch("b.dds", b"").display().to_string()], 2),
        (&["check", "/no/such/file.ptn"], 2),
    ];
    for (args, status) in cases {
        let out = patina(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(*status), "{args:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
        assert!(!lines.is_empty(), "{args:?} printed no error: {err}");
        for l in lines {
            let code = l.strip_prefix("error[").and_then(|r| r.split_once(']')).map(|(c, _)| c);
            let known = code.is_some_and(|c| {
                patina_runtime::error_code(c).is_some() || patina_compiler::Code::ALL.iter().any(|k| k.as_str() == c)
            });
            assert!(known, "{args:?}: an error without a known code: {l}");
        }
    }
}

/// Papercuts a first-time user hit, each fixed.
#[test]
fn papercuts_of_a_first_time_user_stay_fixed() {
    // An expression may start with a minus.
    let out = patina(&["eval", "-e", "-7 % 3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "-1");
    // Qualified names work in `-e`, and positions point into the expression.
    let out = patina(&["eval", "-e", "noise::perlin(vec2(0.5)) * 0.0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = patina(&["eval", "-e", "1.0 + true"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("<expr>:1:1") && err.contains("1 │ 1.0 + true"), "{err}");
    // `--time` takes finite numbers only, as `--set` does.
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let png = scratch("nan.png", b"").display().to_string();
    let out = patina(&["render", &marble, "--size", "8", "--time", "nan", "-o", &png]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a finite number"));
    // `compile` emits a material's lit scene entry and its channel bakes, as `render` draws them.
    let bricks = repo().join("examples/metal_bricks.ptn").display().to_string();
    let out = patina(&["compile", &bricks, "--emit", "wgsl", "--scene", "sphere"]);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("fn fs_metal_bricks_scene("),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = patina(&["compile", &bricks, "--emit", "reflect", "--channel", "roughness"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("\"fragment_entry\": \"fs_metal_bricks_roughness\""));
    let out = patina(&["compile", &marble, "--emit", "wgsl", "--scene", "sphere"]);
    assert_eq!(out.status.code(), Some(2), "a texture is not a material");
    // A bundle holds one entry point's WGSL, reflection and prepared texture levels.
    let relief = repo().join("examples/relief.ptn").display().to_string();
    let dir = std::env::temp_dir().join(format!("patina-bundle-{}", std::process::id()));
    let out = patina(&["compile", &relief, "--emit", "bundle", "-o", &dir.display().to_string()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bundle: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("bundle.json")).unwrap()).unwrap();
    let level0 = &bundle["textures"][0]["levels"][0];
    let texels = std::fs::read(dir.join(level0["file"].as_str().unwrap())).unwrap();
    assert_eq!(texels.len() as u64, level0["width"].as_u64().unwrap() * level0["height"].as_u64().unwrap() * 16);
    assert!(std::fs::read_to_string(dir.join("program.wgsl")).unwrap().contains("fn fs_relief("));
    assert_eq!(patina(&["compile", &relief, "--emit", "bundle"]).status.code(), Some(2), "a bundle needs -o DIR");
    // One-component results are greyscale PNGs, 8 and 16 bit; colour stays RGBA.
    let smoke = repo().join("examples/smoke.ptn").display().to_string();
    for (format, want) in [("png", image::ColorType::L8), ("png16", image::ColorType::L16)] {
        let out = patina(&["render", &smoke, "--size", "8x8x4", "--format", format, "-o", &png]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(image::open(&png).unwrap().color(), want, "{format}");
    }
    assert!(patina(&["render", &marble, "--size", "8", "-o", &png]).status.success());
    assert_eq!(image::open(&png).unwrap().color(), image::ColorType::Rgba8);
    // A volume's levels are reported with three sides, down to 1x1x1.
    let ktx = scratch("smoke.ktx2", b"").display().to_string();
    let out = patina(&["bake", &smoke, "--size", "8", "--mips", "--format", "rgba8", "--report", "-o", &ktx]);
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(report.lines().last().is_some_and(|l| l.contains("1x1x1")), "{report}");
}

#[test]
fn render_sanitize_names_indeterminate_operations() {
    let bad = scratch("sqrt.ptn", b"texture t() -> float {\n    let d = uv.x - 0.5;\n    sqrt(d)\n}\n");
    let png = std::env::temp_dir().join(format!("patina-sanitize-{}.png", std::process::id()));
    let out =
        patina(&["render", &bad.display().to_string(), "--size", "8", "-o", &png.display().to_string(), "--sanitize"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("sqrt.ptn:3:5") && err.contains("sqrt of a negative") && err.contains("32 pixels"), "{err}");
    assert!(err.contains("error[E1103]"), "{err}");
    assert!(png.exists(), "the image is written before the sanitizer's verdict");
    let marble = repo().join("examples/marble.ptn").display().to_string();
    let out = patina(&["render", &marble, "--size", "16", "-o", &png.display().to_string(), "--sanitize"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sanitize: clean"));
}

#[test]
fn a_missing_image_is_an_error_unless_a_missing_texture_colour_is_given() {
    let program = scratch(
        "missing.ptn",
        b"use tex::*;\n// bind: img=no/such/image.png\ntexture t(img: texture2d in srgb) -> vec4 { sample_level(img, uv, 0.0, filter = NEAREST) }\n",
    );
    let program = program.to_str().unwrap();
    let out_png = scratch("missing.png", b"");
    // The default: an error with its code, nothing written.
    let out = patina(&["render", program, "--size", "4", "-o", out_png.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("error[E1003]"));
    // With a colour: a warning, and every pixel is that colour (linear), on each backend.
    let mut backends = vec!["cpu"];
    if have_gpu() {
        backends.push("gpu");
    }
    for (backend, colour, expected) in
        [("cpu", "#ff8000", [1.0, 0.2158605, 0.0, 1.0]), ("cpu", "0.25,0.5,0.75,0.5", [0.25, 0.5, 0.75, 0.5])]
            .into_iter()
            .flat_map(|(_, c, e)| backends.iter().map(move |b| (*b, c, e)))
    {
        let raw = scratch(&format!("missing-{backend}.raw"), b"");
        let out = patina(&[
            "render",
            program,
            "--size",
            "4",
            "--backend",
            backend,
            "--missing-texture",
            colour,
            "--format",
            "raw",
            "-o",
            raw.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{backend} {colour}: {stderr}");
        assert!(stderr.contains("warning: ") && stderr.contains("image.png does not exist"), "{stderr}");
        let bytes = std::fs::read(&raw).unwrap();
        let texels: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        for px in texels.chunks_exact(4) {
            for (got, want) in px.iter().zip(expected) {
                assert!((got - want).abs() < 1e-5, "{backend} {colour}: {px:?} is not {expected:?}");
            }
        }
    }
    // A colour that is not one is a usage error.
    let out = patina(&["render", program, "--size", "4", "--missing-texture", "pink", "-o", out_png.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--missing-texture takes"));
}
