//! Checks over the finished IR: no function may call itself, directly or
//! through others, since GPUs have no call stack.

use super::Checker;
use crate::arena::Handle;
use crate::diagnostic::{Code, Diagnostic};
use crate::tir::FunctionId;

/// Every call a function makes, with the span of the call.
pub(crate) fn calls(func: &crate::tir::Function) -> Vec<(FunctionId, crate::span::Span)> {
    func.calls().map(|(f, at)| (f, func.exprs.span(at))).collect()
}

impl Checker {
    pub(crate) fn check_recursion(&mut self) {
        let n = self.tir.functions.len();
        let graph: Vec<Vec<(FunctionId, crate::span::Span)>> =
            self.tir.functions.iter().map(|(_, f)| calls(f)).collect();
        // Iterative depth-first search; a back edge closes a cycle.
        #[derive(Clone, Copy, PartialEq)]
        enum Mark {
            New,
            Active,
            Done,
        }
        let mut mark = vec![Mark::New; n];
        let mut reported = vec![false; n];
        for root in 0..n {
            if mark[root] != Mark::New {
                continue;
            }
            let mut stack: Vec<(usize, usize)> = vec![(root, 0)];
            mark[root] = Mark::Active;
            while let Some(&mut (f, ref mut next)) = stack.last_mut() {
                if *next < graph[f].len() {
                    let (callee, span) = graph[f][*next];
                    *next += 1;
                    let c = callee.index();
                    match mark[c] {
                        Mark::New => {
                            mark[c] = Mark::Active;
                            stack.push((c, 0));
                        }
                        Mark::Active => {
                            if !reported[c] {
                                reported[c] = true;
                                let pos = stack.iter().position(|(g, _)| *g == c).unwrap_or(0);
                                let cycle: Vec<String> = stack[pos..]
                                    .iter()
                                    .map(|(g, _)| self.tir.functions[Handle::from_index(*g)].name.clone())
                                    .collect();
                                let caller = &self.tir.functions[Handle::from_index(f)];
                                let file = caller.file;
                                let name = self.tir.functions[callee].name.clone();
                                let mut d = Diagnostic::new(
                                    Code::Recursion,
                                    file,
                                    span,
                                    format!("`{name}` is called recursively"),
                                )
                                .with_label("this call closes a cycle");
                                if cycle.len() > 1 {
                                    d = d.with_note(format!("the cycle is {} -> {}", cycle.join(" -> "), name));
                                }
                                d = d.with_note("shaders cannot recurse; rewrite it as a bounded loop");
                                self.error(d);
                            }
                        }
                        Mark::Done => {}
                    }
                } else {
                    mark[f] = Mark::Done;
                    stack.pop();
                }
            }
        }
    }
}
