//! Half-precision export, independent of the backend: burn-ndarray cannot hold f16 tensors, so
//! an f16 model file is our own flat pack of every float parameter (in module visit order, with
//! its shape) as IEEE half floats, widened to f32 on load.
//!
//! Layout (v2): magic, parameter count (u32), every shape (rank u32, dims u64 each), then the
//! low bytes of every value, then the high bytes. Split into byte planes, the sign, exponent and
//! top mantissa bits sit together, so a gzip'd download is ~7 % smaller than interleaved halves.
//! v1 files (per parameter: shape, then interleaved little-endian halves) still load.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor, TensorData};
use half::f16;

/// First bytes of an f16 pack as written now (byte planes).
pub const F16_MAGIC: &[u8; 8] = b"SGF16v2\0";
/// First bytes of the older interleaved pack, still read.
pub const F16_MAGIC_V1: &[u8; 8] = b"SGF16v1\0";

#[derive(Default)]
struct Pack {
    shapes: Vec<Vec<usize>>,
    halves: Vec<u16>,
}

impl ModuleVisitor for Pack {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        self.shapes.push(t.dims().to_vec());
        let values = t.into_data().convert::<f32>();
        self.halves
            .extend(values.iter::<f32>().map(|v| f16::from_f32(v).to_bits()));
    }
}

/// Every float parameter of `model` as f16 (half the bytes of f32), in byte planes.
pub fn pack_f16<M: Module>(model: &M) -> Vec<u8> {
    let mut p = Pack::default();
    model.visit(&mut p);
    let mut out = F16_MAGIC.to_vec();
    out.extend_from_slice(&(p.shapes.len() as u32).to_le_bytes());
    for dims in &p.shapes {
        out.extend_from_slice(&(dims.len() as u32).to_le_bytes());
        for &d in dims {
            out.extend_from_slice(&(d as u64).to_le_bytes());
        }
    }
    out.extend(p.halves.iter().map(|h| h.to_le_bytes()[0]));
    out.extend(p.halves.iter().map(|h| h.to_le_bytes()[1]));
    out
}

fn short(what: &str, at: usize) -> String {
    format!("f16 pack ends inside {what} at byte {at}")
}

/// A byte cursor over the pack.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let s = self
            .at
            .checked_add(n)
            .and_then(|end| self.bytes.get(self.at..end))
            .ok_or_else(|| short(what, self.at))?;
        self.at += n;
        Ok(s)
    }

    fn u32(&mut self, what: &str) -> Result<usize, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
    }

    fn u64(&mut self, what: &str) -> Result<usize, String> {
        let b = self.take(8, what)?;
        usize::try_from(u64::from_le_bytes(b.try_into().expect("8 bytes")))
            .map_err(|_| format!("f16 pack has a dimension too large at byte {}", self.at - 8))
    }

    fn shape(&mut self) -> Result<Vec<usize>, String> {
        let rank = self.u32("a header")?;
        if rank > 8 {
            return Err(format!(
                "f16 pack has a parameter of rank {rank} at byte {} (corrupt header?)",
                self.at - 4
            ));
        }
        (0..rank).map(|_| self.u64("a shape")).collect()
    }
}

/// Where each parameter's values are: shape, and (low, high) byte slices or interleaved halves.
enum Values<'a> {
    Planes { low: &'a [u8], high: &'a [u8] },
    Interleaved(&'a [u8]),
}

impl Values<'_> {
    fn to_f32(&self) -> Vec<f32> {
        let half = |lo: u8, hi: u8| f16::from_bits(u16::from_le_bytes([lo, hi])).to_f32();
        match self {
            Values::Planes { low, high } => {
                low.iter().zip(*high).map(|(&l, &h)| half(l, h)).collect()
            }
            Values::Interleaved(raw) => raw.chunks_exact(2).map(|c| half(c[0], c[1])).collect(),
        }
    }
}

/// Every parameter's shape and values, parsed before the model is touched.
fn parse(bytes: &[u8]) -> Result<Vec<(Vec<usize>, Values<'_>)>, String> {
    let mut c = Cursor {
        bytes,
        at: F16_MAGIC.len(),
    };
    let count = |dims: &[usize]| {
        dims.iter()
            .try_fold(1usize, |n, &d| n.checked_mul(d))
            .ok_or_else(|| "f16 pack has a parameter too large to address".to_string())
    };
    let mut params = Vec::new();
    if bytes.starts_with(F16_MAGIC_V1) {
        while c.at < bytes.len() {
            let dims = c.shape()?;
            let n = count(&dims)?;
            let raw = c.take(
                n.checked_mul(2).ok_or("f16 pack too large")?,
                "parameter values",
            )?;
            params.push((dims, Values::Interleaved(raw)));
        }
        return Ok(params);
    }
    let shapes = (0..c.u32("the parameter count")?)
        .map(|_| c.shape())
        .collect::<Result<Vec<_>, _>>()?;
    let total = shapes
        .iter()
        .try_fold(0usize, |t, d| count(d).ok().and_then(|n| t.checked_add(n)))
        .ok_or("f16 pack has parameters too large to address")?;
    let low = c.take(total, "the low bytes")?;
    let high = c.take(total, "the high bytes")?;
    if c.at != bytes.len() {
        return Err(format!(
            "f16 pack has {} bytes left over after its {} parameters",
            bytes.len() - c.at,
            shapes.len()
        ));
    }
    let mut at = 0;
    for dims in shapes {
        let n = count(&dims)?;
        params.push((
            dims,
            Values::Planes {
                low: &low[at..at + n],
                high: &high[at..at + n],
            },
        ));
        at += n;
    }
    Ok(params)
}

struct Unpack<'a> {
    params: std::vec::IntoIter<(Vec<usize>, Values<'a>)>,
    device: Device,
    error: Option<String>,
    index: usize,
}

impl Unpack<'_> {
    fn read<const D: usize>(&mut self, want: [usize; D]) -> Result<TensorData, String> {
        let (dims, values) = self.params.next().ok_or_else(|| {
            format!(
                "f16 pack holds {} parameters but the model has more (different architecture?)",
                self.index
            )
        })?;
        if dims.len() != D {
            return Err(format!(
                "parameter {} has rank {} in the file but {D} in the model",
                self.index,
                dims.len()
            ));
        }
        if dims != want {
            return Err(format!(
                "parameter {} has shape {dims:?} in the file but {want:?} in the model",
                self.index
            ));
        }
        Ok(TensorData::new(values.to_f32(), dims))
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

/// Loads an f16 pack written by [`pack_f16`] (or its v1 form) into `model` (same architecture)
/// on `device`.
pub fn unpack_f16<M: Module>(model: M, bytes: &[u8], device: &Device) -> Result<M, String> {
    if !(bytes.starts_with(F16_MAGIC) || bytes.starts_with(F16_MAGIC_V1)) {
        return Err("not an f16 parameter pack (bad magic)".into());
    }
    let params = parse(bytes)?;
    let total = params.len();
    let mut u = Unpack {
        params: params.into_iter(),
        device: device.clone(),
        error: None,
        index: 0,
    };
    let model = model.map(&mut u);
    if let Some(e) = u.error {
        return Err(e);
    }
    if u.index != total {
        return Err(format!(
            "f16 pack has {total} parameters but the model {} (different architecture?)",
            u.index
        ));
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::config::SmartConfig;
    use crate::smart::Smart;
    use std::io::Write;

    /// Every float parameter, flattened in visit order.
    struct Flatten(Vec<f32>);

    impl ModuleVisitor for Flatten {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data = param.val().into_data().convert::<f32>();
            self.0.extend(data.iter::<f32>());
        }
    }

    fn values(m: &Smart) -> Vec<f32> {
        let mut v = Flatten(Vec::new());
        m.visit(&mut v);
        v.0
    }

    /// The v1 layout: per parameter its shape, then interleaved little-endian halves.
    struct PackV1(Vec<u8>);

    impl ModuleVisitor for PackV1 {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val();
            self.0.extend_from_slice(&(D as u32).to_le_bytes());
            for d in t.dims() {
                self.0.extend_from_slice(&(d as u64).to_le_bytes());
            }
            for v in t.into_data().convert::<f32>().iter::<f32>() {
                self.0
                    .extend_from_slice(&f16::from_f32(v).to_bits().to_le_bytes());
            }
        }
    }

    fn gzip_len(bytes: &[u8]) -> usize {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(bytes).expect("gzip");
        e.finish().expect("gzip").len()
    }

    /// v2 packs round-trip to the f16-rounded values, v1 packs load to the same model, and the
    /// byte planes gzip at least 4 % smaller than the interleaved halves (nano at its seeded
    /// init; the shipped trained nano gains 7 %).
    #[test]
    fn byte_planes_round_trip_read_v1_and_gzip_smaller() {
        let device = default_device().expect("backend");
        let cfg = SmartConfig::nano();
        let m = Smart::seeded(&cfg, &device, 3);
        let want: Vec<f32> = values(&m)
            .into_iter()
            .map(|v| f16::from_f32(v).to_f32())
            .collect();

        let v2 = pack_f16(&m);
        assert!(v2.starts_with(F16_MAGIC));
        let got = unpack_f16(Smart::seeded(&cfg, &device, 4), &v2, &device).expect("v2");
        assert_eq!(values(&got), want);

        let mut v1 = PackV1(F16_MAGIC_V1.to_vec());
        m.visit(&mut v1);
        let got = unpack_f16(Smart::seeded(&cfg, &device, 4), &v1.0, &device).expect("v1");
        assert_eq!(values(&got), want);

        assert_eq!(
            v1.0.len() + 4,
            v2.len(),
            "same payload, plus the parameter count"
        );
        let (g1, g2) = (gzip_len(&v1.0), gzip_len(&v2));
        println!("nano f16 pack gzip'd: interleaved {g1} B, byte planes {g2} B");
        assert!((g2 as f64) < 0.96 * g1 as f64, "{g2} vs {g1}");
    }

    /// Truncation, trailing bytes, a bad magic and another architecture are errors that say
    /// which, never a panic.
    #[test]
    fn a_damaged_or_foreign_pack_is_an_error_naming_the_fault() {
        let device = default_device().expect("backend");
        let cfg = SmartConfig::tiny();
        let fresh = || Smart::seeded(&cfg, &device, 1);
        let good = pack_f16(&fresh());
        let err = |bytes: &[u8]| match unpack_f16(fresh(), bytes, &device) {
            Ok(_) => panic!("accepted a bad pack of {} bytes", bytes.len()),
            Err(e) => e,
        };
        for cut in [4, 10, 40, good.len() / 2, good.len() - 1] {
            let e = err(&good[..cut]);
            assert!(
                e.contains("ends inside") || e.contains("bad magic"),
                "{cut}: {e}"
            );
        }
        let mut longer = good.clone();
        longer.push(0);
        assert!(
            err(&longer).contains("1 bytes left over"),
            "{}",
            err(&longer)
        );
        assert!(err(b"PK\x03\x04 not a pack").contains("bad magic"));
        let other = pack_f16(&Smart::seeded(&SmartConfig::nano(), &device, 1));
        let e = err(&other);
        assert!(
            e.contains("in the file but") || e.contains("parameters"),
            "{e}"
        );
    }
}
