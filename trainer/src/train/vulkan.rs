//! The `vulkan` build against Flex (issue 14 §5): training steps of configs/smoke.toml on Vulkan
//! device 0 lose what the same steps lose on the CPU. The test skips with a message on a machine
//! without a Vulkan device, and on a device that dies running the network's first matmul (Mesa
//! 22.3's lavapipe, see [`probe_failure`]), unless `LATENTFUSION_REQUIRE_VULKAN` is set (CI, a lent
//! GPU machine): then either fails it.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use burn::module::Module;
use burn::tensor::{Device, DeviceType, Tensor};

use super::TrainError;
use super::config::RunConfig;
use super::fixtures::write_ellipsoids;
use super::optim::{adam, clip_global_norm};
use super::parallel::{Objective, batch_gradients, worker_devices};
use super::run::init_model;
use crate::data::{Batch, ShardDataset, build_batch};
use crate::latentfusion::LatentFusion;

/// Steps compared.
const STEPS: u64 = 5;

/// Relative difference allowed between the two backends' losses and gradient norms.
const TOLERANCE: f64 = 1e-3;

/// Set in the child process of [`probe_failure`].
const PROBE: &str = "LATENTFUSION_VULKAN_PROBE";

/// Per step: the loss, the gradient norm and the seconds taken.
type Trace = Vec<(f64, f64, f64)>;

/// `STEPS` training steps of `model` on `device` (an autodiff device) over `batches`: the
/// trainer's step (data-parallel gradients, global-norm clip, Adam).
fn run(model: &LatentFusion, device: &Device, batches: &[Batch], config: &RunConfig) -> Trace {
    let train = &config.train;
    let objective = Objective { loss: train.loss.clone(), input_depth: config.model.input_depth };
    let (mut model, mut optim) = (model.clone().fork(device), adam(train));
    let devices = std::slice::from_ref(device);
    let mut trace = Trace::new();
    for (step, batch) in (0..).zip(batches) {
        let began = Instant::now();
        let (grads, terms) = batch_gradients(&model, batch, devices, train.accumulation, &objective, step);
        let (grads, norm) = clip_global_norm(&model, grads, train.clip_grad_norm);
        model = optim.step(train.lr_at(step), model, grads);
        trace.push((terms.total, norm, began.elapsed().as_secs_f64()));
    }
    trace
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// The matmul of the rigid transforms (transform.rs, points · Rᵀ) on Vulkan device 0: the
/// network's first kernel that uses workgroup memory.
fn matmul_on_vulkan() {
    let device = worker_devices(1, 0).expect("Vulkan device 0").swap_remove(0);
    let points = Tensor::<3>::ones([1, 8, 3], &device);
    let rotation = Tensor::<3>::ones([1, 3, 3], &device);
    let product = points.matmul(rotation).into_data().try_to_vec::<f32>().expect("f32");
    assert!(product.iter().all(|&v| v == 3.0), "{product:?}");
}

/// Why Vulkan device 0 cannot run the network, if it cannot: [`matmul_on_vulkan`] run in a child
/// process (this test binary, this test, [`PROBE`] set), since a driver may crash the process.
/// Known case: cubecl-spirv 0.11.3, on a device without VK_KHR_workgroup_memory_explicit_layout,
/// declares each workgroup array as a workgroup pointer to a pointer (`lower_shared_implicit`
/// swaps the types of the variable and of its address), an invalid module (spirv-val:
/// "OpInBoundsAccessChain reached non-composite type"); Mesa 22.3's lavapipe, which has no such
/// extension, segfaults in vkCreateComputePipelines on it (the matmul is the first such kernel).
fn probe_failure() -> Option<String> {
    let test = format!("{}::smoke_steps_on_vulkan_match_flex", module_path!().split_once("::").expect("a module").1);
    let exe = std::env::current_exe().expect("the test binary");
    let out = Command::new(exe).args([&test, "--exact", "--nocapture"]).env(PROBE, "1").output().expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Mesa's Wayland probe complains on a machine without a display; that is not the failure.
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.contains("XDG_RUNTIME_DIR")).collect();
    (!out.status.success()).then(|| {
        format!(
            "Vulkan device 0 failed a matmul ({}; known cause: cubecl-spirv 0.11.3's invalid workgroup \
             memory on devices without VK_KHR_workgroup_memory_explicit_layout, e.g. Mesa 22.3's lavapipe) {:?}",
            out.status,
            &lines[lines.len().saturating_sub(5)..]
        )
    })
}

/// Why the test cannot run here, if it cannot (a failure instead when
/// `LATENTFUSION_REQUIRE_VULKAN` is set).
fn skip_reason() -> Option<String> {
    let reason = if Device::enumerate(DeviceType::Vulkan).is_empty() {
        "no Vulkan device (install a Vulkan driver, e.g. Debian's mesa-vulkan-drivers)".to_string()
    } else {
        probe_failure()?
    };
    assert!(std::env::var_os("LATENTFUSION_REQUIRE_VULKAN").is_none(), "LATENTFUSION_REQUIRE_VULKAN: {reason}");
    Some(reason)
}

#[test]
fn smoke_steps_on_vulkan_match_flex() {
    if std::env::var_os(PROBE).is_some() {
        return matmul_on_vulkan();
    }
    if let Some(reason) = skip_reason() {
        eprintln!("skipped: {reason}");
        return;
    }
    let config = RunConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/smoke.toml")).unwrap();
    let train = &config.train;
    let dir = tempfile::tempdir().unwrap();
    write_ellipsoids(dir.path(), &config.model, 1, 4, train.input_views + train.target_views);
    let dataset = ShardDataset::open(dir.path()).unwrap().with_config(train.data_config(&config.model)).unwrap();
    let batches: Vec<Batch> =
        (0..STEPS).map(|k| build_batch(&dataset, train.batch_objects, train.seed, k).unwrap()).collect();
    let flex = Device::flex().autodiff();
    let model = init_model(&config.model, train.seed, &flex).unwrap();
    let want = run(&model, &flex, &batches, &config);
    let vulkan = worker_devices(1, 0).expect("Vulkan device 0").swap_remove(0).autodiff();
    let got = run(&model, &vulkan, &batches, &config);
    for (step, ((loss, norm, vulkan_s), (flex_loss, flex_norm, flex_s))) in (1..).zip(got.iter().zip(&want)) {
        eprintln!(
            "step {step}: loss {loss:.6} (Flex {flex_loss:.6}), gradient norm {norm:.6} (Flex {flex_norm:.6}), \
             {vulkan_s:.3} s (Flex {flex_s:.3} s)"
        );
        assert!(relative(*loss, *flex_loss) < TOLERANCE, "step {step}: loss {loss} vs Flex {flex_loss}");
        assert!(relative(*norm, *flex_norm) < TOLERANCE, "step {step}: gradient norm {norm} vs Flex {flex_norm}");
    }
}

#[test]
fn more_workers_than_vulkan_devices_is_an_error_naming_them() {
    let all = Device::enumerate(DeviceType::Vulkan).len();
    let err = worker_devices(all + 1, 0).unwrap_err();
    assert!(matches!(err, TrainError::Devices { kind: "Vulkan", found, .. } if found <= all), "{err:?}");
    let message = err.to_string();
    assert!(message.contains(&format!("Vulkan devices 0..{}", all + 1)), "{message}");
}
