//! Run-time backend selection (`--device flex|ndarray|wgpu`).
//!
//! burn 0.22 has no backend generics: a [`burn::tensor::Device`] carries its backend, so the
//! same model code runs on every backend and nothing below this module differs by backend.
//! `flex` (pure-Rust CPU) is always compiled in; `ndarray` (deprecated upstream) and `wgpu`
//! (WGSL shaders; works on the software Vulkan driver lavapipe) are cargo features of dogm-net.
//! Choosing one that is not compiled in gives [`DeviceError::NotCompiled`] naming the feature.

use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::error::DeviceError;

/// A backend, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceChoice {
    /// burn-flex, the CPU default.
    Flex,
    /// burn-ndarray (cargo feature `ndarray`).
    Ndarray,
    /// burn-wgpu on the default adapter (cargo feature `wgpu`).
    Wgpu,
}

impl DeviceChoice {
    /// Every known backend, in the order of the CLI help.
    pub const ALL: [DeviceChoice; 3] = [
        DeviceChoice::Flex,
        DeviceChoice::Ndarray,
        DeviceChoice::Wgpu,
    ];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            DeviceChoice::Flex => "flex",
            DeviceChoice::Ndarray => "ndarray",
            DeviceChoice::Wgpu => "wgpu",
        }
    }

    /// Whether this build contains the backend.
    pub fn is_compiled(self) -> bool {
        match self {
            DeviceChoice::Flex => true,
            DeviceChoice::Ndarray => cfg!(feature = "ndarray"),
            DeviceChoice::Wgpu => cfg!(feature = "wgpu"),
        }
    }

    /// The inference device (no autodiff).
    pub fn device(self) -> Result<Device, DeviceError> {
        match self {
            DeviceChoice::Flex => Ok(Device::flex()),
            DeviceChoice::Ndarray => ndarray_device(),
            DeviceChoice::Wgpu => wgpu_device(),
        }
    }

    /// The training device: the inference device with autodiff enabled.
    pub fn autodiff_device(self) -> Result<Device, DeviceError> {
        Ok(self.device()?.autodiff())
    }
}

#[cfg(feature = "ndarray")]
fn ndarray_device() -> Result<Device, DeviceError> {
    #[allow(deprecated)]
    Ok(Device::ndarray())
}

#[cfg(not(feature = "ndarray"))]
fn ndarray_device() -> Result<Device, DeviceError> {
    Err(DeviceError::NotCompiled {
        name: "ndarray".into(),
        feature: "ndarray".into(),
    })
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device, DeviceError> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device, DeviceError> {
    Err(DeviceError::NotCompiled {
        name: "wgpu".into(),
        feature: "wgpu".into(),
    })
}

impl FromStr for DeviceChoice {
    type Err = DeviceError;

    /// Case-insensitive name: `flex`, `ndarray`, `wgpu`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        DeviceChoice::ALL
            .into_iter()
            .find(|d| d.name() == lower)
            .ok_or_else(|| DeviceError::Unknown(s.to_owned()))
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_case_insensitively() -> Result<(), DeviceError> {
        assert_eq!("flex".parse::<DeviceChoice>()?, DeviceChoice::Flex);
        assert_eq!(" WGPU ".parse::<DeviceChoice>()?, DeviceChoice::Wgpu);
        assert_eq!("NdArray".parse::<DeviceChoice>()?, DeviceChoice::Ndarray);
        assert_eq!(
            "cuda".parse::<DeviceChoice>(),
            Err(DeviceError::Unknown("cuda".into()))
        );
        Ok(())
    }

    #[test]
    fn flex_is_always_available() -> Result<(), DeviceError> {
        assert!(DeviceChoice::Flex.is_compiled());
        let d = DeviceChoice::Flex.autodiff_device()?;
        assert!(d.is_autodiff());
        assert!(!DeviceChoice::Flex.device()?.is_autodiff());
        Ok(())
    }

    #[test]
    fn missing_feature_is_a_clear_error() {
        for d in [DeviceChoice::Ndarray, DeviceChoice::Wgpu] {
            match d.device() {
                Ok(_) => assert!(d.is_compiled()),
                Err(e) => {
                    assert!(!d.is_compiled());
                    let msg = e.to_string();
                    assert!(
                        msg.contains(d.name()) && msg.contains("--features"),
                        "{msg}"
                    );
                }
            }
        }
    }
}
