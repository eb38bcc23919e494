//! `zeno stress`: the numerical stability suite on both tracers.

use super::{Failure, bad_input, check_output};
use std::path::Path;

pub(super) fn run(json: Option<&Path>, quick: bool) -> Result<(), Failure> {
    if let Some(p) = json {
        check_output(p, "--json")?;
    }
    let gpu = match crate::gpu::GpuContext::headless() {
        Ok(c) => Some(c),
        Err(e) if std::env::var_os("CI").is_some() => {
            return Err(Failure {
                code: 1,
                message: format!("CI requires the GPU tracer: {e}"),
            });
        }
        Err(e) => {
            eprintln!("zeno: stress: GPU tracer skipped: {e}");
            None
        }
    };
    let size = if quick { (48, 36) } else { (96, 72) };
    let mut reports = Vec::new();
    for case in crate::stress::cases(quick) {
        let start = std::time::Instant::now();
        reports.extend(crate::stress::run_case(&case, size, gpu.as_ref()));
        if std::env::var_os("ZENO_STRESS_TIMES").is_some() {
            eprintln!("{}: {:.2} s", case.name, start.elapsed().as_secs_f64());
        }
    }
    print!("{}", crate::stress::table(&reports));
    if let Some(p) = json {
        let text = serde_json::to_string_pretty(&crate::stress::json(&reports)).unwrap_or_default();
        crate::export::atomic::write(p, text.as_bytes())
            .map_err(|e| bad_input(format!("{}: cannot write: {e}", p.display())))?;
    }
    let failed: Vec<String> = reports
        .iter()
        .filter(|r| r.failed())
        .map(|r| format!("{} ({})", r.case, r.tracer))
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure {
            code: 1,
            message: format!(
                "stress: tunnelling or non-finite values in {}",
                failed.join(", ")
            ),
        })
    }
}
