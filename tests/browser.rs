//! The second GPU stack: every valid case and example (and each material in
//! its declared scene) rendered in headless Chromium's WebGPU, Tint compiling
//! the generated WGSL for SwiftShader, through the browser host module
//! `web/patina.js`, and compared with the interpreter by the rule of the
//! lavapipe suite (`tests/gpu.rs`). The measured worst error of each entry
//! point is snapshotted (`snapshots/browser_agreement.snap`), beside the
//! lavapipe stack's `gpu_agreement.snap`.
//!
//! Each entry point is given to the page as the bundle `patina compile --emit
//! bundle` writes (`Program::write_bundle`: the WGSL, the reflection and the
//! textures' prepared levels) and nothing else, so the test shows that the
//! documented data suffice for a foreign host. Textures are the ones `// bind:`
//! lines name (else generated test patterns), uploaded level by level through
//! the module's `uploadTexture`.
//!
//! It needs Debian's `chromium` and `nodejs`, and `playwright-core` installed
//! in `web/` (`npm ci --prefix web`; `.ci/run` does all three). Without them
//! the test passes with a note, unless `PATINA_REQUIRE_GPU=1`, which makes a
//! missing browser a failure, as a missing adapter is for the lavapipe suite.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_runtime::{Backend, Program, Runtime, SceneOptions, Tolerance};
use patina_tests::{cases_dir, check_file, ptn_files};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Entry points whose difference on this stack exceeds the lavapipe suite's
/// tolerance, with the bound they are held to and why. The bounds are twice
/// what was measured on SwiftShader; the conformance-bounds work (per-pixel
/// bounds from WGSL's accuracy rules) is to replace them with derived ones.
const EXPLAINED: &[(&str, f32, &str)] = &[
    (
        "ok/textures::projected",
        9e-4,
        "texture coordinates from projections (atan2, acos, division), a few ULP apart on SwiftShader, read \
         across texel edges of the image, which magnify them (measured 4.5e-4)",
    ),
    (
        "examples/decal::decal_demo_scene",
        2.4e-3,
        "the decal's coordinates come from the lit scene's hit point (a ray-quad intersection and a projection), \
         ULPs apart on SwiftShader, and are read across texel edges of the sticker image (measured 1.2e-3)",
    ),
    (
        "examples/relief::relief_scene",
        2.7e-3,
        "parallax mapping steps through the height image along the view ray from the hit point; ULPs in the ray \
         move a step across a texel edge of the height map (measured 1.3e-3)",
    ),
    (
        "examples/volume_slice::oblique",
        1.2e-3,
        "the oblique plane's coordinates are rotated with sin and cos (SwiftShader's differ by up to 1e-4 at \
         these angles) and read trilinearly from a 16^3 volume whose texels change steeply (measured 5.6e-4)",
    ),
    (
        "ok/builtins::inputs",
        4.9e-4,
        "sin of an angle in [-pi, pi]: SwiftShader is off by up to 1.1e-4, inside WGSL's absolute bound of 2^-11",
    ),
    (
        "examples/gobo::wall_scene",
        7.5e-3,
        "the gobo is read at a point projected with divisions and a normalize, a few ULP apart on SwiftShader, and \
         its slats are hard-edged, so a pixel at an edge takes the other side (measured 3.7e-3)",
    ),
    (
        "examples/metal_bricks::metal_bricks_scene",
        6.5e-2,
        "the bump-mapped normal comes from screen-space derivatives of a procedural height and feeds GGX's pow; \
         SwiftShader's pow and its rounding of the height differ by ULPs that the derivative and a rough-metal \
         highlight magnify (measured 3.2e-2 at a value of 1.2, relative)",
    ),
];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Whether Chromium, node and playwright-core are there; `PATINA_REQUIRE_GPU=1` makes their absence a failure.
fn browser_available() -> bool {
    let chromium = std::env::var("PATINA_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let missing: Vec<&str> = [
        (!Path::new(&chromium).exists()).then_some("chromium (Debian package `chromium`)"),
        Command::new("node").arg("--version").output().is_err().then_some("node (Debian package `nodejs`)"),
        (!repo().join("web/node_modules/playwright-core").exists())
            .then_some("playwright-core (`npm ci --prefix web`)"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if missing.is_empty() {
        return true;
    }
    let msg = format!("the browser tests need {}", missing.join(", "));
    assert!(std::env::var("PATINA_REQUIRE_GPU").as_deref() != Ok("1"), "PATINA_REQUIRE_GPU=1 but {msg}");
    eprintln!("skipping: {msg}");
    false
}

/// Orders of magnitude read better in a snapshot than digits that vary by driver.
fn magnitude(e: f64) -> String {
    if e == 0.0 {
        "0 (identical)".into()
    } else {
        format!("< 1e{}", e.log10().floor() as i32 + 1)
    }
}

struct Job {
    label: String,
    tolerance: f32,
    json: serde_json::Value,
}

/// The jobs of one file: its entry points and its materials in their scenes.
fn jobs(path: &Path, dir: &Path, jobs: &mut Vec<Job>) {
    let (_, c) = check_file(path);
    let folder = path.parent().and_then(Path::file_name).map(|d| d.to_string_lossy().into_owned()).unwrap_or_default();
    let name = format!("{folder}/{}", path.file_stem().unwrap().to_string_lossy());
    let mut program = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).unwrap();
    let tolerance = Tolerance::declared(program.directives()).max_abs;
    // Images a `// bind:` line names, else generated test patterns, as on lavapipe.
    program.bind_declared().unwrap();
    program.bind_test_patterns();
    let declared = program.entry_points().len();
    let mut entries: Vec<usize> = (0..declared).collect();
    for i in 0..declared {
        let shown = program.prepare(i, &SceneOptions::default(), 64, 64).unwrap();
        if shown != i {
            entries.push(shown);
        }
    }
    let cpu = Runtime::cpu();
    for i in entries {
        let entry = program.entry_points()[i].to_string();
        let label = format!("{name}::{entry}");
        let volume = program.is_volume(i);
        let (w, depth) = if volume { (32, 4) } else { (64, 1) };
        let request = patina_runtime::Request { depth, ..program.request_at(i, w, w) };
        let image = program.render(&cpu, Backend::Cpu, &request).unwrap();
        // The page renders from what `patina compile --emit bundle` writes, and nothing else.
        let bundle = dir.join(label.replace(['/', ':'], "_"));
        program.write_bundle(&request, &bundle).unwrap();
        let cpu_path = bundle.join("cpu.raw");
        std::fs::write(&cpu_path, image.texel_bytes()).unwrap();
        let json = serde_json::json!({
            "label": label, "width": w, "height": w, "depth": depth, "bundle": bundle, "cpu": cpu_path,
        });
        jobs.push(Job { label, tolerance, json });
    }
}

#[test]
fn cases_and_examples_agree_in_chromium() {
    if !browser_available() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("patina-browser-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut files = ptn_files(&cases_dir().join("ok"));
    files.extend(ptn_files(&repo().join("examples")));
    let mut all = Vec::new();
    for f in &files {
        jobs(f, &dir, &mut all);
    }
    let manifest = dir.join("manifest.json");
    let list: Vec<&serde_json::Value> = all.iter().map(|j| &j.json).collect();
    std::fs::write(&manifest, serde_json::json!({ "jobs": list }).to_string()).unwrap();
    let started = std::time::Instant::now();
    let out = Command::new("node").arg(repo().join("web/test/chromium.mjs")).arg(&manifest).output().unwrap();
    let seconds = started.elapsed().as_secs_f64();
    assert!(out.status.success(), "the Chromium runner failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let results: Vec<serde_json::Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(results.len(), all.len(), "one result per job");
    let (mut report, mut failures, mut pipelines) = (String::new(), Vec::new(), Vec::new());
    for (job, r) in all.iter().zip(&results) {
        if let Some(e) = r["error"].as_str() {
            failures.push(format!("{}: {e}", job.label));
            continue;
        }
        let worst = r["worst"].as_f64().unwrap_or(f64::INFINITY);
        pipelines.push((r["pipeline_ms"].as_f64().unwrap_or(0.0), job.label.clone()));
        let explained = EXPLAINED.iter().find(|(l, ..)| *l == job.label);
        let bound = explained.map_or(f64::from(job.tolerance), |(_, b, _)| f64::from(*b));
        if worst > bound || r["nan"].as_u64() != Some(0) {
            failures.push(format!(
                "{}: differs by {worst:e} (bound {bound:e}), NaN mismatches {}; {}",
                job.label, r["nan"], r["worst_at"]
            ));
        }
        let why = explained.map_or(String::new(), |(_, _, w)| format!(" (explained: {w})"));
        report.push_str(&format!("{}: max abs error {}{why}\n", job.label, magnitude(worst)));
    }
    pipelines.sort_by(|a, b| a.0.total_cmp(&b.0));
    if let (Some(median), Some(slowest)) = (pipelines.get(pipelines.len() / 2), pipelines.last()) {
        eprintln!(
            "Chromium: {} entry points in {seconds:.1} s; pipeline creation median {:.1} ms, slowest {:.1} ms ({})",
            pipelines.len(),
            median.0,
            slowest.0,
            slowest.1
        );
    }
    assert!(failures.is_empty(), "{} disagreement(s) in Chromium:\n{}", failures.len(), failures.join("\n"));
    insta::with_settings!({ snapshot_path => "snapshots", prepend_module_to_snapshot => false, omit_expression => true }, {
        insta::assert_snapshot!("browser_agreement", report);
    });
}
