//! `patina serve`: the server refuses paths outside its root and oversized
//! requests, serves a second client while a render runs, and its page works in
//! headless Chromium with WebGPU (index, live view, check on this GPU, sliders,
//! a material's scene, hot reload with diagnostics). The browser part needs
//! Chromium, node and playwright-core (see `.ci/run`); it is skipped without
//! them unless `PATINA_REQUIRE_GPU=1`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A running `patina serve`, stopped when dropped.
struct Server {
    child: Child,
    addr: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(root: &Path) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_patina"))
        .args(["serve", root.to_str().unwrap(), "--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.split("http://").nth(1).and_then(|r| r.split('/').next()).expect(&line).to_string();
    Server { child, addr }
}

/// One HTTP/1.1 request, written by hand so that the test controls every byte
/// of the path; returns the status code and the body.
fn request(addr: &str, method: &str, path: &str, body: &[u8]) -> (u16, Vec<u8>) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).unwrap();
    // The server may answer (413) before the whole body is sent.
    let _ = s.write_all(body);
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out);
    let status = text.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = out.windows(4).position(|w| w == b"\r\n\r\n").map_or(Vec::new(), |i| out[i + 4..].to_vec());
    (status, body)
}

fn temp_root(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("patina-serve-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    dir
}

#[test]
fn the_server_refuses_what_is_outside_its_root_or_its_limits() {
    let root = temp_root("limits");
    let outside = temp_root("outside");
    std::fs::write(root.join("sub/a.ptn"), "/// A grey.\ntexture a() -> float { 0.5 }\n").unwrap();
    std::fs::write(outside.join("secret.ptn"), "texture s() -> float { 1.0 }\n").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(outside.join("secret.ptn"), root.join("link.ptn")).unwrap();
    let server = start(&root);
    let a = &server.addr;
    // What is inside answers.
    let (status, body) = request(a, "GET", "/api/program?path=sub/a.ptn", b"");
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    let (status, body) = request(a, "GET", "/api/programs", b"");
    assert_eq!(status, 200);
    let list: serde_json::Value = serde_json::from_slice(&body).unwrap();
    let paths: Vec<&str> = list["programs"].as_array().unwrap().iter().map(|p| p["path"].as_str().unwrap()).collect();
    assert_eq!(paths, ["sub/a.ptn"], "the link out of the root is not listed");
    assert_eq!(list["programs"][0]["doc"], "A grey.");
    // Traversal, however spelt, and absolute paths are refused with 4xx.
    for path in [
        "/api/program?path=../patina-serve-outside/secret.ptn",
        "/api/program?path=..%2F..%2Fetc%2Fpasswd.ptn",
        "/api/program?path=sub%2F..%2F..%2Fx.ptn",
        "/api/program?path=%2Fetc%2Fx.ptn",
        "/api/program?path=sub%5C..%5Ca.ptn",
        "/api/program?path=link.ptn",
        "/api/texels?path=../x.ptn&name=t",
        "/api/thumbnail?path=%2e%2e/x.ptn",
        "/api/render?path=../../etc/passwd",
        "/../../etc/passwd",
        "/%2e%2e/%2e%2e/etc/passwd",
    ] {
        let (status, _) = request(a, "GET", path, b"");
        assert!((400..500).contains(&status), "{path}: {status}");
    }
    // Sizes beyond the limits, a body too large, a body of the wrong size.
    let (status, _) = request(a, "GET", "/api/render?path=sub/a.ptn&width=100000&height=4", b"");
    assert_eq!(status, 400);
    let (status, _) = request(a, "POST", "/api/check?path=sub/a.ptn&width=4&height=4", &vec![0u8; 20 << 20]);
    assert_eq!(status, 413);
    let (status, _) = request(a, "POST", "/api/check?path=sub/a.ptn&width=4&height=4", &[0u8; 100]);
    assert_eq!(status, 400);
    // A correct check: 4 x 4 texels of 0.5 are the program's.
    let grey: Vec<u8> = (0..16).flat_map(|_| [0.5f32, 0.5, 0.5, 1.0]).flat_map(f32::to_le_bytes).collect();
    let (status, body) = request(a, "POST", "/api/check?path=sub/a.ptn&width=4&height=4", &grey);
    assert_eq!(status, 200);
    let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(v["pass"], true, "{v}");
    // A program under the root cannot read outside it through its `// bind:` lines.
    let sneaky = format!(
        "// bind: img={}\ntexture s(img: texture2d) -> color {{ vec3(0.5) }}\n",
        outside.join("secret.ptn").display()
    );
    std::fs::write(root.join("sneaky.ptn"), sneaky).unwrap();
    let (status, body) = request(a, "GET", "/api/program?path=sneaky.ptn", b"");
    let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(
        (status, &v["ok"], &v["codes"][0]),
        (200, &serde_json::json!(false), &serde_json::json!("E1002")),
        "{v}"
    );
    let (status, _) = request(a, "GET", "/api/texels?path=sneaky.ptn&name=img", b"");
    assert!((400..500).contains(&status), "texels of a file outside: {status}");
    // Nothing outside changed.
    assert_eq!(std::fs::read_to_string(outside.join("secret.ptn")).unwrap(), "texture s() -> float { 1.0 }\n");
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_dir_all(&outside);
}

#[test]
fn a_second_client_is_served_while_a_render_runs() {
    let root = temp_root("busy");
    // Slow on purpose: a long loop per pixel, at the largest size.
    let slow = "texture slow() -> float {\n    var s = 0.0;\n    for i in 0..4000 {\n        s += sin(uv.x * float(i));\n    }\n    s\n}\n";
    std::fs::write(root.join("slow.ptn"), slow).unwrap();
    let server = start(&root);
    let addr = server.addr.clone();
    let busy =
        std::thread::spawn(move || request(&addr, "GET", "/api/render?path=slow.ptn&width=1024&height=1024", b""));
    std::thread::sleep(Duration::from_millis(300));
    let started = Instant::now();
    let (status, _) = request(&server.addr, "GET", "/api/programs", b"");
    let waited = started.elapsed();
    assert_eq!(status, 200);
    assert!(waited < Duration::from_secs(5), "the index took {waited:?} while a render ran");
    drop(server);
    let _ = busy.join();
    let _ = std::fs::remove_dir_all(&root);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

#[test]
fn the_page_works_in_chromium() {
    if !patina_tests::browser_available() {
        return;
    }
    let root = temp_root("page");
    copy_dir(&repo().join("examples"), &root);
    std::fs::copy(repo().join("examples/marble.ptn"), root.join("edit.ptn")).unwrap();
    let server = start(&root);
    let edits = std::env::var("PATINA_SERVE_EDITS").unwrap_or_else(|_| "5".into());
    let mut cmd = Command::new("node");
    cmd.arg(repo().join("web/test/serve.mjs")).arg(format!("http://{}", server.addr)).arg(&root).arg(&edits);
    cmd.env("PATINA_SERVER_PID", server.child.id().to_string());
    if let Ok(shot) = std::env::var("PATINA_SERVE_SCREENSHOT") {
        cmd.arg(shot);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "the page test failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    assert!(r["pageErrors"].is_null(), "errors on the page: {}", r["pageErrors"]);
    // The index lists every example.
    let indexed: Vec<&str> = r["indexed"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
    for e in std::fs::read_dir(repo().join("examples")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        if name.ends_with(".ptn") {
            assert!(indexed.contains(&name.as_str()), "{name} is not in the index");
        }
    }
    assert_eq!(r["cards"].as_u64().unwrap() as usize, indexed.len());
    // Marble renders and agrees with the interpreter on this GPU; a shader off by half a pixel does not.
    assert_eq!(r["marble"]["nonzero"], true);
    assert_eq!(r["marble"]["check"]["pass"], true, "{}", r["marble"]);
    assert_eq!(r["marble"]["check"]["stable"], 128 * 128);
    assert_eq!(r["marble"]["wrong"]["pass"], false, "{}", r["marble"]);
    // The slider changed the image and the arguments.
    assert_eq!(r["slider"]["changed"], true);
    assert!(r["slider"]["set"].as_str().unwrap().contains("--set scale=9"), "{}", r["slider"]);
    assert_eq!(r["sliderCheck"], true, "the check after moving the slider");
    assert_eq!(r["slider"]["pickers"], serde_json::json!(["base", "vein"]), "colour pickers for marble's colours");
    // An uploaded image is bound, changes the image, and the check still agrees.
    assert_eq!(r["upload"]["changed"], true, "{}", r["upload"]);
    assert_eq!(r["upload"]["pass"], true, "{}", r["upload"]);
    // A material shows in its scene.
    assert_eq!(r["material"]["shown"], "metal_bricks_scene");
    assert_eq!(r["material"]["errors"].as_array().unwrap().len(), 0);
    assert_eq!(r["material"]["nonzero"], true);
    assert_eq!(r["shapeChanged"], true, "choosing the plane redraws");
    assert_eq!(r["orbitChanged"], true, "dragging orbits the camera");
    assert_eq!(r["sceneCheck"]["pass"], true, "{}", r["sceneCheck"]);
    // Saves reach the page within 2 seconds; a syntax error shows its code and keeps the image; a fix recovers.
    let mut reloads: Vec<u64> = r["reloadMs"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    reloads.sort_unstable();
    assert!(reloads.iter().all(|ms| *ms < 2000), "reloads took {reloads:?} ms");
    assert!(r["stale"].is_null(), "edits whose new default did not reach the pixels: {}", r["stale"]);
    eprintln!(
        "save to new pixels: median {} ms over {} edits (max {} ms)",
        reloads[reloads.len() / 2],
        reloads.len(),
        reloads[reloads.len() - 1]
    );
    assert_eq!(r["broken"]["errors"][0], "E0003", "{}", r["broken"]);
    assert!(r["broken"]["shown"].as_str().unwrap().contains("error[E0003]"));
    assert_eq!(r["broken"]["kept"], true);
    assert_eq!(r["fixed"]["errors"].as_array().unwrap().len(), 0);
    // Without WebGPU the page shows the server's CPU renders, and they follow the controls.
    assert_eq!(r["fallback"]["device"], false, "{}", r["fallback"]);
    assert_eq!(r["fallback"]["width"], 256, "{}", r["fallback"]);
    assert_eq!(r["fallback"]["src"], true, "{}", r["fallback"]);
    let mut frames: Vec<f64> =
        r["fallback"]["frameMs"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    frames.sort_by(f64::total_cmp);
    eprintln!(
        "server memory: {} kB resident, {} kB with ten pages open",
        r["memoryKb"]["before"], r["memoryKb"]["tenPages"]
    );
    eprintln!("CPU-render fallback: median frame {:.0} ms at 256 x 256", frames[frames.len() / 2]);
    drop(server);
    let _ = std::fs::remove_dir_all(&root);
}
