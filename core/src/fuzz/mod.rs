//! Test support for the parser fuzz tests of every crate (docs/fuzzing.md), not an API of the
//! library: seeded byte mutations of valid fixtures ([`mutate`]) fed to a parser, each case under
//! `catch_unwind`, on a worker thread watched for hangs, its memory counted by the allocator of
//! [`peak_alloc!`](crate::peak_alloc). A
//! campaign fails on any panic or any case that holds more than [`MEMORY_LIMIT`], naming the case's
//! seed and its edits; it reports the accepted and rejected counts, the time per case and the peak.
//!
//! `LATENTFUSION_FUZZ_CASES=N` runs N cases per campaign instead of the default (a long campaign,
//! which also fails on any case slower than [`LONG_CASE_LIMIT`]); `LATENTFUSION_FUZZ_SEED=S`
//! replays the one case S.

mod alloc;
mod mutate;
mod png;

pub use alloc::count;
pub use mutate::mutate;
pub use png::{crc32, fix_crcs, png_of};

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::hash::fnv1a;

/// Cases per campaign in a long run, and the replayed case.
const CASES_VAR: &str = "LATENTFUSION_FUZZ_CASES";
const SEED_VAR: &str = "LATENTFUSION_FUZZ_SEED";
/// The most one case may take in a long campaign (never asserted in the default run: timing on a
/// loaded CI machine is no property of the parser).
pub const LONG_CASE_LIMIT: Duration = Duration::from_secs(2);
/// A case still running after this long is reported as a hang in any run.
const HANG: Duration = Duration::from_secs(120);
/// The most bytes one case may hold at once, in any run (deterministic, unlike time): twice the
/// image crate's default allocation limit, far below what a count reserved unchecked asks for.
pub const MEMORY_LIMIT: usize = 1 << 30;

/// A valid input the mutations start from.
#[derive(Clone, Debug)]
pub struct Fixture {
    /// Names the fixture in reports.
    pub name: String,
    /// The file's bytes.
    pub bytes: Vec<u8>,
}

impl Fixture {
    /// A fixture named `name`.
    pub fn new(name: impl Into<String>, bytes: impl Into<Vec<u8>>) -> Fixture {
        Fixture { name: name.into(), bytes: bytes.into() }
    }

    /// The files `names` (relative to `dir`, the shared test data) as fixtures named by them; each
    /// absent one is skipped with a message (a user's clone has no ../shared/data).
    pub fn shared(dir: &Path, names: &[&str]) -> Vec<Fixture> {
        let read = |name: &&str| match std::fs::read(dir.join(name)) {
            Ok(bytes) => Some(Fixture::new(*name, bytes)),
            Err(e) => {
                eprintln!("skipping fixture {}: {e}", dir.join(name).display());
                None
            }
        };
        names.iter().filter_map(read).collect()
    }
}

/// What a campaign saw.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Cases run.
    pub cases: u64,
    /// Cases the parser accepted (and the test's checks on the result passed).
    pub accepted: u64,
    /// Cases the parser rejected with an error.
    pub rejected: u64,
    /// Wall time of all cases.
    pub total: Duration,
    /// The slowest case and its seed.
    pub slowest: (Duration, u64),
    /// The most bytes a case held above what its thread held before it, and its seed.
    pub peak: (usize, u64),
    /// Panics and (in a long campaign) slow cases: seed, edits, message.
    pub failures: Vec<String>,
}

/// A case as the worker runs it.
enum Event {
    Start(u64, String),
    Done(u64, String, Outcome),
}

/// What one case did: the parser's answer (or the panic's message), its time and peak bytes.
struct Outcome {
    result: Result<Result<(), String>, String>,
    took: Duration,
    peak: usize,
}

/// Runs `default_cases` mutated cases (or `LATENTFUSION_FUZZ_CASES`) of `name` through `parse`
/// (given the fixture's name and the mutated bytes), which returns `Ok` when it accepts the bytes
/// (after checking what it got) and `Err` with the message when the parser rejects them. Prints
/// the report (and a replayed case's edits and answer) and panics if any case failed.
pub fn campaign<F>(name: &str, default_cases: u64, fixtures: Vec<Fixture>, parse: F) -> Report
where
    F: FnMut(&str, &[u8]) -> Result<(), String> + Send + 'static,
{
    assert!(!fixtures.is_empty(), "fuzz {name}: no fixtures");
    assert!(alloc::installed(), "fuzz {name}: the test binary needs `latentfusion_core::peak_alloc!();`");
    let long = std::env::var(CASES_VAR).ok().and_then(|v| v.parse::<u64>().ok());
    let replay = std::env::var(SEED_VAR).ok().and_then(|v| v.parse::<u64>().ok());
    let seeds: Vec<u64> = match replay {
        Some(seed) => vec![seed],
        None => (0..long.unwrap_or(default_cases)).collect(),
    };
    quiet_workers();
    let worker = spawn(name, seeds, fixtures, parse);
    let report = watch(name, worker, long.is_some(), replay.is_some());
    println!("{}", summary(name, &report));
    if !report.failures.is_empty() {
        let shown = report.failures.iter().take(10).cloned().collect::<Vec<_>>().join("\n  ");
        panic!(
            "fuzz {name}: {} failing case(s) of {} (replay one with {SEED_VAR}=<seed>):\n  {shown}",
            report.failures.len(),
            report.cases
        );
    }
    report
}

/// Names the campaigns' worker threads.
const WORKER: &str = "fuzz campaign";

thread_local! {
    /// Where the last panic of this worker thread happened.
    static PANICKED_AT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// Panics on the workers are reported by their campaign with their location, not printed: the
/// default hook would print each, and symbolise a backtrace under `RUST_BACKTRACE`, which costs
/// more time and memory than the case.
fn quiet_workers() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if std::thread::current().name() == Some(WORKER) {
                let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
                PANICKED_AT.with(|p| *p.borrow_mut() = at);
            } else {
                previous(info);
            }
        }));
    });
}

/// The worker: each seed picks a fixture and its edits, then runs `parse` under `catch_unwind`.
fn spawn<F>(name: &str, seeds: Vec<u64>, fixtures: Vec<Fixture>, mut parse: F) -> mpsc::Receiver<Event>
where
    F: FnMut(&str, &[u8]) -> Result<(), String> + Send + 'static,
{
    let stream = fnv1a(name.as_bytes());
    let (tx, rx) = mpsc::channel();
    let worker = std::thread::Builder::new().name(WORKER.into()).spawn(move || {
        for seed in seeds {
            let mut rng = crate::seed::rng(stream, &[seed]);
            let fixture = &fixtures[rand::Rng::random_range(&mut rng, 0..fixtures.len())];
            let (bytes, edits) = mutate(&fixture.bytes, &mut rng);
            let what = format!("{}: {edits}", fixture.name);
            if tx.send(Event::Start(seed, what.clone())).is_err() {
                return;
            }
            let (start, held) = (Instant::now(), alloc::start());
            let result = catch_unwind(AssertUnwindSafe(|| parse(&fixture.name, &bytes)))
                .map_err(|payload| panic_message(payload) + &PANICKED_AT.with(|p| p.take()));
            let outcome = Outcome { result, took: start.elapsed(), peak: alloc::peak_since(held) };
            if tx.send(Event::Done(seed, what, outcome)).is_err() {
                return;
            }
        }
    });
    worker.unwrap_or_else(|e| panic!("fuzz {name}: no worker thread: {e}"));
    rx
}

/// Collects the worker's events; a case that runs past [`HANG`] fails the campaign at once.
fn watch(name: &str, rx: mpsc::Receiver<Event>, long: bool, replay: bool) -> Report {
    let mut report = Report::default();
    let mut running = (0, String::new());
    loop {
        match rx.recv_timeout(HANG) {
            Ok(Event::Start(seed, what)) => running = (seed, what),
            Ok(Event::Done(seed, what, outcome)) => {
                if replay {
                    println!("fuzz {name}: seed {seed} ({what}): {:?}", outcome.result);
                }
                record(&mut report, seed, &what, outcome, long)
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => return report,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                panic!("fuzz {name}: seed {} ({}) still runs after {HANG:?}", running.0, running.1)
            }
        }
    }
}

fn record(r: &mut Report, seed: u64, what: &str, outcome: Outcome, long: bool) {
    let Outcome { result, took, peak } = outcome;
    r.cases += 1;
    r.total += took;
    if took > r.slowest.0 {
        r.slowest = (took, seed);
    }
    if peak > r.peak.0 {
        r.peak = (peak, seed);
    }
    match result {
        Ok(Ok(())) => r.accepted += 1,
        Ok(Err(_)) => r.rejected += 1,
        Err(panic) => r.failures.push(format!("seed {seed} ({what}): panic: {panic}")),
    }
    if peak > MEMORY_LIMIT {
        r.failures.push(format!("seed {seed} ({what}): held {peak} bytes, over {MEMORY_LIMIT}"));
    }
    if long && took > LONG_CASE_LIMIT {
        r.failures.push(format!("seed {seed} ({what}): took {took:?}, over {LONG_CASE_LIMIT:?}"));
    }
}

fn panic_message(payload: Box<dyn std::any::Any + Send>) -> String {
    match payload.downcast::<String>() {
        Ok(s) => *s,
        Err(payload) => payload.downcast_ref::<&str>().map_or_else(|| "(non-string payload)".into(), |s| s.to_string()),
    }
}

/// One line: cases, accepted / rejected, total and per-case time, peak memory.
pub fn summary(name: &str, r: &Report) -> String {
    let mean = r.total.as_secs_f64() * 1e3 / r.cases.max(1) as f64;
    format!(
        "fuzz {name}: {} cases, {} accepted, {} rejected, {} failed; {:.2} s, mean {mean:.3} ms, \
         max {:.1} ms (seed {}), peak {:.0} KiB (seed {})",
        r.cases,
        r.accepted,
        r.rejected,
        r.failures.len(),
        r.total.as_secs_f64(),
        r.slowest.0.as_secs_f64() * 1e3,
        r.slowest.1,
        r.peak.0 as f64 / 1024.0,
        r.peak.1
    )
}
