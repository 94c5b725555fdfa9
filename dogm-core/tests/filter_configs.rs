//! Every preset in `configs/` has a valid `[dogm]` section for its `[grid]`.

use dogm_core::config::ConfigFile;
use dogm_core::filter::{Dogm, DogmConfig};
use dogm_core::grid::GridSpec;

#[test]
fn presets_validate() -> Result<(), Box<dyn std::error::Error>> {
    for name in ["ci", "quick", "paper"] {
        let path = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs"))
            .join(format!("{name}.toml"));
        let file = ConfigFile::load(&path)?;
        let spec: GridSpec = file.section("grid")?;
        spec.validate()?;
        let cfg: DogmConfig = file.section("dogm")?;
        let params = cfg.validate()?;
        assert!(
            file.table.contains_key("dogm"),
            "{name}.toml has no [dogm] section"
        );
        if name == "ci" {
            // Small enough to build an engine in a test.
            Dogm::new(spec, params)?;
        }
    }
    Ok(())
}
