//! Helpers for the workspace tests: loading the case corpus and rendering a
//! case's result the way a user sees it.

pub mod gen;

use patina_compiler::{Compilation, ModuleLoader};
use std::path::{Path, PathBuf};

/// Loads user modules from the directory of the case being checked.
#[derive(Debug)]
pub struct DirLoader(pub PathBuf);

impl ModuleLoader for DirLoader {
    fn load(&mut self, name: &str) -> Result<Option<(String, String)>, String> {
        // Modules shared by several cases live in `cases/modules`.
        for dir in [self.0.clone(), cases_dir().join("modules")] {
            let path = dir.join(format!("{name}.ptn"));
            match std::fs::read_to_string(&path) {
                Ok(text) => return Ok(Some((format!("{name}.ptn"), text))),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(e.to_string()),
            }
        }
        Ok(None)
    }
}

/// The root of the case corpus.
pub fn cases_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases")
}

/// Every `.ptn` file directly in `dir`, sorted by name.
pub fn ptn_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "ptn")).collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// Checks one case file, with its directory as the place for user modules.
pub fn check_file(path: &Path) -> (String, Compilation) {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let c = patina_compiler::check(&name, &text, &mut DirLoader(dir));
    (text, c)
}

/// The codes a case says it expects, from `// expect: E0200 W0001` lines.
pub fn expected_codes(source: &str) -> Vec<String> {
    let mut codes: Vec<String> = source
        .lines()
        .filter_map(|l| l.trim().strip_prefix("// expect:"))
        .filter(|rest| !rest.trim_start().starts_with("at("))
        .flat_map(|rest| rest.split_whitespace().map(str::to_string))
        .collect();
    codes.sort();
    codes.dedup();
    codes
}

/// The codes a compilation reported, sorted and deduplicated.
pub fn reported_codes(c: &Compilation) -> Vec<String> {
    let mut codes: Vec<String> = c.diagnostics.iter().map(|d| d.code.as_str().to_string()).collect();
    codes.sort();
    codes.dedup();
    codes
}

/// A case's snapshot: the source, then what the user sees, then the typed IR of a clean program.
pub fn snapshot_text(source: &str, c: &Compilation) -> String {
    let mut out = String::new();
    out.push_str("SOURCE:\n");
    out.push_str(source);
    if !source.ends_with('\n') {
        out.push('\n');
    }
    out.push_str("\nDIAGNOSTICS:\n");
    let rendered = c.render();
    out.push_str(if rendered.is_empty() { "(none)\n" } else { &rendered });
    if !c.has_errors() {
        out.push_str("\nTIR:\n");
        out.push_str(&patina_compiler::print::module_to_string(&c.module, Some("main")));
    }
    out
}

/// Parses `src` as an expression and prints it fully parenthesised, or
/// `error` if it does not parse.
pub fn parenthesise(src: &str) -> String {
    use patina_compiler::ast::{Expr, ExprKind, Item, StmtKind};
    fn show(e: &Expr) -> String {
        match &e.kind {
            ExprKind::Int(s) | ExprKind::Float(s) | ExprKind::Color(s) => s.clone(),
            ExprKind::Bool(b) => b.to_string(),
            ExprKind::Path(p) => p.to_text(),
            ExprKind::Unary(op, a) => format!("({}{})", op.symbol(), show(a)),
            ExprKind::Binary(op, a, b) => format!("({} {} {})", show(a), op.symbol(), show(b)),
            ExprKind::Call { callee, args } => {
                let args: Vec<String> = args
                    .iter()
                    .map(|a| match &a.name {
                        Some(n) => format!("{} = {}", n.name, show(&a.value)),
                        None => show(&a.value),
                    })
                    .collect();
                format!("{}({})", callee.to_text(), args.join(", "))
            }
            ExprKind::Field(b, f) => format!("{}.{}", show(b), f.name),
            ExprKind::Index(b, i) => format!("{}[{}]", show(b), show(i)),
            ExprKind::Array(items) => format!("[{}]", items.iter().map(show).collect::<Vec<_>>().join(", ")),
            ExprKind::Paren(inner) => show(inner),
            ExprKind::If { cond, then, else_ } => {
                let t = then.tail.as_ref().map_or(String::new(), |t| show(t));
                let e = else_.as_ref().map_or(String::new(), |e| format!(" else {}", show(e)));
                format!("if {} {{ {t} }}{e}", show(cond))
            }
            ExprKind::Block(b) => format!("{{ {} }}", b.tail.as_ref().map_or(String::new(), |t| show(t))),
            ExprKind::Error => "error".to_string(),
        }
    }
    let program = format!("fn f() -> float {{ let x = {src}; x }}");
    let mut diags = Vec::new();
    let ast = patina_compiler::parser::parse(patina_compiler::span::FileId(0), &program, &mut diags);
    if !diags.is_empty() {
        return "error".to_string();
    }
    for item in &ast.items {
        if let Item::Fn(f) = item {
            if let Some(StmtKind::Let { value: Some(v), .. }) = f.body.block().0.stmts.first().map(|s| &s.kind) {
                return show(v);
            }
        }
    }
    "error".to_string()
}

/// A value expectation: `// expect: at(U, V) = A, B, C +- TOL`.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    pub at: [f32; 3],
    pub value: Vec<f32>,
    pub tolerance: f32,
    pub line: String,
}

/// The value expectations a case states.
pub fn expectations(source: &str) -> Result<Vec<Expectation>, String> {
    let mut out = Vec::new();
    for line in source.lines() {
        let Some(rest) = line.trim().strip_prefix("// expect:").map(str::trim) else { continue };
        let Some(rest) = rest.strip_prefix("at(") else { continue };
        let bad = || format!("malformed expectation: {line}");
        let (coords, rest) = rest.split_once(')').ok_or_else(bad)?;
        let at: Vec<f32> =
            coords.split(',').map(|c| c.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|_| bad())?;
        let rest = rest.trim().strip_prefix('=').ok_or_else(bad)?;
        let (value, tolerance) = match rest.split_once("+-") {
            Some((v, t)) => (v, t.trim().parse::<f32>().map_err(|_| bad())?),
            None => (rest, 0.0),
        };
        let value: Vec<f32> =
            value.split(',').map(|c| c.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|_| bad())?;
        let at = match at.as_slice() {
            [u, v] => [*u, *v, 0.0],
            [u, v, w] => [*u, *v, *w],
            _ => return Err(bad()),
        };
        out.push(Expectation { at, value, tolerance, line: line.trim().to_string() });
    }
    Ok(out)
}

/// Runs an external validator, failing with an install hint when it is missing.
pub fn tool(name: &str, args: &[&str], package: &str) -> Result<(), String> {
    match std::process::Command::new(name).args(args).output() {
        Ok(out) if out.status.success() => Ok(()),
        Ok(out) => Err(format!(
            "{name} rejected it:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )),
        Err(e) => {
            panic!("{name} is needed by the test suite ({e}); install the Debian package `{package}` (.ci/run does)")
        }
    }
}

/// One line of the agreement snapshots (`gpu_agreement.snap`,
/// `browser_agreement.snap`): the worst error over bound, rounded to its order
/// of magnitude (it depends on the driver), and the interpreter's bound
/// statistics and unstable and unspecified shares (exact).
pub fn verdict_line(v: &patina_runtime::Verdict) -> String {
    let total = (v.stable + v.unstable + v.unspecified).max(1) as f64;
    let share = |n: u64| if n == 0 { "0".to_string() } else { format!("{:.1}%", n as f64 * 100.0 / total) };
    let worst = v.worst.as_ref().map_or(0.0, patina_runtime::Judged::ratio);
    let worst = if worst == 0.0 {
        "0 (identical)".to_string()
    } else if !worst.is_finite() {
        "infinite (an exact value differs)".to_string()
    } else {
        format!("< 1e{}", worst.log10().floor() as i32 + 1)
    };
    format!(
        "error/bound {worst}; bound median {:.1e}, p99 {:.1e}; unstable {}, unspecified {}",
        v.median_bound,
        v.p99_bound,
        share(v.unstable),
        share(v.unspecified)
    )
}

/// Whether Chromium, node and playwright-core (in `web/node_modules`) are there
/// for the browser tests; `PATINA_REQUIRE_GPU=1` makes their absence a failure.
pub fn browser_available() -> bool {
    use std::process::Command;
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let chromium = std::env::var("PATINA_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let missing: Vec<&str> = [
        (!Path::new(&chromium).exists()).then_some("chromium (Debian package `chromium`)"),
        Command::new("node").arg("--version").output().is_err().then_some("node (Debian package `nodejs`)"),
        (!repo.join("web/node_modules/playwright-core").exists()).then_some("playwright-core (`npm ci --prefix web`)"),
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
