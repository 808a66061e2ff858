//! Half-precision export, independent of the backend: burn-ndarray cannot hold f16 tensors, so
//! an f16 model file is our own flat pack of every float parameter (in module visit order, with
//! its shape) as IEEE half floats, widened to f32 on load.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor, TensorData};
use half::f16;

/// First bytes of an f16 pack.
pub const F16_MAGIC: &[u8; 8] = b"SGF16v1\0";

struct Pack(Vec<u8>);

impl ModuleVisitor for Pack {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let dims = t.dims();
        self.0.extend_from_slice(&(D as u32).to_le_bytes());
        for d in dims {
            self.0.extend_from_slice(&(d as u64).to_le_bytes());
        }
        let values = t.into_data().convert::<f32>();
        for v in values.iter::<f32>() {
            self.0
                .extend_from_slice(&f16::from_f32(v).to_bits().to_le_bytes());
        }
    }
}

/// Every float parameter of `model` as f16 (half the bytes of f32).
pub fn pack_f16<M: Module>(model: &M) -> Vec<u8> {
    let mut p = Pack(F16_MAGIC.to_vec());
    model.visit(&mut p);
    p.0
}

struct Unpack<'a> {
    bytes: &'a [u8],
    at: usize,
    device: Device,
    error: Option<String>,
    index: usize,
}

impl Unpack<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.bytes.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }

    fn read<const D: usize>(&mut self, want: [usize; D]) -> Result<TensorData, String> {
        let short = |what: &str, at: usize| format!("f16 pack ends inside {what} at byte {at}");
        let at = self.at;
        let rank = self.take(4).ok_or_else(|| short("a header", at))?;
        let rank = u32::from_le_bytes(rank.try_into().expect("4 bytes")) as usize;
        if rank != D {
            return Err(format!(
                "parameter {} has rank {rank} in the file but {D} in the model",
                self.index
            ));
        }
        let mut dims = [0usize; D];
        for d in dims.iter_mut() {
            let at = self.at;
            let b = self.take(8).ok_or_else(|| short("a shape", at))?;
            *d = u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize;
        }
        if dims != want {
            return Err(format!(
                "parameter {} has shape {dims:?} in the file but {want:?} in the model",
                self.index
            ));
        }
        let n: usize = dims.iter().product();
        let at = self.at;
        let raw = self
            .take(2 * n)
            .ok_or_else(|| short("parameter values", at))?;
        let values: Vec<f32> = raw
            .chunks_exact(2)
            .map(|c| f16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f32())
            .collect();
        Ok(TensorData::new(values, dims.to_vec()))
    }
}

impl ModuleMapper for Unpack<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if self.error.is_some() {
            return param;
        }
        let want: [usize; D] = param.shape().dims();
        let result = self.read::<D>(want);
        self.index += 1;
        match result {
            Ok(data) => {
                let device = self.device.clone();
                param.map(|_| Tensor::from_data(data, &device))
            }
            Err(e) => {
                self.error = Some(e);
                param
            }
        }
    }
}

/// Loads an f16 pack written by [`pack_f16`] into `model` (same architecture) on `device`.
pub fn unpack_f16<M: Module>(model: M, bytes: &[u8], device: &Device) -> Result<M, String> {
    if !bytes.starts_with(F16_MAGIC) {
        return Err("not an f16 parameter pack (bad magic)".into());
    }
    let mut u = Unpack {
        bytes,
        at: F16_MAGIC.len(),
        device: device.clone(),
        error: None,
        index: 0,
    };
    let model = model.map(&mut u);
    if let Some(e) = u.error {
        return Err(e);
    }
    if u.at != bytes.len() {
        return Err(format!(
            "f16 pack has {} bytes left over after {} parameters (different architecture?)",
            bytes.len() - u.at,
            u.index
        ));
    }
    Ok(model)
}
