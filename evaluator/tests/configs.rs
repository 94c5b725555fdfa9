//! Every shipped preset parses and validates for the sections this crate (and the labeler) own.

use dogm_core::config::ConfigFile;
use evaluator::EvalConfig;
use labeler::LabelerConfig;

#[test]
fn shipped_presets_have_valid_eval_and_labeler_sections() -> Result<(), Box<dyn std::error::Error>>
{
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut n = 0;
    for name in ["ci.toml", "quick.toml", "paper.toml"] {
        let f = ConfigFile::load(&dir.join(name))?;
        let e: EvalConfig = f.section(EvalConfig::SECTION)?;
        e.validate()?;
        let l: LabelerConfig = f.section(LabelerConfig::SECTION)?;
        l.validate()?;
        assert!(
            f.table.contains_key("eval") && f.table.contains_key("labeler"),
            "{name}"
        );
        n += 1;
    }
    assert_eq!(n, 3);
    Ok(())
}
