//! `zeno stress --quick`: zero tunnelling and zero non-finite values on both tracers.

#[test]
fn the_quick_stress_suite_passes_on_both_tracers() {
    let dir = std::env::temp_dir().join(format!("zeno-stress-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("stress.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_zeno"))
        .args(["stress", "--quick", "--json", report.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let rows = v.as_array().unwrap();
    assert!(rows.len() >= 19, "{} rows", rows.len());
    for r in rows {
        assert_eq!(r["tunnelled"], 0, "{r}");
        assert_eq!(r["non_finite"], 0, "{r}");
        assert_eq!(r["non_finite_normals"], 0, "{r}");
    }
    let gpu_rows = rows.iter().filter(|r| r["tracer"] == "gpu").count();
    if std::env::var_os("CI").is_some() {
        assert!(gpu_rows > 0, "CI must run the GPU tracer");
    }
    // The step-limit case must actually stop rays at the limit.
    assert!(rows.iter().any(
        |r| r["case"] == "rays that hit the step limit" && r["step_limited"].as_u64() > Some(0)
    ));
}
