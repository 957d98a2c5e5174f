//! A generator of random well-typed Patina programs, seeded and reproducible,
//! and a line-based minimiser, for differential testing (`tests/random.rs`).
//!
//! A program is a struct, constants, helper functions and one `texture` entry
//! point with parameters. Expressions are built by type, to a depth limit,
//! from literals (extreme ones included), built-in inputs, parameters,
//! locals, constants, arithmetic, comparisons, swizzles, constructors,
//! conversions, matrices, arrays, struct fields, intrinsics, calls into the
//! standard library and the helpers, and derivatives (only where control
//! flow is uniform: the entry point's first statements). Statements are one
//! per line, so the minimiser can delete lines.

/// A small, fast, reproducible pseudo-random source (xorshift64*).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A number in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    pub fn chance(&mut self, percent: usize) -> bool {
        self.below(100) < percent
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// The value types the generator uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ty {
    Float,
    Int,
    Uint,
    Bool,
    Vec(u8),
    IVec(u8),
    Mat(u8),
    Arr,
    Struct,
}

impl Ty {
    fn name(self) -> String {
        match self {
            Ty::Float => "float".into(),
            Ty::Int => "int".into(),
            Ty::Uint => "uint".into(),
            Ty::Bool => "bool".into(),
            Ty::Vec(n) => format!("vec{n}"),
            Ty::IVec(n) => format!("ivec{n}"),
            Ty::Mat(n) => format!("mat{n}"),
            Ty::Arr => format!("[float; {ARR}]"),
            Ty::Struct => "S".into(),
        }
    }
}

/// The length of the generated array type.
const ARR: usize = 4;
/// Floats that exercise rounding, signed zero, tiny and huge magnitudes.
const FLOATS: &[&str] =
    &["0.0", "-0.0", "1.0", "0.5", "-2.5", "3.75", "1e-30", "1e30", "-1e20", "0.1", "6.2831855", "1e-7"];
const INTS: &[&str] = &["0", "1", "-1", "7", "-13", "255", "2147483647", "-2147483647", "31", "32"];
const UINTS: &[&str] = &["0u", "1u", "7u", "4294967295u", "65535u", "31u", "2654435761u"];

/// The generator's state while one function is written.
#[derive(Debug)]
struct Scope {
    /// Locals visible now, with their types and whether they are `var`s.
    locals: Vec<(String, Ty, bool)>,
    /// Derivatives may be taken: the entry point's uniform prefix.
    uniform: bool,
    /// The function reads the built-in inputs (the entry point does).
    inputs: bool,
    /// Parameters: name and type.
    params: Vec<(String, Ty)>,
    next: usize,
}

/// Writes one random program.
#[derive(Debug)]
pub struct Gen {
    rng: Rng,
    /// Helper functions already written: name, parameter types, result type.
    helpers: Vec<(String, Vec<Ty>, Ty)>,
}

impl Gen {
    pub fn new(seed: u64) -> Gen {
        Gen { rng: Rng::new(seed), helpers: Vec::new() }
    }

    /// A whole program.
    pub fn program(&mut self) -> String {
        let mut out = String::from("use noise::{perlin, fbm};\nuse hash::{pcg};\nuse math::*;\n\n");
        out.push_str("struct S {\n    a: float,\n    b: vec3,\n    k: int,\n}\n\n");
        out.push_str("const C2: vec2 = vec2(1.5, -0.25);\nconst CI: ivec2 = ivec2(3, -4);\n");
        out.push_str("const CF = 0.75;\nconst T: [float; 4] = [0.5, -1.0, 2.0, 0.125];\n\n");
        let helpers = 1 + self.rng.below(3);
        for k in 0..helpers {
            out.push_str(&self.helper(k));
        }
        out.push_str(&self.entry());
        out
    }

    fn helper(&mut self, k: usize) -> String {
        let name = format!("h{k}");
        let ret = self.value_ty();
        let n = 1 + self.rng.below(3);
        let params: Vec<(String, Ty)> = (0..n).map(|i| (format!("a{i}"), self.value_ty())).collect();
        let mut scope = Scope { locals: Vec::new(), uniform: false, inputs: false, params: params.clone(), next: 0 };
        let mut body = String::new();
        let stmts = 1 + self.rng.below(5);
        for _ in 0..stmts {
            body.push_str(&self.stmt(&mut scope, 1));
        }
        let value = self.expr(&mut scope, ret, 3);
        let sig: Vec<String> = params.iter().map(|(n, t)| format!("{n}: {}", t.name())).collect();
        self.helpers.push((name.clone(), params.iter().map(|p| p.1).collect(), ret));
        format!("fn {name}({}) -> {} {{\n{body}    return {value};\n}}\n\n", sig.join(", "), ret.name())
    }

    fn entry(&mut self) -> String {
        let params = vec![("p0".to_string(), Ty::Float), ("p1".to_string(), Ty::Vec(3)), ("p2".to_string(), Ty::Int)];
        let mut scope = Scope { locals: Vec::new(), uniform: true, inputs: true, params, next: 0 };
        let mut body = String::new();
        // Derivatives first, while control flow is uniform.
        for _ in 0..self.rng.below(3) {
            let name = format!("d{}", scope.next);
            scope.next += 1;
            let e = self.expr(&mut scope, Ty::Float, 2);
            let d = self.rng.pick(&["dx", "dy", "fwidth"]);
            body.push_str(&format!("    let {name} = {d}({e});\n"));
            scope.locals.push((name, Ty::Float, false));
        }
        scope.uniform = false;
        for _ in 0..2 + self.rng.below(8) {
            body.push_str(&self.stmt(&mut scope, 1));
        }
        let value = self.expr(&mut scope, Ty::Vec(4), 3);
        format!(
            "texture t(p0: float = 0.5 in 0.0..1.0, p1: vec3 = vec3(0.25, 0.5, 0.75), p2: int = 3 in 0..8) -> vec4 {{\n\
             {body}    {value}\n}}\n"
        )
    }

    fn value_ty(&mut self) -> Ty {
        *self.rng.pick(&[
            Ty::Float,
            Ty::Float,
            Ty::Int,
            Ty::Uint,
            Ty::Bool,
            Ty::Vec(2),
            Ty::Vec(3),
            Ty::Vec(4),
            Ty::IVec(2),
            Ty::Mat(2),
            Ty::Arr,
            Ty::Struct,
        ])
    }

    fn stmt(&mut self, s: &mut Scope, depth: usize) -> String {
        let pad = "    ".repeat(depth);
        let vars: Vec<(String, Ty)> = s.locals.iter().filter(|l| l.2).map(|l| (l.0.clone(), l.1)).collect();
        match self.rng.below(10) {
            0..=3 => {
                let ty = self.value_ty();
                let name = format!("l{}", s.next);
                s.next += 1;
                let e = self.expr(s, ty, 3);
                let mutable = self.rng.chance(40);
                let kw = if mutable { "var" } else { "let" };
                s.locals.push((name.clone(), ty, mutable));
                format!("{pad}{kw} {name}: {} = {e};\n", ty.name())
            }
            4 | 5 if !vars.is_empty() => {
                let (name, ty) = self.rng.pick(&vars).clone();
                let place = match ty {
                    Ty::Arr => format!("{name}[{}]", self.index(s)),
                    Ty::Struct if self.rng.chance(50) => format!("{name}.a"),
                    Ty::Vec(_) if self.rng.chance(30) => format!("{name}.x"),
                    _ => name.clone(),
                };
                let pty = match ty {
                    Ty::Arr => Ty::Float,
                    Ty::Struct if place.ends_with(".a") => Ty::Float,
                    Ty::Vec(_) if place.ends_with(".x") => Ty::Float,
                    t => t,
                };
                let e = self.expr(s, pty, 3);
                let op =
                    if matches!(pty, Ty::Float | Ty::Vec(_) | Ty::Int) && self.rng.chance(30) { "+=" } else { "=" };
                format!("{pad}{place} {op} {e};\n")
            }
            6 if depth < 3 && !vars.is_empty() => {
                let c = self.expr(s, Ty::Bool, 2);
                let then = self.assign_block(s, &vars, depth + 1);
                let els = if self.rng.chance(50) {
                    format!(" else {{\n{}{pad}}}", self.assign_block(s, &vars, depth + 1))
                } else {
                    String::new()
                };
                format!("{pad}if {c} {{\n{then}{pad}}}{els}\n")
            }
            7 if depth < 3 && !vars.is_empty() => {
                let i = format!("i{}", s.next);
                s.next += 1;
                let n = 1 + self.rng.below(5);
                s.locals.push((i.clone(), Ty::Int, false));
                let body = self.assign_block(s, &vars, depth + 1);
                s.locals.retain(|l| l.0 != i);
                let brk = if self.rng.chance(20) {
                    format!("{pad}    if {i} == 2 {{\n{pad}        break;\n{pad}    }}\n")
                } else {
                    String::new()
                };
                format!("{pad}for {i} in 0..{n} {{\n{brk}{body}{pad}}}\n")
            }
            _ => {
                let name = format!("l{}", s.next);
                s.next += 1;
                let e = self.expr(s, Ty::Float, 4);
                s.locals.push((name.clone(), Ty::Float, false));
                format!("{pad}let {name} = {e};\n")
            }
        }
    }

    /// One or two assignments to existing `var`s, for the inside of an `if` or loop.
    fn assign_block(&mut self, s: &mut Scope, vars: &[(String, Ty)], depth: usize) -> String {
        let pad = "    ".repeat(depth);
        let mut out = String::new();
        for _ in 0..1 + self.rng.below(2) {
            let (name, ty) = self.rng.pick(vars).clone();
            let (place, pty) = match ty {
                Ty::Arr => (format!("{name}[{}]", self.index(s)), Ty::Float),
                Ty::Struct => (format!("{name}.b"), Ty::Vec(3)),
                t => (name, t),
            };
            let e = self.expr(s, pty, 2);
            out.push_str(&format!("{pad}{place} = {e};\n"));
        }
        out
    }

    fn index(&mut self, s: &mut Scope) -> String {
        if self.rng.chance(50) {
            self.rng.below(ARR).to_string()
        } else {
            format!("({}) & 3", self.expr(s, Ty::Int, 1))
        }
    }

    /// Names in scope of type `ty`: locals, parameters and built-in inputs.
    fn leaves(&self, s: &Scope, ty: Ty) -> Vec<String> {
        let mut v: Vec<String> = s.locals.iter().filter(|l| l.1 == ty).map(|l| l.0.clone()).collect();
        v.extend(s.params.iter().filter(|p| p.1 == ty).map(|p| p.0.clone()));
        if s.inputs {
            match ty {
                Ty::Float => v.extend(["uv.x", "uv.y", "time", "position.z"].map(String::from)),
                Ty::Vec(2) => v.push("uv".into()),
                Ty::Vec(3) => v.extend(["position", "normal"].map(String::from)),
                _ => {}
            }
        }
        match ty {
            Ty::Vec(2) => v.push("C2".into()),
            Ty::IVec(2) => v.push("CI".into()),
            Ty::Float => v.push("CF".into()),
            Ty::Arr => v.push("T".into()),
            _ => {}
        }
        v
    }

    fn expr(&mut self, s: &mut Scope, ty: Ty, depth: usize) -> String {
        let leaves = self.leaves(s, ty);
        if depth == 0 || self.rng.chance(25) {
            if !leaves.is_empty() && self.rng.chance(60) {
                return self.rng.pick(&leaves).clone();
            }
            return self.literal(ty);
        }
        let d = depth - 1;
        match ty {
            Ty::Float => self.float_expr(s, d),
            Ty::Int => match self.rng.below(8) {
                0 => format!("int({})", self.expr(s, Ty::Float, d)),
                1 => format!(
                    "({} {} {})",
                    self.expr(s, Ty::Int, d),
                    self.rng.pick(&["+", "-", "*", "/", "%"]),
                    self.expr(s, Ty::Int, d)
                ),
                2 => format!(
                    "({} {} {})",
                    self.expr(s, Ty::Int, d),
                    self.rng.pick(&["&", "|", "^", "<<", ">>"]),
                    self.expr(s, Ty::Int, d)
                ),
                3 => format!(
                    "{}({}, {})",
                    self.rng.pick(&["min", "max"]),
                    self.expr(s, Ty::Int, d),
                    self.expr(s, Ty::Int, d)
                ),
                4 => format!("{}.y", self.expr(s, Ty::IVec(2), d)),
                5 => format!("int({})", self.expr(s, Ty::Uint, d)),
                6 => format!("abs({})", self.expr(s, Ty::Int, d)),
                _ => format!("-({})", self.expr(s, Ty::Int, d)),
            },
            Ty::Uint => match self.rng.below(5) {
                0 => format!("uint({})", self.expr(s, Ty::Float, d)),
                1 => format!("pcg({})", self.expr(s, Ty::Uint, d)),
                2 => format!(
                    "({} {} {})",
                    self.expr(s, Ty::Uint, d),
                    self.rng.pick(&["+", "-", "*", "/", "%", "&", "^", ">>"]),
                    self.expr(s, Ty::Uint, d)
                ),
                3 => format!("countOneBits({})", self.expr(s, Ty::Uint, d)),
                _ => format!("uint({})", self.expr(s, Ty::Int, d)),
            },
            Ty::Bool => match self.rng.below(5) {
                0 => format!(
                    "({} {} {})",
                    self.expr(s, Ty::Float, d),
                    self.rng.pick(&["<", "<=", ">", ">=", "==", "!="]),
                    self.expr(s, Ty::Float, d)
                ),
                1 => format!(
                    "({} {} {})",
                    self.expr(s, Ty::Bool, d),
                    self.rng.pick(&["&&", "||"]),
                    self.expr(s, Ty::Bool, d)
                ),
                2 => format!("!({})", self.expr(s, Ty::Bool, d)),
                3 => format!("({} < {})", self.expr(s, Ty::Int, d), self.expr(s, Ty::Int, d)),
                _ => format!("any({} > {})", self.expr(s, Ty::Vec(2), d), self.expr(s, Ty::Vec(2), d)),
            },
            Ty::Vec(n) => self.vec_expr(s, n, d),
            Ty::IVec(n) => match self.rng.below(3) {
                0 => format!("ivec{n}({})", self.expr(s, Ty::Vec(n), d)),
                1 => format!(
                    "({} {} {})",
                    self.expr(s, Ty::IVec(n), d),
                    self.rng.pick(&["+", "-", "*", "&"]),
                    self.expr(s, Ty::IVec(n), d)
                ),
                _ => format!("ivec{n}({})", (0..n).map(|_| self.expr(s, Ty::Int, d)).collect::<Vec<_>>().join(", ")),
            },
            Ty::Mat(n) => match self.rng.below(3) {
                0 => format!("mat{n}({})", (0..n).map(|_| self.expr(s, Ty::Vec(n), d)).collect::<Vec<_>>().join(", ")),
                1 => format!("({} * {})", self.expr(s, Ty::Mat(n), d), self.expr(s, Ty::Mat(n), d)),
                _ => format!("transpose({})", self.expr(s, Ty::Mat(n), d)),
            },
            Ty::Arr => format!("[{}]", (0..ARR).map(|_| self.expr(s, Ty::Float, d)).collect::<Vec<_>>().join(", ")),
            Ty::Struct => format!(
                "S(a = {}, b = {}, k = {})",
                self.expr(s, Ty::Float, d),
                self.expr(s, Ty::Vec(3), d),
                self.expr(s, Ty::Int, d)
            ),
        }
    }

    fn float_expr(&mut self, s: &mut Scope, d: usize) -> String {
        let f = |g: &mut Gen, s: &mut Scope| g.expr(s, Ty::Float, d);
        match self.rng.below(22) {
            0..=3 => format!("({} {} {})", f(self, s), self.rng.pick(&["+", "-", "*", "/", "%"]), f(self, s)),
            4 => {
                let fun = self
                    .rng
                    .pick(&["sin", "cos", "abs", "floor", "ceil", "fract", "trunc", "round", "exp2", "tanh", "sign"]);
                format!("{fun}({})", f(self, s))
            }
            5 => format!("{}(abs({}))", self.rng.pick(&["sqrt", "log2", "inverseSqrt"]), f(self, s)),
            6 => format!("pow(abs({}), {})", f(self, s), f(self, s)),
            7 => format!("atan2({}, {})", f(self, s), f(self, s)),
            8 => format!("mix({}, {}, {})", f(self, s), f(self, s), f(self, s)),
            9 => format!("clamp({}, {}, {})", f(self, s), f(self, s), f(self, s)),
            10 => format!("smoothstep({}, {}, {})", f(self, s), f(self, s), f(self, s)),
            11 => format!("step({}, {})", f(self, s), f(self, s)),
            12 => format!("float({})", self.expr(s, Ty::Int, d)),
            13 => format!("dot({}, {})", self.expr(s, Ty::Vec(3), d), self.expr(s, Ty::Vec(3), d)),
            14 => format!("length({})", self.expr(s, Ty::Vec(2), d)),
            15 => format!("{}.{}", self.expr(s, Ty::Vec(4), d), self.rng.pick(&["x", "y", "z", "w"])),
            16 => format!("select({}, {}, {})", f(self, s), f(self, s), self.expr(s, Ty::Bool, d)),
            17 => format!("{}[{}]", self.expr(s, Ty::Arr, d), self.index(s)),
            18 => format!("{}.a", self.expr(s, Ty::Struct, d)),
            19 => format!("perlin({})", self.expr(s, Ty::Vec(2), d)),
            20 => format!("fbm({}, octaves = {})", self.expr(s, Ty::Vec(2), d), 1 + self.rng.below(4)),
            _ => self.call(s, Ty::Float, d),
        }
    }

    fn vec_expr(&mut self, s: &mut Scope, n: u8, d: usize) -> String {
        let v = |g: &mut Gen, s: &mut Scope| g.expr(s, Ty::Vec(n), d);
        match self.rng.below(11) {
            0 => format!("vec{n}({})", (0..n).map(|_| self.expr(s, Ty::Float, d)).collect::<Vec<_>>().join(", ")),
            1 => format!("vec{n}({})", self.expr(s, Ty::Float, d)),
            2 if n > 2 => format!("vec{n}({}, {})", self.expr(s, Ty::Vec(n - 1), d), self.expr(s, Ty::Float, d)),
            3 => format!("({} {} {})", v(self, s), self.rng.pick(&["+", "-", "*", "/"]), v(self, s)),
            4 => format!("({} * {})", v(self, s), self.expr(s, Ty::Float, d)),
            5 => format!("{}({})", self.rng.pick(&["abs", "fract", "floor", "sin", "normalize"]), v(self, s)),
            6 => format!("mix({}, {}, {})", v(self, s), v(self, s), self.expr(s, Ty::Float, d)),
            7 => format!("clamp({}, 0.0, 1.0)", v(self, s)),
            8 => {
                let sw = ["xyzw", "yxwz", "zzxy", "wyxx"];
                let pattern: String = self.rng.pick(&sw).chars().take(n as usize).collect();
                format!("{}.{pattern}", self.expr(s, Ty::Vec(4), d))
            }
            9 if n == 2 => format!("({} * {})", self.expr(s, Ty::Mat(2), d), v(self, s)),
            9 if n == 3 => format!("{}.b", self.expr(s, Ty::Struct, d)),
            10 => format!("vec{n}({})", self.expr(s, Ty::IVec(n), d)),
            _ => self.call(s, Ty::Vec(n), d),
        }
    }

    /// A call of a helper that returns `ty`, or a literal when none does.
    fn call(&mut self, s: &mut Scope, ty: Ty, d: usize) -> String {
        let fitting: Vec<(String, Vec<Ty>)> =
            self.helpers.iter().filter(|h| h.2 == ty).map(|h| (h.0.clone(), h.1.clone())).collect();
        if fitting.is_empty() {
            return self.literal(ty);
        }
        let (name, params) = self.rng.pick(&fitting).clone();
        let args: Vec<String> = params.iter().map(|t| self.expr(s, *t, d.min(1))).collect();
        format!("{name}({})", args.join(", "))
    }

    fn literal(&mut self, ty: Ty) -> String {
        match ty {
            Ty::Float => self.rng.pick(FLOATS).to_string(),
            Ty::Int => self.rng.pick(INTS).to_string(),
            Ty::Uint => self.rng.pick(UINTS).to_string(),
            Ty::Bool => self.rng.pick(&["true", "false"]).to_string(),
            Ty::Vec(n) => {
                format!("vec{n}({})", (0..n).map(|_| self.rng.pick(FLOATS).to_string()).collect::<Vec<_>>().join(", "))
            }
            Ty::IVec(n) => {
                format!("ivec{n}({})", (0..n).map(|_| self.rng.pick(INTS).to_string()).collect::<Vec<_>>().join(", "))
            }
            Ty::Mat(n) => {
                format!("mat{n}({})", (0..n).map(|_| self.literal(Ty::Vec(n))).collect::<Vec<_>>().join(", "))
            }
            Ty::Arr => {
                format!("[{}]", (0..ARR).map(|_| self.rng.pick(FLOATS).to_string()).collect::<Vec<_>>().join(", "))
            }
            Ty::Struct => "S(a = 1.0, b = vec3(0.5), k = 2)".to_string(),
        }
    }
}

/// Deletes lines of `source` while `fails` still holds, until no single
/// line can go: the smallest program (in lines) that still shows the failure.
pub fn minimise(source: &str, fails: &mut dyn FnMut(&str) -> bool) -> String {
    let mut lines: Vec<String> = source.lines().map(String::from).collect();
    loop {
        let mut changed = false;
        let mut i = 0;
        while i < lines.len() {
            let mut candidate = lines.clone();
            candidate.remove(i);
            let text = candidate.join("\n") + "\n";
            if fails(&text) {
                lines = candidate;
                changed = true;
            } else {
                i += 1;
            }
        }
        if !changed {
            return lines.join("\n") + "\n";
        }
    }
}
