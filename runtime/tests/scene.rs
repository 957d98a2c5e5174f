//! Materials and the scene renderer: the hit points and tangent frames of
//! every shape against finite differences of the rendered positions, the
//! shading model against an f64 transcription of its formulas, light
//! falloff and cones, gobos and cube maps, channel bakes, decals, and CPU-GPU
//! agreement on every shape.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
use common::check;

use common::{eval_points, render_cpu};
use patina_compiler::scene::{compose_channel, compose_scene, Light, LightKind, Scene, Shape};
use patina_runtime::{Image, Request};

/// A material that emits `expr` and reflects nothing: with no ambient light
/// the rendered pixel is `expr` exactly where the ray meets the shape.
fn emitting(expr: &str) -> patina_compiler::tir::Module {
    check(&format!("use surface::*;\nmaterial m() -> Surface {{ surface(color(0.0), emission = {expr}) }}\n"))
}

fn dark(shape: Shape) -> Scene {
    Scene { lights: Vec::new(), ambient: [0.0; 3], background: [-1.0; 3], ..Scene::new(shape) }
}

fn render_scene(module: &patina_compiler::tir::Module, scene: &Scene, size: u32) -> Image {
    let (m, i) = compose_scene(module, "m", scene).unwrap();
    render_cpu(&m, &Request::new(i, size, size)).unwrap()
}

fn sub(a: [f32; 4], b: [f32; 4]) -> [f64; 3] {
    [0, 1, 2].map(|k| f64::from(a[k]) - f64::from(b[k]))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let l = dot(a, a).sqrt();
    a.map(|c| c / l)
}

#[test]
fn every_shape_gives_a_tangent_frame_that_follows_its_uv() {
    let n = 96u32;
    for shape in Shape::ALL {
        let scene = dark(shape);
        let pos = render_scene(&emitting("position"), &scene, n);
        let uv = render_scene(&emitting("vec3(uv, 0.0)"), &scene, n);
        let tangent = render_scene(&emitting("tangent"), &scene, n);
        let bitangent = render_scene(&emitting("bitangent"), &scene, n);
        let normal = render_scene(&emitting("normal"), &scene, n);
        let at = |img: &Image, x: u32, y: u32| img.pixels[(y * n + x) as usize];
        let (mut checked, mut bad) = (0, Vec::new());
        for y in 1..n - 1 {
            for x in 1..n - 1 {
                // Only where this pixel and its right and lower neighbours hit the shape.
                let hit = |x: u32, y: u32| at(&pos, x, y)[0] != -1.0 || at(&pos, x, y)[1] != -1.0;
                if !(hit(x, y) && hit(x + 1, y) && hit(x, y + 1)) {
                    continue;
                }
                let p = at(&pos, x, y);
                let (dpx, dpy) = (sub(at(&pos, x + 1, y), p), sub(at(&pos, x, y + 1), p));
                let u = at(&uv, x, y);
                let (dux, duy) = (sub(at(&uv, x + 1, y), u), sub(at(&uv, x, y + 1), u));
                // Solve dP = Pu du + Pv dv for the two screen steps.
                let det = dux[0] * duy[1] - dux[1] * duy[0];
                if det.abs() < 1e-9 || dux.iter().chain(&duy).any(|d| d.abs() > 0.05) {
                    continue; // a seam of the uv or a degenerate footprint
                }
                let pu = [0, 1, 2].map(|k| (dpx[k] * duy[1] - dpy[k] * dux[1]) / det);
                let pv = [0, 1, 2].map(|k| (dpy[k] * dux[0] - dpx[k] * duy[0]) / det);
                let t = sub(at(&tangent, x, y), [0.0; 4]);
                let b = sub(at(&bitangent, x, y), [0.0; 4]);
                let nn = sub(at(&normal, x, y), [0.0; 4]);
                let cross = [t[1] * b[2] - t[2] * b[1], t[2] * b[0] - t[0] * b[2], t[0] * b[1] - t[1] * b[0]];
                checked += 1;
                let (tu, bv, tn) = (dot(unit(pu), t), -dot(unit(pv), b), dot(cross, nn));
                if tu < 0.95 || bv < 0.95 || tn < 0.999 || (dot(t, t) - 1.0).abs() > 1e-4 {
                    bad.push(format!("({x}, {y}): t.Pu {tu:.3}, b.-Pv {bv:.3}, (t x b).n {tn:.4}"));
                }
            }
        }
        assert!(checked > 500, "{}: only {checked} pixels hit", shape.name());
        // A few pixels at the sphere's poles and the torus's seams have degenerate differences.
        assert!(
            bad.len() * 100 <= checked,
            "{}: {} of {checked} bad: {:?}",
            shape.name(),
            bad.len(),
            &bad[..5.min(bad.len())]
        );
    }
}

#[test]
fn the_camera_ray_meets_the_sphere_where_geometry_says() {
    let n = 64u32;
    let scene = dark(Shape::Sphere);
    let pos = render_scene(&emitting("position"), &scene, n);
    // The centre of the image looks from the eye at the origin: it meets the sphere at distance 1 along that line.
    let eye = scene.camera.eye.map(f64::from);
    let d = dot(eye, eye).sqrt();
    let want = eye.map(|c| c / d);
    // Pixel centres straddle the image's centre; the four around it average to it closely.
    let c: Vec<[f64; 3]> = [(31, 31), (32, 31), (31, 32), (32, 32)]
        .iter()
        .map(|&(x, y)| sub(pos.pixels[(y * n + x) as usize], [0.0; 4]))
        .collect();
    let mean = [0, 1, 2].map(|k| c.iter().map(|p| p[k]).sum::<f64>() / 4.0);
    for k in 0..3 {
        assert!((mean[k] - want[k]).abs() < 0.02, "{mean:?} vs {want:?}");
    }
    for p in &c {
        assert!((dot(*p, *p).sqrt() - 1.0).abs() < 1e-5, "on the unit sphere: {p:?}");
    }
    // The corners miss: the background.
    assert_eq!(pos.pixels[0], [-1.0, -1.0, -1.0, 1.0]);
}

/// The shading model of `std::scene::brdf`, in f64.
fn brdf(base: [f64; 3], metallic: f64, roughness: f64, n: [f64; 3], v: [f64; 3], l: [f64; 3]) -> [f64; 3] {
    let pi = std::f64::consts::PI;
    let nl = dot(n, l);
    if nl <= 0.0 {
        return [0.0; 3];
    }
    let h = unit([v[0] + l[0], v[1] + l[1], v[2] + l[2]]);
    let nv = dot(n, v).max(1e-4);
    let a = (roughness * roughness).max(0.002);
    let nh = dot(n, h).clamp(0.0, 1.0);
    let d = nh * nh * (a * a - 1.0) + 1.0;
    let ggx = a * a / (pi * d * d);
    let k = (roughness + 1.0).powi(2) / 8.0;
    let g = nv / (nv * (1.0 - k) + k) * (nl / (nl * (1.0 - k) + k));
    let vh = dot(v, h).clamp(0.0, 1.0);
    [0, 1, 2].map(|c| {
        let f0 = 0.04 * (1.0 - metallic) + base[c] * metallic;
        let f = f0 + (1.0 - f0) * (1.0 - vh).powi(5);
        let spec = f * ggx * g / (4.0 * nv * nl);
        let diffuse = (1.0 - f) * (1.0 - metallic) * base[c] / pi;
        pi * (diffuse + spec) * nl
    })
}

#[test]
fn the_shading_model_is_lambert_plus_ggx() {
    // Base colour, metallic, roughness, and the view and light directions in tangent space.
    type Case = ([f64; 3], f64, f64, [f64; 3], [f64; 3]);
    let cases: [Case; 5] = [
        ([1.0, 1.0, 1.0], 0.0, 1.0, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
        ([0.8, 0.5, 0.2], 0.0, 0.3, [0.3, 0.2, 0.9], [-0.4, 0.1, 0.8]),
        ([0.9, 0.7, 0.3], 1.0, 0.2, [0.1, 0.0, 1.0], [0.0, 0.3, 0.9]),
        ([0.5, 0.5, 0.5], 0.5, 0.6, [0.7, 0.0, 0.3], [-0.7, 0.0, 0.3]),
        ([0.5, 0.5, 0.5], 0.0, 0.5, [0.0, 0.0, 1.0], [0.0, 0.8, -0.6]),
    ];
    for (base, metallic, roughness, v, l) in cases {
        let (v, l) = (unit(v), unit(l));
        let src = format!(
            "use surface::*;\nuse scene::brdf;\ntexture t() -> vec3 {{ \
             brdf(Surface(color({:?}, {:?}, {:?}), 1.0, {metallic:?}, {roughness:?}, vec3(0.0, 0.0, 1.0), color(0.0), 1.0, 1.0), \
             vec3({:?}, {:?}, {:?}), vec3({:?}, {:?}, {:?})) }}",
            base[0], base[1], base[2], v[0] as f32, v[1] as f32, v[2] as f32, l[0] as f32, l[1] as f32, l[2] as f32
        );
        let got = eval_points(&check(&src), 0, &[[0.5, 0.5, 0.0]], &[]).unwrap()[0].clone();
        let want = brdf(base, metallic, roughness, [0.0, 0.0, 1.0], v, l);
        for k in 0..3 {
            let e = (f64::from(got[k]) - want[k]).abs() / want[k].abs().max(1.0);
            assert!(e < 1e-4, "{base:?} m {metallic} r {roughness}: {got:?} vs {want:?}");
        }
    }
    // A white diffuse surface facing a light of colour 1 reflects 1, less what Fresnel sends to the specular lobe.
    let w = brdf([1.0; 3], 0.0, 1.0, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]);
    assert!((w[0] - 1.0).abs() < 0.05, "{w:?}");
}

/// The quad lit by one light, as the pixel at the image's centre sees it.
fn quad_centre(light: Light, module: &patina_compiler::tir::Module) -> [f32; 4] {
    let scene = Scene { lights: vec![light], ambient: [0.0; 3], ..Scene::new(Shape::Quad) };
    let img = render_scene(module, &scene, 16);
    img.pixels[(8 * 16 + 8) as usize]
}

fn light(kind: LightKind, position: [f32; 3], direction: [f32; 3], cone: [f32; 2]) -> Light {
    Light { kind, position, direction, color: [1.0; 3], cone, filter: None }
}

#[test]
fn point_lights_fall_off_with_the_square_of_distance_and_spots_with_their_cone() {
    let white = check("use surface::*;\nmaterial m() -> Surface { surface(color(1.0), roughness = 1.0) }");
    let near = quad_centre(light(LightKind::Point, [0.0, 0.0, 1.0], [0.0; 3], [0.0, 1.0]), &white)[0];
    let far = quad_centre(light(LightKind::Point, [0.0, 0.0, 2.0], [0.0; 3], [0.0, 1.0]), &white)[0];
    assert!((near / far - 4.0).abs() < 0.05, "near {near}, far {far}");
    // A spot at (0, 0, 1) aimed at the quad's centre lights it fully inside its inner cone ...
    let on = quad_centre(light(LightKind::Spot, [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [10.0, 20.0]), &white)[0];
    assert!((on - near).abs() < 1e-4 * near, "{on} vs {near}");
    // ... and not at all when aimed 30 degrees away, outside its outer cone.
    let (s, c) = (30f32.to_radians().sin(), 30f32.to_radians().cos());
    let off = quad_centre(light(LightKind::Spot, [0.0, 0.0, 1.0], [s, 0.0, -c], [10.0, 20.0]), &white)[0];
    assert_eq!(off, 0.0);
    // Between the cones, partly: the pixel is 11 to 19 degrees off a spot turned 15 degrees.
    let (s, c) = (15f32.to_radians().sin(), 15f32.to_radians().cos());
    let mid = quad_centre(light(LightKind::Spot, [0.0, 0.0, 1.0], [s, 0.0, -c], [5.0, 25.0]), &white)[0];
    assert!(mid > 0.05 * near && mid < 0.95 * near, "{mid} vs {near}");
}

#[test]
fn gobos_and_cube_maps_filter_their_lights() {
    let m = check(
        "use surface::*;\nmaterial m() -> Surface { surface(color(1.0), roughness = 1.0) }\n\
         texture half() -> float { select(0.0, 1.0, uv.x < 0.5) }\n\
         texture west() -> float { select(0.0, 1.0, position.x < 0.0) }\n",
    );
    let n = 32u32;
    // A spot from straight in front, its image (cone 30 degrees) covering the middle of the quad.
    let spot = Light {
        filter: Some("half".into()),
        ..light(LightKind::Spot, [0.0, 0.0, 2.0], [0.0, 0.0, -1.0], [25.0, 30.0])
    };
    let scene = Scene {
        lights: vec![spot],
        ambient: [0.0; 3],
        camera: patina_compiler::scene::Camera { eye: [0.0, 0.0, 2.8], target: [0.0; 3], fov: 40.0 },
        ..Scene::new(Shape::Quad)
    };
    let img = render_scene(&m, &scene, n);
    let row = |y: u32| (0..n).map(|x| img.pixels[(y * n + x) as usize][0]).collect::<Vec<f32>>();
    let mid = row(n / 2);
    // The image's left half passes light, its right half none, and outside the frustum nothing reaches.
    assert!(mid[n as usize / 2 - 3] > 0.1, "{mid:?}");
    assert_eq!(mid[n as usize / 2 + 3], 0.0, "{mid:?}");
    // The frustum's half-width at distance 2 is 2 tan 30 = 1.15: the quad's visible left edge (x = -0.92, 25
    // degrees off the axis) is inside it and lit.
    assert!(mid[1] > 0.1, "{mid:?}");
    // Points outside the frustum (beside it, or behind the light) fall outside the gobo's image.
    let uv = check(
        "use scene::spot_uv;
texture t() -> vec3 { \
         let a = spot_uv(vec3(1.4, 0.0, 0.0), vec3(0.0, 0.0, 2.0), vec3(0.0, 0.0, -1.0), vec2(25.0, 30.0)); \
         let b = spot_uv(vec3(0.0, 0.0, 3.0), vec3(0.0, 0.0, 2.0), vec3(0.0, 0.0, -1.0), vec2(25.0, 30.0)); \
         let c = spot_uv(vec3(0.5, 0.0, 0.0), vec3(0.0, 0.0, 2.0), vec3(0.0, 0.0, -1.0), vec2(25.0, 30.0)); \
         vec3(a.z, b.z, c.z) }",
    );
    assert_eq!(eval_points(&uv, 0, &[[0.5, 0.5, 0.0]], &[]).unwrap()[0], vec![0.0, 0.0, 1.0]);
    // A point light above the quad, its cube map passing only directions toward -x.
    let point = Light { filter: Some("west".into()), ..light(LightKind::Point, [0.0, 0.0, 1.0], [0.0; 3], [0.0, 1.0]) };
    let scene = Scene { lights: vec![point], ..scene };
    let img = render_scene(&m, &scene, n);
    let mid: Vec<f32> = (0..n).map(|x| img.pixels[((n / 2) * n + x) as usize][0]).collect();
    assert!(mid[4] > 0.1 && mid[n as usize - 5] == 0.0, "{mid:?}");
    // A directional light cannot take a filter.
    let sun =
        Light { filter: Some("half".into()), ..light(LightKind::Directional, [0.0; 3], [0.0, 0.0, -1.0], [0.0, 1.0]) };
    let err = compose_scene(&m, "m", &Scene { lights: vec![sun], ..Scene::new(Shape::Quad) }).unwrap_err().to_string();
    assert!(err.contains("spot light"), "{err}");
}

#[test]
fn channels_bake_flat_and_normals_encode_in_tangent_space() {
    let m = check(
        "use surface::*;\nmaterial m() -> Surface { \
         let h = uv.x * 0.5; \
         surface(color(uv.x, 0.5, 0.25), roughness = uv.y, n = bump(normal, position, h, 1.0)) }",
    );
    let (r, i) = compose_channel(&m, "m", "roughness").unwrap();
    let img = render_cpu(&r, &Request::new(i, 8, 8)).unwrap();
    assert!((img.pixels[5 * 8][0] - 5.5 / 8.0).abs() < 1e-6, "roughness is uv.y: {:?}", img.pixels[5 * 8]);
    assert!(!img.is_color);
    let (b, i) = compose_channel(&m, "m", "base_color").unwrap();
    let img = render_cpu(&b, &Request::new(i, 8, 8)).unwrap();
    assert!(img.is_color && (img.pixels[3][0] - 3.5 / 8.0).abs() < 1e-6);
    // Height rising toward +u tilts the normal toward -u: red below 0.5, green 0.5, blue the rest.
    let (nm, i) = compose_channel(&m, "m", "normal").unwrap();
    let img = render_cpu(&nm, &Request::new(i, 8, 8)).unwrap();
    let p = img.pixels[3 * 8 + 3];
    let want = 0.5 - 0.5 * 0.5 / (1.0f32 + 0.25).sqrt();
    assert!((p[0] - want).abs() < 1e-4 && (p[1] - 0.5).abs() < 1e-4, "{p:?} vs red {want}");
    let err = compose_channel(&m, "m", "shininess").unwrap_err().to_string();
    assert!(err.contains("roughness"), "the error lists the channels: {err}");
}

#[test]
fn decals_cover_their_box_on_front_facing_surfaces_only() {
    let m = check(
        "use surface::*;\ntexture t(p: vec3, n: vec3) -> vec3 { \
         let d = decal(p, n, vec3(0.0, 0.0, 0.0), vec3(0.5, 0.0, 0.0), vec3(0.0, 0.25, 0.0), 0.1); \
         vec3(d.uv, d.weight) }",
    );
    let idx = |name: &str| m.entry_points[0].params.iter().position(|p| p.name == name).unwrap();
    let at = |p: [f32; 3], n: [f32; 3]| {
        let v = |a: [f32; 3]| {
            patina_compiler::tir::ConstValue::Composite(
                m.entry_points[0].params[0].ty,
                a.iter().map(|&c| patina_compiler::tir::ConstValue::Float(c)).collect(),
            )
        };
        eval_points(&m, 0, &[[0.0; 3]], &[(idx("p"), v(p)), (idx("n"), v(n))]).unwrap()[0].clone()
    };
    // The box's centre maps to the middle of the image; its top-left corner to (0, 0).
    assert_eq!(at([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]), vec![0.5, 0.5, 1.0]);
    let corner = at([-0.5, 0.25, 0.0], [0.0, 0.0, 1.0]);
    assert!(corner[0].abs() < 1e-6 && corner[1].abs() < 1e-6 && corner[2] == 1.0, "{corner:?}");
    // Outside the box (beside it or beyond its depth) and on back-facing surfaces it has no effect.
    assert_eq!(at([0.6, 0.0, 0.0], [0.0, 0.0, 1.0])[2], 0.0);
    assert_eq!(at([0.0, 0.0, 0.2], [0.0, 0.0, 1.0])[2], 0.0);
    assert_eq!(at([0.0, 0.0, 0.0], [0.0, 0.0, -1.0])[2], 0.0);
    // Surfaces turned away fade out.
    let side = at([0.0, 0.0, 0.0], [0.995, 0.0, 0.0998])[2];
    assert!(side > 0.0 && side < 1.0, "{side}");
}

#[test]
fn scenes_need_materials_and_check_their_names() {
    let m = check("texture t() -> float { uv.x }");
    assert!(compose_scene(&m, "t", &Scene::new(Shape::Sphere)).unwrap_err().to_string().contains("not a material"));
    let clash = check("use surface::*;\nmaterial m(ambient: float = 1.0) -> Surface { surface(color(ambient)) }");
    let err = compose_scene(&clash, "m", &Scene::new(Shape::Sphere)).unwrap_err().to_string();
    assert!(err.contains("`ambient`"), "{err}");
}

#[test]
fn coverage_preserving_mips_keep_distant_leaves_that_plain_mips_lose() {
    // The leaf_card example: both halves of the ground hold the same fronds; the left half's image is
    // bound `in srgb_cutout`, the right half's `in srgb`. Count frond pixels per band of rows, far to near.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut program = patina_runtime::Program::load(&dir.join("leaf_card.ptn")).unwrap();
    let n = 128u32;
    program.bind_declared().unwrap();
    let i = program.prepare(0, &patina_runtime::SceneOptions::default(), n, n).unwrap();
    assert_ne!(i, 0, "the material is shown in its declared scene");
    let img = program
        .render(&patina_runtime::Runtime::cpu(), patina_runtime::Backend::Cpu, &program.request_at(i, n, n))
        .unwrap();
    let sky = img.pixels[0];
    let band = |rows: std::ops::Range<u32>, left: bool| {
        rows.flat_map(|y| (0..n / 2).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = img.pixels[(y * n + if left { x } else { x + n / 2 }) as usize];
                (p[1] - sky[1]).abs() > 0.02
            })
            .count()
    };
    let mut report = Vec::new();
    for rows in [48..64, 64..80, 80..96, 96..112, 112..128] {
        report.push((rows.start, band(rows.clone(), true), band(rows, false)));
    }
    // Near the camera the two halves match; far away plain mips lose most of the fronds, corrected ones keep them.
    let (_, near_l, near_r) = report[4];
    assert!(near_l.abs_diff(near_r) * 10 <= near_l, "{report:?}");
    let (far_l, far_r) = (report[0].1 + report[1].1, report[0].2 + report[1].2);
    assert!(far_l > 40 && far_r * 4 < far_l, "{report:?}");
}

#[test]
fn scenes_that_would_shade_nan_are_refused() {
    let m = check("use surface::*;\nmaterial m() -> Surface { surface(color(1.0)) }\ntexture g() -> float { uv.x }\n");
    let mut s = Scene::new(Shape::Sphere);
    s.camera.eye = s.camera.target;
    assert!(compose_scene(&m, "m", &s).unwrap_err().to_string().contains("eye and target"));
    let spot = light(LightKind::Spot, [0.0, 2.0, 2.0], [0.0, -1.0, -1.0], [20.0, 20.0]);
    let s = Scene { lights: vec![spot.clone()], ..Scene::new(Shape::Sphere) };
    assert!(compose_scene(&m, "m", &s).unwrap_err().to_string().contains("inner < outer"));
    // A directional light may not take a filter, even one a spot already uses.
    let gobo = Light { filter: Some("g".into()), cone: [10.0, 20.0], ..spot };
    let sun =
        Light { filter: Some("g".into()), ..light(LightKind::Directional, [0.0; 3], [0.0, -1.0, 0.0], [0.0, 1.0]) };
    let s = Scene { lights: vec![gobo, sun], ..Scene::new(Shape::Sphere) };
    assert!(compose_scene(&m, "m", &s).unwrap_err().to_string().contains("spot light"));
}
