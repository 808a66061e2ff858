//! Parameter precision casts for export (burn 0.22 stores whatever dtype the module holds).

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{DType, Tensor};

struct CastFloats(DType);

impl ModuleMapper for CastFloats {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let dtype = self.0;
        param.map(|t| t.cast(dtype))
    }
}

/// Casts every float parameter to f16.
pub fn to_half<M: Module>(m: M) -> M {
    m.map(&mut CastFloats(DType::F16))
}

/// A device that stores f16 tensors (burn-flex), if compiled in.
pub fn half_device() -> Option<burn::tensor::Device> {
    crate::backend::device(crate::backend::Backend::Flex)
}
