//! The GPU tests' adapter: a headless context, or `None` (the test skipped) where there is
//! none, except under CI, which must provide one (Mesa's lavapipe).

use zeno::gpu::GpuContext;

pub fn context() -> Option<GpuContext> {
    match GpuContext::headless() {
        Ok(c) => Some(c),
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must provide a GPU adapter (Mesa lavapipe): {e}"
            );
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}
