//! The second GPU stack: every valid case and example (each material in its
//! declared scene and on every scene shape) rendered in headless Chromium's WebGPU, Tint compiling
//! the generated WGSL for SwiftShader, through the browser host module
//! `web/patina.js`, and judged against the interpreter's bounded render by
//! the rule of the lavapipe suite (`tests/gpu.rs`, docs/ACCURACY.md): every
//! stable pixel within its bound. The page writes the texels it read back; the
//! judgement is `BoundedImage::judge`, as `patina diff --against` does. Each
//! entry point's line is snapshotted (`snapshots/browser_agreement.snap`),
//! beside the lavapipe stack's `gpu_agreement.snap`.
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

use patina_runtime::{BoundedImage, Image, Profile, Program, SceneOptions, Tolerance};
use patina_tests::{cases_dir, check_file, ptn_files};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

struct Job {
    label: String,
    /// A declared `// tolerance:` (an explicit override), else none.
    tolerance: Option<Tolerance>,
    bounded: BoundedImage,
    out: PathBuf,
    size: (u32, u32, u32),
    json: serde_json::Value,
}

/// The jobs of one file: its entry points and its materials in their scenes.
fn jobs(path: &Path, dir: &Path, jobs: &mut Vec<Job>) {
    let (_, c) = check_file(path);
    let folder = path.parent().and_then(Path::file_name).map(|d| d.to_string_lossy().into_owned()).unwrap_or_default();
    let name = format!("{folder}/{}", path.file_stem().unwrap().to_string_lossy());
    let mut program = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).unwrap();
    let tolerance = program.directives().tolerance.is_some().then(|| Tolerance::declared(program.directives()));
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
    for i in entries {
        let label = format!("{name}::{}", program.entry_points()[i]);
        let w = if program.is_volume(i) { 32 } else { 64 };
        job(&program, i, label, w, &tolerance, dir, jobs);
    }
    // Each material on every scene shape, each in a program of its own (a scene entry is named after its material).
    for i in (0..declared).filter(|&i| program.is_material(i)) {
        for shape in ["sphere", "plane", "cube", "torus", "quad"] {
            let (_, c) = check_file(path);
            let mut p = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).unwrap();
            p.bind_declared().unwrap();
            p.bind_test_patterns();
            let given = SceneOptions { scene: Some(shape.to_string()), ..SceneOptions::default() };
            let shown = p.prepare(i, &given, 48, 48).unwrap();
            let label = format!("{name}@{shape}::{}", p.entry_points()[shown]);
            job(&p, shown, label, 48, &tolerance, dir, jobs);
        }
    }
}

/// One job: entry point `i` of `program` at `w` x `w` (4 slices for a volume), rendered bounded on the CPU.
fn job(
    program: &Program,
    i: usize,
    label: String,
    w: u32,
    tolerance: &Option<Tolerance>,
    dir: &Path,
    jobs: &mut Vec<Job>,
) {
    let depth = if program.is_volume(i) { 4 } else { 1 };
    let request = patina_runtime::Request { depth, ..program.request_at(i, w, w) };
    let bounded = program.render_bounded(&request, Profile::Practical).unwrap();
    // The page renders from what `patina compile --emit bundle` writes, and nothing else.
    let bundle = dir.join(label.replace(['/', ':', '@'], "_"));
    program.write_bundle(&request, &bundle).unwrap();
    let cpu_path = bundle.join("cpu.raw");
    std::fs::write(&cpu_path, bounded.image.texel_bytes()).unwrap();
    let out = bundle.join("browser.raw");
    let json = serde_json::json!({
        "label": label, "width": w, "height": w, "depth": depth, "bundle": bundle, "cpu": cpu_path, "out": out,
    });
    jobs.push(Job { label, tolerance: tolerance.clone(), bounded, out, size: (w, w, depth), json });
}

#[test]
fn cases_and_examples_agree_in_chromium() {
    if !patina_tests::browser_available() {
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
        pipelines.push((r["pipeline_ms"].as_f64().unwrap_or(0.0), job.label.clone()));
        let (w, h, d) = job.size;
        let browser = match Image::read_for(&job.out, w, h, d) {
            Ok(i) => i,
            Err(e) => {
                failures.push(format!("{}: the page's texels: {e}", job.label));
                continue;
            }
        };
        let v = job.bounded.judge(&browser).unwrap();
        let pass = match &job.tolerance {
            Some(t) => patina_runtime::compare(&job.bounded.image, &browser).passes(t),
            None => v.passes(),
        };
        if !pass {
            failures
                .push(format!("{}: {} stable pixels beyond their bound; worst {:?}", job.label, v.failures, v.worst));
        }
        report.push_str(&format!("{}: {}\n", job.label, patina_tests::verdict_line(&v)));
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
