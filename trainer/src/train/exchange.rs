//! What the ranks of a [`ProcessGroup`] exchange each step (docs/scaling.md): the gradients, summed
//! in one contiguous buffer in the model's parameter order (the group splits it into a few large
//! all-reduce calls), and the loss terms with the stop flag, so that every rank applies the same
//! Adam step and every rank stops at the same step.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Tensor, TensorData};

use super::group::{ProcessGroup, fingerprint};
use super::parallel::LossTerms;
use crate::latentfusion::LatentFusion;

/// A step's summed gradients and loss terms, and whether any rank asked to stop.
pub struct Exchanged {
    /// The global batch's gradients.
    pub grads: GradientsParams,
    /// The global batch's loss terms.
    pub terms: LossTerms,
    /// Whether any rank's stop flag was set.
    pub stop: bool,
}

/// Sums this rank's share of a step over the group (nothing to do for one process).
pub fn exchange(
    model: &LatentFusion,
    grads: GradientsParams,
    terms: LossTerms,
    stop: bool,
    group: &dyn ProcessGroup,
) -> Exchanged {
    if group.size() == 1 {
        return Exchanged { grads, terms, stop };
    }
    let mut scalars = [
        terms.total,
        terms.depth,
        terms.mask,
        terms.input_depth.unwrap_or(0.0),
        terms.input_mask.unwrap_or(0.0),
        f64::from(u8::from(stop)),
    ];
    group.sum_f64(&mut scalars);
    let [total, depth, mask, input_depth, input_mask, stops] = scalars;
    let terms = LossTerms {
        total,
        depth,
        mask,
        input_depth: terms.input_depth.map(|_| input_depth),
        input_mask: terms.input_mask.map(|_| input_mask),
    };
    Exchanged { grads: all_reduce_grads(model, grads, group), terms, stop: stops > 0.0 }
}

/// Whether `flag` is set on any rank.
pub fn any_rank(flag: bool, group: &dyn ProcessGroup) -> bool {
    let mut count = [f64::from(u8::from(flag))];
    group.sum_f64(&mut count);
    count[0] > 0.0
}

/// Sums every parameter's gradient over the group; a parameter without a gradient on this rank
/// contributes zeros.
pub fn all_reduce_grads(model: &LatentFusion, mut grads: GradientsParams, group: &dyn ProcessGroup) -> GradientsParams {
    let mut flatten = Flatten { grads: &mut grads, flat: Vec::with_capacity(model.num_params()) };
    model.visit(&mut flatten);
    let mut flat = flatten.flat;
    group.sum_f32(&mut flat);
    let mut rebuild = Rebuild { flat: &flat, offset: 0, grads: GradientsParams::new() };
    model.visit(&mut rebuild);
    rebuild.grads
}

/// Every weight of `module` in visiting order.
pub fn flat_weights<M: Module>(module: &M) -> Vec<f32> {
    struct All(Vec<f32>);
    impl ModuleVisitor for All {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.extend(values(param.val()));
        }
    }
    let mut all = All(vec![]);
    module.visit(&mut all);
    all.0
}

/// Whether every rank holds the same weights (checked at each checkpoint: the ranks apply the
/// same updates, so a difference means a broken exchange).
pub fn replicas_agree(model: &LatentFusion, group: &dyn ProcessGroup) -> bool {
    group.size() == 1 || group.all_equal(fingerprint(&flat_weights(model)))
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("f32 after convert")
}

struct Flatten<'a> {
    grads: &'a mut GradientsParams,
    flat: Vec<f32>,
}

impl ModuleVisitor for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        match self.grads.remove::<D>(param.id) {
            Some(g) => self.flat.extend(values(g)),
            None => self.flat.extend(std::iter::repeat_n(0.0, param.val().shape().num_elements())),
        }
    }
}

struct Rebuild<'a> {
    flat: &'a [f32],
    offset: usize,
    grads: GradientsParams,
}

impl ModuleVisitor for Rebuild<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        let (shape, device) = (value.shape(), value.device().inner());
        let n = shape.num_elements();
        let data = TensorData::new(self.flat[self.offset..self.offset + n].to_vec(), shape);
        self.grads.register::<D>(param.id, Tensor::from_data(data, &device));
        self.offset += n;
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::Device;

    use super::*;
    use crate::config::LatentFusionConfig;
    use crate::train::run::init_model;

    /// Two ranks in one process: the "other" rank's contribution is added by hand.
    struct Doubling;

    impl ProcessGroup for Doubling {
        fn rank(&self) -> usize {
            0
        }
        fn size(&self) -> usize {
            2
        }
        fn local_rank(&self) -> usize {
            0
        }
        fn sum_f32(&self, values: &mut [f32]) {
            values.iter_mut().for_each(|v| *v *= 2.0);
        }
        fn sum_f64(&self, values: &mut [f64]) {
            values.iter_mut().for_each(|v| *v *= 2.0);
        }
        fn all_equal(&self, _: u64) -> bool {
            true
        }
        fn barrier(&self) {}
        fn abort(&self, _: i32) -> ! {
            unreachable!("not called")
        }
    }

    #[test]
    fn the_exchange_sums_every_gradient_and_term_in_parameter_order() {
        let device = Device::flex().autodiff();
        let model = init_model(&LatentFusionConfig::smoke(), 3, &device).unwrap();
        let weights = flat_weights(&model);
        // loss = Σ w² / 2 over every weight: ∂loss/∂w = w.
        struct Half(Option<Tensor<1>>);
        impl ModuleVisitor for Half {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let s = param.val().powi_scalar(2).sum().mul_scalar(0.5);
                self.0 = Some(self.0.take().map_or(s.clone(), |acc| acc + s));
            }
        }
        let mut half = Half(None);
        model.visit(&mut half);
        let grads = GradientsParams::from_grads(half.0.unwrap().backward(), &model);
        let terms = LossTerms { total: 1.5, depth: 1.0, mask: 0.5, input_depth: None, input_mask: Some(0.25) };
        let out = exchange(&model, grads, terms, true, &Doubling);
        assert_eq!(
            out.terms,
            LossTerms { total: 3.0, depth: 2.0, mask: 1.0, input_depth: None, input_mask: Some(0.5) }
        );
        assert!(out.stop);
        struct Grads<'a>(&'a GradientsParams, Vec<f32>);
        impl ModuleVisitor for Grads<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.1.extend(values(self.0.get::<D>(param.id).expect("every gradient rebuilt")));
            }
        }
        let mut summed = Grads(&out.grads, vec![]);
        model.visit(&mut summed);
        assert_eq!(summed.1.len(), weights.len());
        let worst = summed.1.iter().zip(&weights).map(|(g, w)| (g - 2.0 * w).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-6, "gradient differs from 2w by {worst}");
    }

    #[test]
    fn one_process_passes_everything_through() {
        let device = Device::flex().autodiff();
        let model = init_model(&LatentFusionConfig::smoke(), 3, &device).unwrap();
        let terms = LossTerms { total: 1.0, ..LossTerms::default() };
        let out = exchange(&model, GradientsParams::new(), terms, false, &super::super::group::Single);
        assert_eq!((out.terms, out.stop), (terms, false));
        assert!(replicas_agree(&model, &super::super::group::Single));
    }
}
