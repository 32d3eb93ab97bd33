//! The bridge from Burn tensors to the hand-written Flex kernels (Burn's `extension` feature): a
//! float tensor on the Flex device, with or without autodiff, is lowered to its primitive; results
//! are lifted back. Tensors on other devices (CUDA, Vulkan) are not lowered, and the ops fall back to
//! composed Burn ops there.
use burn::backend::flex::{FlexTensor, Layout};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use burn::tensor::{Bytes, DType, Shape, Tensor};

/// The Flex primitive of an autodiff tensor (value and graph node).
pub(crate) type AutodiffFlex = FloatTensor<Autodiff<Flex>>;

/// A float tensor's primitive on the Flex device.
pub(crate) enum Lowered {
    /// On `Device::flex()`.
    Plain(FlexTensor),
    /// On `Device::flex().autodiff()` (without gradient checkpointing).
    Autodiff(AutodiffFlex),
}

/// The f32 Flex primitive of `t`, or `None` on another backend or dtype.
pub(crate) fn lower<const D: usize>(t: &Tensor<D>) -> Option<Lowered> {
    if t.dtype() != DType::F32 {
        return None;
    }
    if let Ok(plain) = t.clone().try_into_primitive::<Flex>() {
        return Some(Lowered::Plain(plain));
    }
    t.clone().try_into_primitive::<Autodiff<Flex>>().ok().map(Lowered::Autodiff)
}

/// All of `tensors` lowered to the plain or all to the autodiff Flex device, or `None`.
pub(crate) enum LoweredAll<const N: usize> {
    /// Every input on `Device::flex()`.
    Plain([FlexTensor; N]),
    /// Every input on `Device::flex().autodiff()`.
    Autodiff([AutodiffFlex; N]),
}

/// Lowers every tensor of `tensors` (given through `lower`), when they share one Flex device kind.
pub(crate) fn lower_all<const N: usize>(tensors: [Option<Lowered>; N]) -> Option<LoweredAll<N>> {
    if tensors.iter().all(|t| matches!(t, Some(Lowered::Plain(_)))) {
        return Some(LoweredAll::Plain(tensors.map(|t| match t {
            Some(Lowered::Plain(p)) => p,
            _ => unreachable!("checked above"),
        })));
    }
    if tensors.iter().all(|t| matches!(t, Some(Lowered::Autodiff(_)))) {
        return Some(LoweredAll::Autodiff(tensors.map(|t| match t {
            Some(Lowered::Autodiff(p)) => p,
            _ => unreachable!("checked above"),
        })));
    }
    None
}

/// The values of `t` in row-major order (no copy when contiguous).
pub(crate) fn values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(slice) => std::borrow::Cow::Borrowed(slice),
        None => std::borrow::Cow::Owned(t.to_contiguous().as_slice::<f32>().expect("contiguous f32").to_vec()),
    }
}

/// The values of `t` in row-major order, taken without a copy when `t` holds the only reference to
/// its contiguous buffer.
pub(crate) fn into_values(t: FlexTensor) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("an f32 tensor")
}

/// A contiguous f32 Flex tensor of `shape` holding `data`.
pub(crate) fn flex_tensor(data: Vec<f32>, shape: &[usize]) -> FlexTensor {
    assert_eq!(data.len(), shape.iter().product::<usize>(), "flex_tensor: {} values for {shape:?}", data.len());
    FlexTensor::new(Bytes::from_elems(data), Layout::contiguous(Shape::from(shape.to_vec())), DType::F32)
}

/// A plain Flex tensor as a Burn tensor.
pub(crate) fn lift<const D: usize>(t: FlexTensor) -> Tensor<D> {
    Tensor::from_primitive::<Flex>(t)
}

/// An autodiff Flex tensor as a Burn tensor.
pub(crate) fn lift_autodiff<const D: usize>(t: AutodiffFlex) -> Tensor<D> {
    Tensor::from_primitive::<Autodiff<Flex>>(t)
}
