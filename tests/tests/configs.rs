//! Every file in `configs/` loads and validates as a whole run: all sections that the trainer,
//! the evaluator and the synthetic generator read, with the cross-section checks (K agreement).

use std::path::{Path, PathBuf};

use dogm_core::config::ConfigFile;
use dogm_core::synth::SynthConfig;
use trainer::run::RunSetup;

fn config_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("configs/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_config_file_is_a_valid_run() {
    let files = config_files();
    let names: Vec<String> = files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    for expected in ["ci.toml", "paper.toml", "quick.toml"] {
        assert!(
            names.iter().any(|n| n == expected),
            "configs/{expected} missing: {names:?}"
        );
    }
    for path in &files {
        let file = ConfigFile::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for section in ["grid", "dataset", "dogm", "labeler", "net", "train", "eval"] {
            assert!(
                file.table.contains_key(section),
                "{}: section [{section}] missing (every preset spells out every section)",
                path.display()
            );
        }
        let setup =
            RunSetup::from_file(file.clone()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(setup.dogm.history_len, setup.net.arch.history_len);
        if file.table.contains_key("synth") {
            let s: SynthConfig = file
                .section("synth")
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            s.validate()
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
}

#[test]
fn the_paper_preset_is_the_papers_setup() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper.toml");
    let setup = RunSetup::from_file(ConfigFile::load(&path).expect("paper.toml loads"))
        .expect("paper.toml is valid");
    // Paper §IV-A: 100 m × 100 m at 0.2 m (500 × 500 cells), K = 4 maps, 2 s → 20 s segments.
    assert_eq!(setup.grid.side(), 500);
    assert_eq!(setup.dogm.history_len, 4);
    assert_eq!(setup.train.stages_s.first(), Some(&2.0));
    assert_eq!(setup.train.stages_s.last(), Some(&20.0));
}

#[test]
fn an_unknown_key_is_named() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ci.toml");
    let text = std::fs::read_to_string(&path).expect("ci.toml reads");
    let bad = text.replace("[train]\n", "[train]\nepochs_per_stag = 3\n");
    assert_ne!(bad, text, "the [train] header is where the test expects it");
    let file = ConfigFile::parse(&bad, &path).expect("still TOML");
    let msg = RunSetup::from_file(file)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        msg.contains("epochs_per_stag") && msg.contains("ci.toml"),
        "{msg}"
    );
}
