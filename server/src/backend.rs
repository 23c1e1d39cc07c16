//! Which solver backend the server's fabrics run on (docs/model.md, "Backends").
//!
//! `auto` takes a hardware GPU adapter when Vulkan offers one and the CPU
//! solver otherwise; `gpu` insists (a software adapter such as Mesa's
//! llvmpipe counts only then: it is slower than the CPU solver); `cpu`
//! never looks. Every fabric of the process shares the one device.

use std::fmt;
use std::str::FromStr;
#[cfg(feature = "gpu")]
use std::sync::Arc;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use twill_sim::{CpuSolver, FabricSpec, Model, SimParams, Solver, SpecResult};

/// The `backend` setting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    #[default]
    Auto,
    Cpu,
    Gpu,
}

impl FromStr for BackendKind {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<BackendKind> {
        Ok(match s {
            "auto" => BackendKind::Auto,
            "cpu" => BackendKind::Cpu,
            "gpu" => BackendKind::Gpu,
            _ => bail!("backend `{s}`: expected auto, cpu or gpu"),
        })
    }
}

/// The backend chosen at start.
#[derive(Clone)]
pub struct Backend {
    #[cfg(feature = "gpu")]
    gpu: Option<Arc<twill_sim::GpuContext>>,
    /// Why `auto` fell back to the CPU, for the start-up log.
    pub fallback: Option<String>,
}

impl fmt::Debug for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.describe())
    }
}

impl Backend {
    pub fn cpu() -> Backend {
        Backend {
            #[cfg(feature = "gpu")]
            gpu: None,
            fallback: None,
        }
    }

    /// Pick the backend `kind` asks for; `gpu` without an adapter is an error.
    pub fn select(kind: BackendKind) -> Result<Backend> {
        match kind {
            BackendKind::Cpu => Ok(Backend::cpu()),
            #[cfg(feature = "gpu")]
            BackendKind::Auto | BackendKind::Gpu => {
                use twill_sim::{AdapterPolicy, GpuContext};
                let policy = if kind == BackendKind::Gpu {
                    AdapterPolicy::AllowSoftware
                } else {
                    AdapterPolicy::Hardware
                };
                match GpuContext::new(policy) {
                    Ok(gpu) => Ok(Backend {
                        gpu: Some(gpu),
                        fallback: None,
                    }),
                    Err(e) if kind == BackendKind::Auto => Ok(Backend {
                        gpu: None,
                        fallback: Some(e.to_string()),
                    }),
                    Err(e) => bail!("--backend gpu: {e}"),
                }
            }
            #[cfg(not(feature = "gpu"))]
            BackendKind::Auto => Ok(Backend {
                fallback: Some("this build has no GPU backend (feature `gpu`)".into()),
            }),
            #[cfg(not(feature = "gpu"))]
            BackendKind::Gpu => {
                bail!("--backend gpu: this build has no GPU backend (feature `gpu`)")
            }
        }
    }

    /// "cpu" or "gpu".
    pub fn name(&self) -> &'static str {
        #[cfg(feature = "gpu")]
        if self.gpu.is_some() {
            return "gpu";
        }
        "cpu"
    }

    /// The adapter's name, on the GPU backend.
    pub fn adapter(&self) -> Option<String> {
        #[cfg(feature = "gpu")]
        if let Some(gpu) = &self.gpu {
            return Some(gpu.adapter_name());
        }
        None
    }

    /// E.g. "gpu on NVIDIA H100 (discrete, Vulkan)" or "cpu, 16 threads".
    pub fn describe(&self) -> String {
        match self.adapter() {
            Some(a) => format!("gpu on {a}"),
            None => format!("cpu, {} threads", rayon::current_num_threads()),
        }
    }

    /// Whether the GPU backend's device was lost: fabrics made from now on
    /// are the CPU's ([`Backend::solver`]).
    pub fn gpu_lost(&self) -> bool {
        #[cfg(feature = "gpu")]
        if let Some(gpu) = &self.gpu {
            return gpu.is_lost();
        }
        false
    }

    /// Loses the GPU device on purpose (fault injection: `TWILL_FAULT=lose-gpu:N`).
    pub fn lose_gpu(&self) {
        #[cfg(feature = "gpu")]
        if let Some(gpu) = &self.gpu {
            gpu.lose();
        }
    }

    /// A new fabric on this backend (on the CPU once the GPU device is
    /// lost, and in a scene that places a body: the WGSL passes do not
    /// collide with bodies yet).
    pub fn solver(
        &self,
        spec: FabricSpec,
        model: Model,
        params: SimParams,
        with_bodies: bool,
    ) -> SpecResult<Box<dyn Solver>> {
        // The WGSL passes are the capped solver's; the faithful one (which
        // every garment runs) is CPU only.
        #[cfg(feature = "gpu")]
        if let Some(gpu) = self
            .gpu
            .as_ref()
            .filter(|g| !g.is_lost() && params.method == twill_sim::Method::Capped && !with_bodies)
        {
            return Ok(Box::new(twill_sim::GpuSolver::new(
                Arc::clone(gpu),
                spec,
                model,
                params,
            )?));
        }
        Ok(Box::new(CpuSolver::new(spec, model, params)?))
    }
}
