//! The switch of the slow end-to-end tests (minutes each on 2 cores): they run when
//! `LATENTFUSION_SLOW_TESTS=1` (CI sets it) and otherwise skip with a message, so that the README's
//! `cargo test --workspace --locked` stays short. Included by `#[path]` from the test files that
//! have such tests, in this package and in `pose/tests/`.

use std::io::Write;

/// Whether the slow test `name` runs; when it does not, says so on stderr, past the test harness's
/// capture of `eprintln!` (which shows a passing test's output only with `--nocapture`).
pub fn slow_tests_enabled(name: &str) -> bool {
    let enabled = std::env::var("LATENTFUSION_SLOW_TESTS").is_ok_and(|v| v == "1");
    if !enabled {
        let message = format!("skipping {name}: a slow end-to-end test, run with LATENTFUSION_SLOW_TESTS=1\n");
        // Best effort: a closed stderr must not fail the test.
        let _ = std::io::stderr().write_all(message.as_bytes());
    }
    enabled
}
