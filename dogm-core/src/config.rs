//! Loading the workspace's TOML run configs.
//!
//! One file describes a whole run (`configs/*.toml`). It has top-level sections, each owned by
//! one crate: `grid` and `dataset`, `dogm` and `synth` (dogm-core), `labeler`, `net` (dogm-net),
//! `train` (trainer), `eval` (evaluator). Every crate deserialises only its own section(s) with
//! `deny_unknown_fields`; this module checks the top-level names and turns TOML errors into
//! [`ConfigError`]s that name the file, the section and the key.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::error::ConfigError;

/// Top-level section names a config file may contain.
pub const SECTIONS: [&str; 8] = [
    "grid", "dataset", "dogm", "synth", "labeler", "net", "train", "eval",
];

/// A parsed config file, with its path for error messages.
#[derive(Debug, Clone)]
pub struct ConfigFile {
    /// Where it came from (`<inline>` for strings).
    pub path: PathBuf,
    /// The parsed top-level table.
    pub table: toml::Table,
    /// The original text (copied into every output folder).
    pub text: String,
}

impl ConfigFile {
    /// Reads and parses a file; rejects unknown top-level sections.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses TOML text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        for key in table.keys() {
            if !SECTIONS.contains(&key.as_str()) {
                return Err(ConfigError::UnknownSection {
                    path: path.to_path_buf(),
                    section: key.clone(),
                });
            }
        }
        Ok(ConfigFile {
            path: path.to_path_buf(),
            table,
            text: text.to_owned(),
        })
    }

    /// An empty config (every section at its defaults).
    pub fn empty() -> Self {
        ConfigFile {
            path: PathBuf::from("<defaults>"),
            table: toml::Table::new(),
            text: String::new(),
        }
    }

    /// Deserialises one section; a missing section gives `T::default()`.
    pub fn section<T: DeserializeOwned + Default>(&self, name: &str) -> Result<T, ConfigError> {
        match self.table.get(name) {
            None => Ok(T::default()),
            Some(value) => {
                value
                    .clone()
                    .try_into()
                    .map_err(|e: toml::de::Error| ConfigError::Section {
                        path: self.path.clone(),
                        section: name.to_owned(),
                        message: e.to_string(),
                    })
            }
        }
    }

    /// Writes the original text to `dir/config.toml` atomically (every output folder gets a copy).
    pub fn write_copy(&self, dir: &Path) -> Result<(), ConfigError> {
        crate::io::write_atomic(&dir.join("config.toml"), self.text.as_bytes()).map_err(|source| {
            ConfigError::Io {
                path: dir.join("config.toml"),
                source,
            }
        })
    }

    /// Writes `<dir>/config.toml`: the file's own text, or — for a run without a config file
    /// (empty text) — `effective` (the sections the run actually used, defaults filled in)
    /// serialised as TOML under a comment naming `tool`. Every output folder gets one of the two.
    pub fn write_copy_or_effective<T: serde::Serialize>(
        &self,
        dir: &Path,
        effective: &T,
        tool: &str,
    ) -> Result<(), ConfigError> {
        if !self.text.is_empty() {
            return self.write_copy(dir);
        }
        let path = dir.join("config.toml");
        let text = toml::to_string(effective).map_err(|e| ConfigError::Invalid {
            key: "(effective config)".to_owned(),
            message: format!("cannot serialise it for {}: {e}", path.display()),
        })?;
        let out =
            format!("# Effective config of this `{tool}` run (no --config was given).\n{text}");
        crate::io::write_atomic(&path, out.as_bytes())
            .map_err(|source| ConfigError::Io { path, source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Demo {
        a: u32,
    }

    #[test]
    fn unknown_section_is_named() {
        let err = ConfigFile::parse("[bogus]\na = 1\n", Path::new("x.toml"));
        assert!(
            matches!(err, Err(ConfigError::UnknownSection { ref section, .. }) if section == "bogus")
        );
    }

    #[test]
    fn unknown_key_is_named() -> Result<(), ConfigError> {
        let f = ConfigFile::parse("[net]\nb = 1\n", Path::new("x.toml"))?;
        let err = f.section::<Demo>("net");
        let msg = err.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(
            msg.contains("unknown field `b`") && msg.contains("x.toml") && msg.contains("[net]"),
            "{msg}"
        );
        Ok(())
    }

    #[test]
    fn missing_section_is_default() -> Result<(), ConfigError> {
        let f = ConfigFile::parse("", Path::new("x.toml"))?;
        assert_eq!(f.section::<Demo>("net")?, Demo::default());
        Ok(())
    }
}
