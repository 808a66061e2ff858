//! Run-time backend choice.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// CPU (or GPU) backend compiled into this build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Backend {
    /// burn-ndarray (feature `ndarray`, the default).
    Ndarray,
    /// burn-flex (feature `flex`).
    Flex,
    /// wgpu (feature `wgpu`).
    Wgpu,
}

impl Backend {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "ndarray" => Some(Backend::Ndarray),
            "flex" => Some(Backend::Flex),
            "wgpu" => Some(Backend::Wgpu),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Backend::Ndarray => "ndarray",
            Backend::Flex => "flex",
            Backend::Wgpu => "wgpu",
        }
    }

    /// Backends this build was compiled with, default first: flex before ndarray, because
    /// it measures faster (`stopgo train --bench`: 2.3× the training throughput and 3× the
    /// rollout speed of ndarray for nano on 2 cores).
    pub fn available() -> Vec<Backend> {
        let mut v = Vec::new();
        if cfg!(feature = "flex") {
            v.push(Backend::Flex);
        }
        if cfg!(feature = "ndarray") {
            v.push(Backend::Ndarray);
        }
        if cfg!(feature = "wgpu") {
            v.push(Backend::Wgpu);
        }
        v
    }

    /// The default backend of this build.
    pub fn default_available() -> Option<Backend> {
        Self::available().into_iter().next()
    }

    /// The CPU matrix kernels this backend runs on this machine: flex's GEMM takes its AVX-512
    /// kernels where the CPU has them (x86-64 builds carry them, burn-flex `x86-v4`), else
    /// AVX2 + FMA, else its portable ones. `None` where it is not worked out (ndarray, wgpu).
    pub fn matmul_kernels(self) -> Option<&'static str> {
        if self != Backend::Flex {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        {
            // gemm's own run-time check for its AVX-512 kernels
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Some("AVX-512");
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Some("AVX2 + FMA");
            }
        }
        #[cfg(target_arch = "aarch64")]
        return Some("NEON");
        #[allow(unreachable_code)]
        Some("portable")
    }
}

/// The device of a backend, or `None` if this build lacks it.
pub fn device(backend: Backend) -> Option<Device> {
    match backend {
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        // burn-ndarray is deprecated upstream but still our default (issue 6)
        Backend::Ndarray => Some(Device::ndarray()),
        #[cfg(feature = "flex")]
        Backend::Flex => Some(Device::flex()),
        #[cfg(feature = "wgpu")]
        Backend::Wgpu => Some(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
        #[allow(unreachable_patterns)]
        _ => None,
    }
}

/// `n` devices of `backend` for data-parallel training: wgpu takes discrete GPUs 0..n; a CPU
/// backend gives its one device `n` times, and the trainer runs one shard per thread on it
/// (burn's CPU kernels leave most of a second core idle at SMART's small matrix sizes).
pub fn devices(backend: Backend, n: usize) -> Result<Vec<Device>, String> {
    let one =
        device(backend).ok_or_else(|| format!("this build has no {} backend", backend.name()))?;
    match (backend, n) {
        (_, 0) => Err("--devices must be at least 1".into()),
        (_, 1) => Ok(vec![one]),
        #[cfg(feature = "wgpu")]
        (Backend::Wgpu, n) => (0..n)
            .map(|i| {
                let d = Device::wgpu(burn::tensor::DeviceKind::DiscreteGpu(i));
                probe(&d).map(|()| d).map_err(|e| {
                    format!("discrete GPU {i} is not available to wgpu (the log above lists the adapters it found; {e})")
                })
            })
            .collect(),
        (Backend::Flex | Backend::Ndarray, n) => Ok(vec![one; n]),
        #[allow(unreachable_patterns)]
        (b, n) => Err(format!(
            "{n} devices need a GPU backend (--backend wgpu, built with --features wgpu); this \
             build has no {}",
            b.name()
        )),
    }
}

/// Allocates one tensor on `device`; Burn's GPU runtimes panic when a device is missing, so
/// this turns that panic into an error message.
#[cfg(feature = "wgpu")]
fn probe(device: &Device) -> Result<(), String> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let r = std::panic::catch_unwind(|| burn::tensor::Tensor::<1>::zeros([1], device).into_data());
    std::panic::set_hook(hook);
    r.map(|_| ()).map_err(|e| {
        e.downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "device unavailable".into())
    })
}

/// The default device of this build (flex if compiled in, else ndarray, else wgpu).
pub fn default_device() -> Option<Device> {
    Backend::default_available().and_then(device)
}

/// Serialises every use of the backends' random number generators. Burn keeps one RNG per
/// backend for the whole process (`Device::seed` replaces it), so two threads that seed and
/// draw at once would interleave their draws; holding this lock makes seeded sections exact.
pub fn backend_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
