//! Opt-in timers that say where a step's time goes: per tape op (forward and backward), per GEMM
//! shape, and per named scope (e.g. the optimiser step).
//!
//! Off by default; when off, each hook costs one relaxed atomic load. [`enable`] turns them on
//! for the whole process; [`take`] returns what was recorded since the last `take` and resets it.
//!
//! What is measured:
//! * **forward** time of an op is the wall time on its thread between the previous node pushed on
//!   the same tape and this one. It therefore includes the glue code the caller ran between the
//!   two ops (index building, small host-side maths); leaves (parameters, inputs) are a row of
//!   their own, `leaf`.
//! * **backward** time of an op is the wall time of its backward rule, gradient accumulation into
//!   its parents included.
//! * **GEMM** rows are the time inside every [`crate::gemm`] product, keyed by shape `m × k × n` and
//!   by whether A and B are transposed views (row stride 1). They overlap the op rows (a linear
//!   layer's time contains its GEMM), so the op rows add up to the step and the GEMM rows say how
//!   much of that is products.
//!
//! Times are summed over threads: with two samples trained in parallel on two threads, the sum is
//! about twice the wall time.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Instant;

static ENABLED: AtomicBool = AtomicBool::new(false);
static RECORD: Mutex<Option<Record>> = Mutex::new(None);

/// Which pass a timed op row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Phase {
    /// Computing the op's value.
    Forward,
    /// Running its backward rule.
    Backward,
    /// A named scope ([`scope`]).
    Scope,
}

/// One GEMM shape: `A [m, k] · B [k, n]`, with A / B given as transposed views.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct GemmShape {
    /// Rows of A and C.
    pub m: usize,
    /// Depth.
    pub k: usize,
    /// Columns of B and C.
    pub n: usize,
    /// A is a transposed (column-major) view.
    pub ta: bool,
    /// B is a transposed (column-major) view.
    pub tb: bool,
}

/// Calls and total time of one row.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// How many times it ran.
    pub calls: u64,
    /// Total seconds, summed over threads.
    pub seconds: f64,
}

impl Timing {
    fn add(&mut self, seconds: f64) {
        self.calls += 1;
        self.seconds += seconds;
    }
}

/// Everything recorded between two [`take`] calls.
#[derive(Clone, Debug, Default)]
pub struct Record {
    /// Per (phase, op name).
    pub ops: HashMap<(Phase, &'static str), Timing>,
    /// Per GEMM shape.
    pub gemm: HashMap<GemmShape, Timing>,
}

impl Record {
    /// Rows of one phase, slowest first.
    pub fn ops_sorted(&self, phase: Phase) -> Vec<(&'static str, Timing)> {
        let mut v: Vec<_> = self
            .ops
            .iter()
            .filter(|((p, _), _)| *p == phase)
            .map(|((_, name), t)| (*name, *t))
            .collect();
        v.sort_by(|a, b| b.1.seconds.total_cmp(&a.1.seconds).then(a.0.cmp(b.0)));
        v
    }

    /// GEMM shapes, slowest first.
    pub fn gemm_sorted(&self) -> Vec<(GemmShape, Timing)> {
        let mut v: Vec<_> = self.gemm.iter().map(|(s, t)| (*s, *t)).collect();
        v.sort_by(|a, b| b.1.seconds.total_cmp(&a.1.seconds).then(a.0.cmp(&b.0)));
        v
    }

    /// Total seconds of one phase.
    pub fn phase_seconds(&self, phase: Phase) -> f64 {
        self.ops
            .iter()
            .filter(|((p, _), _)| *p == phase)
            .map(|(_, t)| t.seconds)
            .sum()
    }

    /// Total seconds inside GEMMs.
    pub fn gemm_seconds(&self) -> f64 {
        self.gemm.values().map(|t| t.seconds).sum()
    }
}

impl Record {
    /// Markdown tables of this record for `steps` steps of `wall_s` seconds each (wall time on
    /// the calling thread), GEMM rows against an FMA peak of `peak_gflops`: the parts of the step
    /// (named scopes, forward ops, backward rules, the untimed rest; time in and outside GEMMs),
    /// the slowest `top` ops of each pass and the slowest `top` GEMM shapes.
    pub fn markdown(&self, steps: usize, wall_s: f64, peak_gflops: f64, top: usize) -> String {
        use std::fmt::Write;
        let steps_f = steps.max(1) as f64;
        let total = wall_s * steps_f;
        let per = |s: f64| s / steps_f * 1e3;
        let share = |s: f64| 100.0 * s / total.max(1e-12);
        let mut o = String::new();
        let (fw, bw) = (
            self.phase_seconds(Phase::Forward),
            self.phase_seconds(Phase::Backward),
        );
        let gemm = self.gemm_seconds();
        let flops: f64 = self
            .gemm
            .iter()
            .map(|(g, t)| 2.0 * (g.m * g.k * g.n) as f64 * t.calls as f64)
            .sum();
        let _ = writeln!(o, "| part | ms per step | share of the step |");
        let _ = writeln!(o, "|---|---:|---:|");
        let _ = writeln!(o, "| step (wall) | {:.2} | 100 % |", wall_s * 1e3);
        let mut timed = 0.0;
        for (name, t) in self.ops_sorted(Phase::Scope) {
            timed += t.seconds;
            let _ = writeln!(
                o,
                "| {name} | {:.2} | {:.1} % |",
                per(t.seconds),
                share(t.seconds)
            );
        }
        let _ = writeln!(
            o,
            "| network forward (tape ops) | {:.2} | {:.1} % |",
            per(fw),
            share(fw)
        );
        let _ = writeln!(
            o,
            "| network backward (rules) | {:.2} | {:.1} % |",
            per(bw),
            share(bw)
        );
        let rest = total - fw - bw - timed;
        let _ = writeln!(
            o,
            "| untimed rest | {:.2} | {:.1} % |",
            per(rest),
            share(rest)
        );
        let gflops = if gemm > 0.0 { flops / gemm / 1e9 } else { 0.0 };
        let _ = writeln!(
            o,
            "| in GEMMs (inside the rows above) | {:.2} | {:.1} % ({gflops:.0} GFLOP/s = {:.0} % of peak) |",
            per(gemm),
            share(gemm),
            100.0 * gflops / peak_gflops.max(1e-9)
        );
        let _ = writeln!(
            o,
            "| not in GEMMs | {:.2} | {:.1} % |",
            per(total - gemm),
            share(total - gemm)
        );
        for (phase, title) in [(Phase::Forward, "forward"), (Phase::Backward, "backward")] {
            let _ = writeln!(o, "\n#### {title}, by op (slowest {top})\n");
            let _ = writeln!(
                o,
                "| op | calls per step | ms per step | share of the step |"
            );
            let _ = writeln!(o, "|---|---:|---:|---:|");
            for (name, t) in self.ops_sorted(phase).into_iter().take(top) {
                let _ = writeln!(
                    o,
                    "| {name} | {:.0} | {:.3} | {:.1} % |",
                    t.calls as f64 / steps_f,
                    per(t.seconds),
                    share(t.seconds)
                );
            }
        }
        let _ = writeln!(o, "\n#### GEMM, by shape (slowest {top})\n");
        let _ = writeln!(
            o,
            "| m × k × n | operands | calls per step | ms per step | GFLOP/s | of peak |"
        );
        let _ = writeln!(o, "|---|---|---:|---:|---:|---:|");
        for (g, t) in self.gemm_sorted().into_iter().take(top) {
            let gf = 2.0 * (g.m * g.k * g.n) as f64 * t.calls as f64 / t.seconds.max(1e-12) / 1e9;
            let _ = writeln!(
                o,
                "| {} × {} × {} | {}·{} | {:.0} | {:.3} | {gf:.0} | {:.0} % |",
                g.m,
                g.k,
                g.n,
                if g.ta { "Aᵀ" } else { "A" },
                if g.tb { "Bᵀ" } else { "B" },
                t.calls as f64 / steps_f,
                per(t.seconds),
                100.0 * gf / peak_gflops.max(1e-9)
            );
        }
        o
    }
}

/// The CPU's model name (`/proc/cpuinfo`), for the header of a timing.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// The 1-, 5- and 15-minute load averages (`/proc/loadavg`), for the header of a timing.
pub fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "n/a".into())
}

/// Turns the timers on or off for the whole process.
pub fn enable(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// Whether the timers are on.
#[inline]
pub fn is_enabled() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// What was recorded since the last call (and resets it).
pub fn take() -> Record {
    lock().take().unwrap_or_default()
}

fn lock() -> std::sync::MutexGuard<'static, Option<Record>> {
    // A panic while the lock was held leaves only timing data behind: keep using it.
    RECORD.lock().unwrap_or_else(|e| e.into_inner())
}

/// Adds `seconds` to the row of op `name` (a label, or the full type name of an op's backward
/// closure from [`op_name_of`], shortened here so that the hot path only passes a pointer).
pub(crate) fn add_op(phase: Phase, name: &'static str, seconds: f64) {
    let name = short_name(name);
    lock()
        .get_or_insert_with(Record::default)
        .ops
        .entry((phase, name))
        .or_default()
        .add(seconds);
}

pub(crate) fn add_gemm(shape: GemmShape, seconds: f64) {
    lock()
        .get_or_insert_with(Record::default)
        .gemm
        .entry(shape)
        .or_default()
        .add(seconds);
}

/// Times the rest of the enclosing block as the scope row `name` (when the timers are on).
pub fn scope(name: &'static str) -> Scope {
    Scope {
        name,
        start: is_enabled().then(Instant::now),
    }
}

/// Guard returned by [`scope`]; records on drop.
#[must_use = "the scope is timed until the guard is dropped"]
pub struct Scope {
    name: &'static str,
    start: Option<Instant>,
}

impl Drop for Scope {
    fn drop(&mut self) {
        if let Some(t) = self.start {
            add_op(Phase::Scope, self.name, t.elapsed().as_secs_f64());
        }
    }
}

/// The label of an op: the type name of its backward closure, e.g.
/// `bipose_tensor::ops::matmul::<impl bipose_tensor::graph::Var>::linear::{{closure}}`, which the
/// tables shorten to `linear` ([`add_op`]). Free to take on every push: no parsing until recorded.
pub(crate) fn op_name_of<F>() -> &'static str {
    std::any::type_name::<F>()
}

fn short_name(full: &'static str) -> &'static str {
    let mut s = full;
    while let Some(rest) = s.strip_suffix("::{{closure}}") {
        s = rest;
    }
    // The last path segment outside angle brackets.
    let mut depth = 0i32;
    let mut start = 0;
    let bytes = s.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'<' => depth += 1,
            b'>' => depth -= 1,
            b':' if depth == 0 && i + 1 < bytes.len() && bytes[i + 1] == b':' => {
                start = i + 2;
                i += 1;
            }
            _ => {}
        }
        i += 1;
    }
    let last = &s[start..];
    // Generic arguments of the function itself are not part of its name.
    last.split('<').next().unwrap_or(last)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_ops_gemms_and_scopes() {
        use crate::{Array, Graph};
        take();
        enable(true);
        let g = Graph::new();
        let x = g.variable(Array::ones(vec![16, 8]));
        let w = g.variable(Array::ones(vec![4, 8]));
        {
            let _s = scope("test scope");
            let y = x.linear(w, None).unwrap_or_else(|_| unreachable!());
            let _ = g.backward(y.sum_all());
        }
        enable(false);
        let r = take();
        assert!(r.ops.contains_key(&(Phase::Scope, "test scope")));
        assert!(
            r.ops
                .keys()
                .any(|(p, n)| *p == Phase::Forward && *n == "linear_impl"),
            "{:?}",
            r.ops.keys()
        );
        assert!(r.ops.keys().any(|(p, _)| *p == Phase::Backward));
        assert!(r
            .gemm
            .keys()
            .any(|s| s.m == 16 && s.k == 8 && s.n == 4 && s.tb));
        let md = r.markdown(1, 1.0, 100.0, 5);
        assert!(
            md.contains("| test scope |") && md.contains("16 × 8 × 4"),
            "{md}"
        );
        // Off: nothing is recorded.
        drop(scope("scope while off"));
        assert!(!take().ops.contains_key(&(Phase::Scope, "scope while off")));
    }

    #[test]
    fn short_names_keep_the_function() {
        assert_eq!(
            short_name(
                "bipose_tensor::ops::matmul::<impl bipose_tensor::graph::Var>::linear::{{closure}}"
            ),
            "linear"
        );
        assert_eq!(short_name("a::b::c"), "c");
        assert_eq!(short_name("x::{{closure}}"), "x");
        assert_eq!(short_name("plain"), "plain");
        assert_eq!(
            short_name("m::push_linear<m::f::{{closure}}>"),
            "push_linear"
        );
        assert_eq!(
            short_name("x::<impl y::Z<'_>>::softmax::{{closure}}::{{closure}}"),
            "softmax"
        );
    }
}
