//! The standard library's `surface` module: bump mapping against the
//! analytic normal of a height field, normal-map decoding, tangent frames,
//! height maps to normal maps, parallax and parallax occlusion on height
//! fields whose answer is known, and alpha testing.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
use common::check;

use common::{eval_points_with, render_cpu};
use patina_compiler::tir::ColorSpace;
use patina_runtime::Request;
use patina_runtime::Texture;
use std::sync::Arc;

#[test]
fn bump_follows_the_analytic_normal_of_a_height_field() {
    // h = 0.1 sin(20 x) on the flat render: the normal is normalize(-2 cos(20 x), 0, 1).
    let m = check("use surface::*;\ntexture t() -> vec3 { bump(normal, position, 0.1 * sin(position.x * 20.0)) }");
    let n = 256;
    let img = render_cpu(&m, &Request::new(0, n, n)).unwrap();
    let mut worst = 0.0f32;
    for (i, px) in img.pixels.iter().enumerate() {
        // Derivatives are differences across each 2x2 quad: the slope they give is the one between the
        // quad's two columns, at its centre.
        let x = ((i as u32 % n) & !1) as f32 / n as f32 + 1.0 / n as f32;
        let (gx, len) = (-2.0 * (20.0 * x).cos(), (4.0 * (20.0 * x).cos().powi(2) + 1.0).sqrt());
        let want = [gx / len, 0.0, 1.0 / len];
        for k in 0..3 {
            worst = worst.max((px[k] - want[k]).abs());
        }
    }
    // The difference quotient of the sine over one pixel (20/256 rad) is within 0.1% of its derivative.
    assert!(worst < 0.01, "worst normal component error {worst}");
    // Blinn's form with the flat frame gives the same normal from the analytic slopes.
    let m = check(
        "use surface::*;\ntexture t() -> vec3 { let s = 2.0 * cos(position.x * 20.0); \
         bump_blinn(normal, vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), s, 0.0) }",
    );
    let v = common::eval_points(&m, 0, &[[0.1, 0.5, 0.0]], &[]).unwrap();
    let gx = -2.0 * (2.0f32).cos();
    let len = (gx * gx + 1.0).sqrt();
    assert!((v[0][0] - gx / len).abs() < 1e-5 && (v[0][2] - 1.0 / len).abs() < 1e-5, "{:?}", v[0]);
}

#[test]
fn normal_maps_decode_in_both_conventions_and_tangent_frames_round_trip() {
    let m = check(
        "use surface::*;\ntexture t() -> vec4 { let gl = decode_normal(vec3(0.75, 0.75, 1.0)); \
         let dx = decode_normal(vec3(0.75, 0.75, 1.0), directx = true); \
         let t = normalize(vec3(1.0, 1.0, 0.0)); let b = normalize(vec3(-1.0, 1.0, 0.5)); let n = normalize(cross(t, b)); \
         let back = to_tangent_space(from_tangent_space(gl, t, normalize(cross(n, t)), n), t, normalize(cross(n, t)), n); \
         vec4(gl.y, dx.y, length(back - gl), decode_normal(vec3(0.5, 0.5, 1.0)).z) }",
    );
    let v = common::eval_points(&m, 0, &[[0.5, 0.5, 0.0]], &[]).unwrap()[0].clone();
    let y = 0.5 / (0.5f32 * 0.5 * 2.0 + 1.0).sqrt();
    assert!((v[0] - y).abs() < 1e-5 && (v[1] + y).abs() < 1e-5, "OpenGL +y, DirectX -y: {v:?}");
    assert!(v[2] < 1e-5, "tangent space and back: {v:?}");
    assert_eq!(v[3], 1.0, "flat blue is straight up");
}

/// A height map rising to the right: h = x / w, so its slope is 1 per image width.
fn ramp(w: u32) -> Arc<Texture> {
    let texels: Vec<[f32; 4]> = (0..w * w).map(|i| [(i % w) as f32 / w as f32, 0.0, 0.0, 1.0]).collect();
    Arc::new(Texture::from_texels(w, w, texels, ColorSpace::Linear).unwrap())
}

#[test]
fn height_maps_become_normal_maps() {
    let m = check("use surface::*;\ntexture t(h: texture2d) -> vec3 { height_to_normal(h, uv, strength = 64.0) }");
    // Between texel centres, away from the wrapped edge: h rises 1/64 per texel, times 64: a slope of 1.
    let got = eval_points_with(&m, 0, &[[0.5, 0.5, 0.0], [0.3, 0.7, 0.0]], &[], &[(0, ramp(64))]).unwrap();
    let want = [-1.0 / 2f32.sqrt(), 0.0, 1.0 / 2f32.sqrt()];
    for g in got {
        assert!((g[0] - want[0]).abs() < 1e-4 && g[1].abs() < 1e-6 && (g[2] - want[2]).abs() < 1e-4, "{g:?}");
    }
}

#[test]
fn parallax_occlusion_finds_the_height_field() {
    // A flat height field at half depth: the ray through uv meets it after descending 0.5 * scale.
    let texels = vec![[0.5, 0.0, 0.0, 1.0]; 16 * 16];
    let flat = Arc::new(Texture::from_texels(16, 16, texels, ColorSpace::Linear).unwrap());
    let m = check(
        "use surface::*;\ntexture t(h: texture2d) -> vec4 { let v = normalize(vec3(0.3, -0.2, 1.0)); \
         let r = parallax_occlusion(h, uv, v, scale = 0.1); \
         vec4(r.uv, r.depth, parallax_shadow(h, r.uv, r.depth, normalize(vec3(0.2, 0.1, 1.0)), scale = 0.1)) }",
    );
    let got = eval_points_with(&m, 0, &[[0.4, 0.6, 0.0]], &[], &[(0, flat)]).unwrap()[0].clone();
    let v = [0.3f32, -0.2, 1.0];
    // Tangent-space y is the image's up: the march moves uv.y the other way.
    let want = [0.4 - v[0] / v[2] * 0.1 * 0.5, 0.6 + v[1] / v[2] * 0.1 * 0.5];
    assert!((got[0] - want[0]).abs() < 1e-4 && (got[1] - want[1]).abs() < 1e-4, "{got:?} vs {want:?}");
    assert!((got[2] - 0.5).abs() < 1e-4, "depth {}", got[2]);
    assert!(got[3] > 0.999, "nothing above a flat field casts a shadow: {}", got[3]);
    // A wall: the left half of a height map is high (1), the right low (0). A point at the bottom just
    // right of the wall is in its shadow when lit from the left, and lit from the right.
    let texels: Vec<[f32; 4]> =
        (0..64 * 64).map(|i| if i % 64 < 32 { [1.0, 0.0, 0.0, 1.0] } else { [0.0; 4] }).collect();
    let wall = Arc::new(Texture::from_texels(64, 64, texels, ColorSpace::Linear).unwrap());
    let m = check(
        "use surface::*;\ntexture t(h: texture2d) -> vec2 { \
         vec2(parallax_shadow(h, uv, 1.0, normalize(vec3(-1.0, 0.0, 0.5)), scale = 0.1), \
              parallax_shadow(h, uv, 1.0, normalize(vec3(1.0, 0.0, 0.5)), scale = 0.1)) }",
    );
    let got = eval_points_with(&m, 0, &[[0.55, 0.5, 0.0]], &[], &[(0, wall)]).unwrap()[0].clone();
    assert!(got[0] < 0.01, "toward the wall: shadowed, {got:?}");
    assert!(got[1] > 0.99, "away from the wall: lit, {got:?}");
}

#[test]
fn parallax_offsets_are_limited_and_alpha_tests_cut_out() {
    let m = check(
        "use surface::*;\ntexture t() -> vec4 { let v = normalize(vec3(1.0, 0.0, 0.01)); \
         let o = parallax(vec2(0.5), v, 1.0, scale = 0.05, bias = -0.025) - vec2(0.5); \
         vec4(o, alpha_test(0.49), alpha_test(0.5)) }",
    );
    let v = common::eval_points(&m, 0, &[[0.5, 0.5, 0.0]], &[]).unwrap()[0].clone();
    // At a grazing angle the offset stays below scale + bias (no division by view.z).
    assert!(v[0] > 0.0 && v[0] <= 0.025 + 1e-6, "{v:?}");
    assert_eq!((v[2], v[3]), (0.0, 1.0));
}
