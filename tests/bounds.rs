//! The bounded interpreter (docs/ACCURACY.md) without a GPU: it computes the
//! same values as the plain interpreter, bit for bit; every example is
//! sanitizer-clean; the sanitizer names the operation that makes a value
//! indeterminate; the strict profile refuses what WGSL does not bound; the
//! bounded mode's lane loops agree with its general rules.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_runtime::{Backend, PixelState, Profile, Program, Request, Runtime, SceneOptions};
use patina_tests::{cases_dir, check_file, ptn_files};
use std::path::Path;

/// Every entry point of `path`, and each material in its declared scene, with textures bound.
fn requests(path: &Path) -> (Program, Vec<(String, Request)>) {
    let (_, c) = check_file(path);
    let mut program = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).unwrap();
    program.bind_declared().unwrap();
    program.bind_test_patterns();
    let declared = program.entry_points().len();
    let mut entries: Vec<usize> = (0..declared).collect();
    for i in 0..declared {
        let shown = program.prepare(i, &SceneOptions::default(), 32, 32).unwrap();
        if shown != i {
            entries.push(shown);
        }
    }
    let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
    let list = entries
        .into_iter()
        .map(|i| {
            let r = if program.is_volume(i) {
                Request { depth: 2, ..program.request_at(i, 16, 16) }
            } else {
                program.request_at(i, 32, 32)
            };
            (format!("{stem}::{}", program.entry_points()[i]), r)
        })
        .collect();
    (program, list)
}

fn all_programs() -> Vec<std::path::PathBuf> {
    let mut files = ptn_files(&cases_dir().join("ok"));
    files.extend(ptn_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")));
    files
}

#[test]
fn bounded_values_are_the_interpreters_bit_for_bit() {
    let cpu = Runtime::cpu();
    let mut failures = Vec::new();
    for f in all_programs() {
        let (program, list) = requests(&f);
        for (label, r) in list {
            let plain = program.render(&cpu, Backend::Cpu, &r).unwrap();
            let bounded = program.render_bounded(&r, Profile::Practical).unwrap();
            let differ = plain
                .pixels
                .iter()
                .zip(&bounded.image.pixels)
                .filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.to_bits() != y.to_bits()))
                .count();
            if differ > 0 {
                failures.push(format!("{label}: {differ} pixels differ"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The lane loops of the bounded mode apply the general rules' formulas: the
/// same states and causes with them and without, and the same bounds at every
/// stable pixel.
#[test]
fn bound_lanes_agree_with_the_general_rules() {
    let mut failures = Vec::new();
    for f in all_programs() {
        let (program, list) = requests(&f);
        for (label, r) in list {
            let fast = program.render_bounded(&r, Profile::Practical).unwrap();
            patina_runtime::set_bound_lanes(false);
            let general = program.render_bounded(&r, Profile::Practical);
            patina_runtime::set_bound_lanes(true);
            let general = general.unwrap();
            // Bounds mean something where a pixel is stable (elsewhere a lane's bound may be anything).
            let bits = |b: &patina_runtime::BoundedImage| {
                b.bounds
                    .iter()
                    .zip(&b.states)
                    .filter(|(_, s)| **s == PixelState::Stable)
                    .flat_map(|(x, _)| x.map(f32::to_bits))
                    .collect::<Vec<_>>()
            };
            if bits(&fast) != bits(&general) {
                failures.push(format!("{label}: bounds differ"));
            }
            if fast.states != general.states || format!("{:?}", fast.causes) != format!("{:?}", general.causes) {
                failures.push(format!("{label}: states or causes differ"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_example_is_sanitizer_clean() {
    let mut failures = Vec::new();
    for f in ptn_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")) {
        let (program, list) = requests(&f);
        for (label, r) in list {
            let b = program.render_bounded(&r, Profile::Practical).unwrap();
            for c in b.causes.iter().filter(|c| c.unspecified) {
                let at = program.sources().locate(c.file, c.span);
                failures.push(format!("{label}: {} px at {at} in {}: {}", c.pixels, c.function, c.reason));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_sanitizer_names_the_operation_and_its_first_pixel() {
    let p =
        Program::compile("s.ptn", "texture s() -> float {\n    let d = uv.x - 0.5;\n    sqrt(d) + 1.0\n}\n").unwrap();
    let r = p.request("s", 16, 4).unwrap();
    let b = p.render_bounded(&r, Profile::Practical).unwrap();
    assert_eq!(b.causes.len(), 1, "{:?}", b.causes);
    let c = &b.causes[0];
    assert!(c.unspecified && c.reason.contains("sqrt of a negative"), "{c:?}");
    assert_eq!(p.sources().locate(c.file, c.span), "s.ptn:3:5");
    assert_eq!((c.pixels, c.first_pixel), (32, (0, 0, 0)));
    // The left half is unspecified, the right half stable.
    assert!(matches!(b.states[0], PixelState::Unspecified(0)));
    assert_eq!(b.states[15], PixelState::Stable);
}

#[test]
fn indeterminate_operations_are_each_named() {
    let cases = [
        ("log(uv.x - 0.5)", "log of zero or a negative"),
        ("acos(uv.x * 4.0)", "asin or acos outside"),
        ("1.0 / (uv.x - uv.x)", "a division by zero"),
        ("pow(uv.x - 0.5, 2.0)", "pow(x, y) with x <= 0"),
        ("smoothstep(0.5, 0.5, uv.x)", "smoothstep with edge0 >= edge1"),
        ("float(int(sqrt(uv.x - 2.0) * 0.0))", "sqrt of a negative"),
        ("atan2(uv.x * 0.0, uv.y * 0.0)", "atan2(0, 0)"),
        // Of constants too: a GPU need not fold them as the interpreter does (lavapipe gives 3π/4 for the first).
        ("atan2(0.0, -0.0)", "atan2(0, 0)"),
        ("atan2(step(0.1, -0.0), atan2(-0.0, 3.75))", "atan2(0, 0)"),
        ("smoothstep(1e-7, -2.5, 0.0)", "smoothstep with edge0 >= edge1"),
        ("sqrt(-1.0) * 0.0 + 1.0", "sqrt of a negative"),
        ("log(0.0) * 0.0 + 1.0", "log of zero or a negative"),
    ];
    for (expr, reason) in cases {
        let src = format!("texture t() -> float {{\n    {expr}\n}}\n");
        let p = Program::compile("t.ptn", &src).unwrap();
        let b = p.render_bounded(&p.request("t", 8, 8).unwrap(), Profile::Practical).unwrap();
        assert!(b.causes.iter().any(|c| c.unspecified && c.reason.contains(reason)), "{expr}: {:?}", b.causes);
    }
}

#[test]
fn jumps_near_their_edge_are_unstable_and_far_from_it_stable() {
    // step at 0.5 of values -0.75, -0.25, ..., 1.75 (six columns): none is within its bound of the edge.
    let p = Program::compile("j.ptn", "texture j() -> float {\n    step(0.5, uv.x * 3.0 - 1.0)\n}\n").unwrap();
    let b = p.render_bounded(&p.request("j", 6, 2).unwrap(), Profile::Practical).unwrap();
    assert_eq!(b.unbounded_pixels(), 0);
    let p = Program::compile("k.ptn", "texture k() -> float {\n    floor(uv.x * 6.0 + 0.1 * sin(uv.y))\n}\n").unwrap();
    let b = p.render_bounded(&p.request("k", 12, 2).unwrap(), Profile::Practical).unwrap();
    assert!(b.states.iter().all(|s| *s == PixelState::Stable), "{:?}", b.causes);
    // A value that lands on an integer with a nonzero bound may round to either side.
    let p =
        Program::compile("f.ptn", "texture f() -> float {\n    floor(sin(uv.x * 0.0 + 1.5707964) * 3.0)\n}\n").unwrap();
    let b = p.render_bounded(&p.request("f", 4, 4).unwrap(), Profile::Practical).unwrap();
    assert!(b.causes.iter().any(|c| c.reason.contains("floor")), "{:?}", b.causes);
}

#[test]
fn the_strict_profile_refuses_what_wgsl_does_not_bound() {
    let src = "texture w() -> float {\n    sin(uv.x * 40.0)\n}\n";
    let p = Program::compile("w.ptn", src).unwrap();
    let r = p.request("w", 16, 2).unwrap();
    let practical = p.render_bounded(&r, Profile::Practical).unwrap();
    let strict = p.render_bounded(&r, Profile::Strict).unwrap();
    assert_eq!(practical.unbounded_pixels(), 0);
    // Only arguments outside [-pi, pi]: x * 40 > pi from x > 0.0785, 15 of 16 columns.
    assert_eq!(strict.unbounded_pixels(), 30, "{:?}", strict.causes);
    assert!(strict.causes[0].reason.contains("no accuracy bound"));
    // The practical profile's bound outside [-pi, pi] grows with the argument.
    let b = |x: usize| practical.bounds[x][0];
    assert!(b(15) > b(2) && b(2) >= 1.0 / 2048.0, "{} {}", b(15), b(2));
}

#[test]
fn an_image_beyond_its_bounds_fails_and_one_within_passes() {
    let p = Program::compile("m.ptn", "texture m() -> float {\n    sin(uv.x * 3.0) * 0.5 + 0.5\n}\n").unwrap();
    let r = p.request("m", 8, 8).unwrap();
    let b = p.render_bounded(&r, Profile::Practical).unwrap();
    let mut within = b.image.clone();
    let mut beyond = b.image.clone();
    for (k, px) in within.pixels.iter_mut().enumerate() {
        px[0] += b.bounds[k][0] * 1.5;
    }
    beyond.pixels[9][0] += b.bounds[9][0] * 3.0;
    assert!(b.judge(&within).unwrap().passes());
    let v = b.judge(&beyond).unwrap();
    assert_eq!(v.failures, 1);
    assert_eq!(v.worst.as_ref().map(|w| (w.x, w.y)), Some((1, 1)));
    // An exact value must be exact: the alpha channel's bound is zero.
    let mut alpha = b.image.clone();
    alpha.pixels[0][3] = 0.9999999;
    assert_eq!(b.judge(&alpha).unwrap().failures, 1);
}

#[test]
fn accuracy_md_prints_the_table_the_interpreter_applies() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/ACCURACY.md");
    let doc = std::fs::read_to_string(&path).unwrap();
    let (open, close) = ("<!-- accuracy table -->\n", "<!-- /accuracy table -->");
    let start = doc.find(open).expect("the table's opening marker") + open.len();
    let end = doc.find(close).expect("the table's closing marker");
    let table = patina_runtime::accuracy_table();
    if std::env::var_os("PATINA_BLESS").is_some() {
        std::fs::write(&path, format!("{}{table}{}", &doc[..start], &doc[end..])).unwrap();
        return;
    }
    assert_eq!(&doc[start..end], table, "docs/ACCURACY.md's table is stale: rerun with PATINA_BLESS=1");
}

#[test]
fn lanes_that_returned_early_are_not_marked_by_what_follows() {
    // The pixels left of 0.5 return before the sqrt, which is defined for the rest.
    let src =
        "texture t() -> float {\n    if uv.x < 0.5 {\n        return 0.0;\n    }\n    return sqrt(uv.x - 0.25);\n}\n";
    let p = Program::compile("t.ptn", src).unwrap();
    let b = p.render_bounded(&p.request("t", 16, 2).unwrap(), Profile::Practical).unwrap();
    assert!(b.causes.is_empty(), "{:?}", b.causes);
    // And an untaken branch marks nothing either.
    let src =
        "texture u() -> float {\n    if uv.x > 0.5 {\n        return sqrt(uv.x - 0.75);\n    }\n    return 0.0;\n}\n";
    let p = Program::compile("u.ptn", src).unwrap();
    let b = p.render_bounded(&p.request("u", 16, 2).unwrap(), Profile::Practical).unwrap();
    assert_eq!((b.causes.len(), b.causes[0].pixels, b.causes[0].first_pixel), (1, 8, (8, 0, 0)));
}
