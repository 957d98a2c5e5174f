//! The check's power: mutants of the examples' generated WGSL, rendered in
//! Chromium's WebGPU through `web/patina.js` and judged against the unmutated
//! program's bounded interpreter render (docs/ACCURACY.md). A mutant is killed
//! when a stable pixel is beyond its bound. The report gives the kill rate and
//! every survivor with why it survived: no pixel changed (an equivalent
//! mutant), changes within the bounds, or changes only where pixels are unstable.
//!
//! Mutations, each at sites spread over the module: a float literal scaled by
//! 1 + 1e-3, `+` for `-` and `-` for `+`, `min` for `max` and back, a swizzle
//! component changed, an index clamp's upper end off by one, and a term
//! dropped from a sum. Mutants the WGSL compiler refuses (a swizzle past a
//! vector's end) are counted apart. Needs what `tests/browser.rs` needs.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_runtime::{BoundedImage, Image, PixelState, Profile, Program};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The examples mutated, by file and entry point: textures and volumes of procedural and image content.
const PROGRAMS: &[(&str, &str)] = &[
    ("marble", "marble"),
    ("clouds", "sky"),
    ("tileable", "tile"),
    ("landscape", "terrain"),
    ("voronoi", "cells"),
    ("warped", "ink"),
    ("bricks", "wall"),
    ("crackle", "mud"),
    ("magnification", "magnify"),
    ("wood", "plank"),
    ("granite", "granite_slab"),
];

/// Up to `n` sites of `pattern` in `text`, spread evenly: their byte offsets.
fn sites(text: &str, pattern: &str, n: usize) -> Vec<usize> {
    let all: Vec<usize> = text.match_indices(pattern).map(|(i, _)| i).filter(|i| !excluded_site(text, *i)).collect();
    if all.len() <= n {
        return all;
    }
    (0..n).map(|k| all[k * all.len() / n]).collect()
}

/// Whether offset `i` is on a line declaring a module-scope table (mutating those is not interesting),
/// or in a loop's `continuing` block (a counter stepped backwards would loop 2^31 times).
fn excluded_site(text: &str, i: usize) -> bool {
    let start = text[..i].rfind('\n').map_or(0, |s| s + 1);
    if text[start..].starts_with("var<private>") || text[start..].starts_with("const ") {
        return true;
    }
    text[..i].rfind("continuing {").is_some_and(|c| {
        let between = &text[c + "continuing {".len()..i];
        between.matches('{').count() >= between.matches('}').count()
    })
}

/// The mutants of one WGSL module: a description and the text.
fn mutants(wgsl: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let replace = |at: usize, len: usize, with: &str| format!("{}{with}{}", &wgsl[..at], &wgsl[at + len..]);
    // Float literals: `1.5f`, `2f`.
    let mut literals = Vec::new();
    let bytes = wgsl.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit()
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_' || bytes[i - 1] == b'.'))
        {
            let mut j = i;
            while j < bytes.len()
                && (bytes[j].is_ascii_digit()
                    || bytes[j] == b'.'
                    || bytes[j] == b'e'
                    || bytes[j] == b'-' && bytes[j - 1] == b'e')
            {
                j += 1;
            }
            if j < bytes.len() && bytes[j] == b'f' && !excluded_site(wgsl, i) {
                if let Ok(v) = wgsl[i..j].parse::<f32>() {
                    if v != 0.0 {
                        literals.push((i, j + 1, v));
                    }
                }
            }
            i = j.max(i + 1);
        } else {
            i += 1;
        }
    }
    let step = (literals.len() / 6).max(1);
    for &(a, b, v) in literals.iter().step_by(step).take(6) {
        let scaled = v * 1.001;
        out.push((format!("literal {} scaled by 1.001", &wgsl[a..b]), replace(a, b - a, &format!("{scaled:?}f"))));
    }
    for (from, to, what) in [
        (" + ", " - ", "`+` for `-`"),
        (" - ", " + ", "`-` for `+`"),
        ("min(", "max(", "min for max"),
        ("max(", "min(", "max for min"),
    ] {
        for at in sites(wgsl, from, 4) {
            out.push((format!("{what} at byte {at}"), replace(at, from.len(), to)));
        }
    }
    for (from, to) in [(".x", ".y"), (".y", ".x"), (".z", ".x")] {
        for at in sites(wgsl, from, 2) {
            let after = wgsl.as_bytes().get(at + 2).copied().unwrap_or(b' ');
            if !after.is_ascii_alphanumeric() && after != b'_' {
                out.push((format!("swizzle {from} for {to} at byte {at}"), replace(at, 2, to)));
            }
        }
    }
    // Index clamps: `clamp(i, 0i, 511i)` becomes `clamp(i, 0i, 510i)`.
    for at in sites(wgsl, ", 0i, ", 3) {
        let rest = &wgsl[at + 6..];
        if let Some(end) = rest.find("i)") {
            if let Ok(hi) = rest[..end].parse::<i32>() {
                let at = at + 6;
                out.push((
                    format!("index clamp {hi} off by one at byte {at}"),
                    replace(at, end, &(hi - 1).to_string()),
                ));
            }
        }
    }
    // A term dropped: `(a + b)` becomes `(a)` where `b` is a single token.
    for at in sites(wgsl, " + ", 8).into_iter().take(3) {
        let rest = &wgsl[at + 3..];
        let end = rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.')).unwrap_or(0);
        if end > 0 && rest[end..].starts_with(')') {
            out.push((format!("term {} dropped at byte {at}", &rest[..end]), replace(at, 3 + end, "")));
        }
    }
    out
}

struct Job {
    label: String,
    what: String,
    program: usize,
    out: PathBuf,
}

#[test]
fn mutants_of_the_examples_are_killed_by_the_bounds() {
    if !patina_tests::browser_available() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("patina-mutation-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (mut bounded, mut jobs, mut manifest) = (Vec::<BoundedImage>::new(), Vec::new(), Vec::new());
    for (k, (file, entry)) in PROGRAMS.iter().enumerate() {
        let path = repo().join(format!("examples/{file}.ptn"));
        let c = patina_runtime::check_file(&path).unwrap();
        let mut program = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).unwrap();
        program.bind_declared().unwrap();
        program.bind_test_patterns();
        let r = program.request(entry, 64, 64).unwrap();
        let b = program.render_bounded(&r, Profile::Practical).unwrap();
        let base = dir.join(format!("{file}-base"));
        program.write_bundle(&r, &base).unwrap();
        let cpu = base.join("cpu.raw");
        std::fs::write(&cpu, b.image.texel_bytes()).unwrap();
        bounded.push(b);
        let wgsl = std::fs::read_to_string(base.join("program.wgsl")).unwrap();
        let mut all = vec![("unmutated".to_string(), wgsl.clone())];
        all.extend(mutants(&wgsl));
        for (m, (what, text)) in all.into_iter().enumerate() {
            let bundle = dir.join(format!("{file}-{m}"));
            std::fs::create_dir_all(&bundle).unwrap();
            for f in std::fs::read_dir(&base).unwrap() {
                let f = f.unwrap().path();
                std::fs::copy(&f, bundle.join(f.file_name().unwrap())).unwrap();
            }
            std::fs::write(bundle.join("program.wgsl"), text).unwrap();
            let out = bundle.join("browser.raw");
            let label = format!("{file}::{entry} #{m}");
            manifest.push(serde_json::json!({
                "label": label, "bundle": bundle, "width": 64, "height": 64, "depth": 1, "cpu": cpu, "out": out,
            }));
            jobs.push(Job { label, what, program: k, out });
        }
    }
    let list = dir.join("manifest.json");
    std::fs::write(&list, serde_json::json!({ "jobs": manifest }).to_string()).unwrap();
    let run = Command::new("node").arg(repo().join("web/test/chromium.mjs")).arg(&list).output().unwrap();
    assert!(run.status.success(), "the Chromium runner failed:\n{}", String::from_utf8_lossy(&run.stderr));
    let results: Vec<serde_json::Value> =
        String::from_utf8_lossy(&run.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(results.len(), jobs.len());
    // The unmutated renders, by program: what survivors are compared with.
    let mut unmutated: Vec<Option<Image>> = vec![None; PROGRAMS.len()];
    let (mut valid, mut killed, mut invalid) = (0usize, 0usize, 0usize);
    let mut survivors = Vec::new();
    for (job, r) in jobs.iter().zip(&results) {
        if r["error"].is_string() {
            assert!(!job.what.starts_with("unmutated"), "{}: {}", job.label, r["error"]);
            invalid += 1;
            continue;
        }
        let image = Image::read_for(&job.out, 64, 64, 1).unwrap();
        let b = &bounded[job.program];
        let v = b.judge(&image).unwrap();
        if job.what == "unmutated" {
            assert!(v.passes(), "{}: the unmutated program fails its bounds: {:?}", job.label, v.worst);
            unmutated[job.program] = Some(image);
            continue;
        }
        valid += 1;
        if !v.passes() {
            killed += 1;
            continue;
        }
        // Why it survived: the largest change from the unmutated render, on stable and unstable pixels.
        let base = unmutated[job.program].as_ref().unwrap();
        let (mut stable_change, mut unstable_change, mut at_bound) = (0.0f32, 0.0f32, 0.0f32);
        for (i, (p, q)) in image.pixels.iter().zip(&base.pixels).enumerate() {
            let change = p.iter().zip(q).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            if b.states[i] == PixelState::Stable {
                if change > stable_change {
                    stable_change = change;
                    at_bound = b.bounds[i].iter().copied().fold(0.0f32, f32::max);
                }
            } else {
                unstable_change = unstable_change.max(change);
            }
        }
        let why = if stable_change == 0.0 && unstable_change == 0.0 {
            "equivalent: no pixel changed".to_string()
        } else if stable_change == 0.0 {
            format!("changes only unstable pixels (by up to {unstable_change:.1e})")
        } else {
            format!("changes stable pixels by up to {stable_change:.1e}, within their bounds (up to {at_bound:.1e})")
        };
        survivors.push((job.label.clone(), job.what.clone(), why, stable_change));
    }
    let rate = killed as f64 / valid.max(1) as f64;
    let equivalent = survivors.iter().filter(|s| s.2.starts_with("equivalent")).count();
    let effective = killed as f64 / (valid - equivalent).max(1) as f64;
    eprintln!(
        "mutation: {valid} mutants ({invalid} more refused by Tint), {killed} killed: kill rate {:.1}%; \
         {equivalent} change no pixel, so {:.1}% of those that change the image are killed",
        rate * 100.0,
        effective * 100.0
    );
    for (label, what, why, _) in &survivors {
        eprintln!("  survivor {label}: {what}: {why}");
    }
    assert!(valid >= 200, "only {valid} valid mutants");
    // A survivor that moves a stable pixel by a visible amount would mean bounds far too loose.
    let loose: Vec<_> = survivors.iter().filter(|s| s.3 > 1e-2).collect();
    assert!(loose.is_empty(), "survivors that move stable pixels by more than 1e-2: {loose:?}");
    assert!(rate >= 0.6, "kill rate {:.1}% is below 60%", rate * 100.0);
    assert!(effective >= 0.9, "only {:.1}% of the mutants that change the image are killed", effective * 100.0);
}
