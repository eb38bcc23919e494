//! zeno: modelling and rendering implicit surfaces by sphere tracing (Hart 1996).
//!
//! Data flows one way: `scene` (JSON document, validated) → `compile` (flat program with
//! Lipschitz bounds) → `eval` (f64 evaluation) → `trace` (reference sphere tracer) →
//! `export` / `ui` (the egui editor) / `cli`. See ARCHITECTURE.md.

pub mod accel;
pub mod basis;
pub mod bench;
pub mod cli;
pub mod compile;
pub mod document;
pub mod eval;
pub mod export;
pub mod gpu;
mod kinds;
pub mod linalg;
pub mod mesh;
pub mod scene;
pub mod stress;
pub mod trace;
pub mod ui;
pub mod util;
