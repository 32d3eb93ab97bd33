//! The gradient exchange of one training step between MPI ranks (docs/scaling.md): a network's
//! gradients flattened, summed by all-reduce and rebuilt, as `latentfusion train` does after every
//! backward pass; beside it the bare all-reduce of the same bytes and, as the peer measured in the
//! same run, one local copy of them.
//!
//! Run (loopback only on a shared machine):
//! `cargo build --release --features mpi -p latentfusion-trainer --example allreduce && \
//!  OMPI_MCA_btl=self,vader OMPI_MCA_oob_tcp_if_include=lo OMPI_MCA_btl_tcp_if_include=lo \
//!  mpirun -np 2 --oversubscribe target/release/examples/allreduce [CONFIG.toml] [STEPS]`

use std::path::PathBuf;
use std::time::Instant;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use latentfusion_trainer::latentfusion::LatentFusion;
use latentfusion_trainer::train::{RunConfig, all_reduce_grads, from_environment, init_model};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let config = args.next().map_or_else(|| root.join("configs/paper-128.toml"), PathBuf::from);
    let steps: usize = args.next().map_or(Ok(5), |s| s.parse())?;
    let group = from_environment()?;
    let model = init_model(&RunConfig::load(&config)?.model, 0, &Device::flex().autodiff())?;
    let values = model.num_params();
    let (mut exchange, mut bare, mut copy) = (vec![], vec![], vec![]);
    let mut buffer = vec![1.0f32; values];
    for _ in 0..steps {
        let grads = unit_grads(&model);
        group.barrier();
        let began = Instant::now();
        let summed = all_reduce_grads(&model, grads, group.as_ref());
        exchange.push(began.elapsed().as_secs_f64());
        drop(summed);
        group.barrier();
        let began = Instant::now();
        group.sum_f32(&mut buffer);
        bare.push(began.elapsed().as_secs_f64());
        let began = Instant::now();
        let copied = std::hint::black_box(buffer.clone());
        copy.push(began.elapsed().as_secs_f64());
        drop(copied);
    }
    if group.rank() == 0 {
        let (bytes, n) = (4.0 * values as f64, group.size() as f64);
        let (e, b, c) = (median(exchange), median(bare), median(copy));
        println!(
            "{}: {values} parameters, {:.0} MB of gradients, {} ranks, median of {steps}:",
            config.display(),
            bytes / 1e6,
            group.size()
        );
        println!("  exchange (flatten + all-reduce + rebuild) {e:.3} s/step");
        println!(
            "  all-reduce alone {b:.3} s: bus bandwidth {:.2} GB/s (2(N-1)/N x bytes / time)",
            2.0 * (n - 1.0) / n * bytes / b / 1e9
        );
        println!("  peer, one local copy of the bytes {c:.3} s: all-reduce / copy = {:.1}x", b / c);
    }
    Ok(())
}

/// Gradients of Σ w over every weight (all ones), one per parameter.
fn unit_grads(model: &LatentFusion) -> GradientsParams {
    struct Sum(Option<Tensor<1>>);
    impl ModuleVisitor for Sum {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let s = param.val().sum();
            self.0 = Some(self.0.take().map_or(s.clone(), |acc| acc + s));
        }
    }
    let mut sum = Sum(None);
    model.visit(&mut sum);
    GradientsParams::from_grads(sum.0.expect("the network has parameters").backward(), model)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
