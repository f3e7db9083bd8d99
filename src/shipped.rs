//! The colour models and the demo scenario that ship with ripley, and where a run
//! finds them, whatever its working directory and however it was installed.
//!
//! Colour models, the first that applies:
//! 1. `models.dir` when set (config file, `RIPLEY__MODELS__DIR`, `--models-dir`);
//! 2. `$RIPLEY_MODELS_DIR` when set;
//! 3. the first of `./config/models`, `<exe dir>/../share/ripley/models` and
//!    `<exe dir>/models` that holds all four model files;
//! 4. the models built into the binary (the ones shipped in `config/models`).
//!
//! A folder named by a setting (1, 2) must hold the four files: a typo there is an
//! error, not a silent fall-back. The demo scenario, when `cameras.synthetic.scenario`
//! is unset: the first of `./config/scenarios/demo.toml`,
//! `<exe dir>/../share/ripley/scenarios/demo.toml` and `<exe dir>/scenarios/demo.toml`,
//! else the copy built into the binary.

use crate::camera::synthetic::{Scenario, ScenarioError};
use crate::frame::CameraId;
use crate::vision::colour_model::{ColourClass, ColourModel, ColourModelError, model_file_name};
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The environment variable naming a models folder (step 2 of the search).
pub const MODELS_DIR_VAR: &str = "RIPLEY_MODELS_DIR";

/// Where the shipped files sit in the source tree (`config/…`) and in an installed
/// layout (`share/ripley/…`, or beside the executable).
const MODELS_SUBDIR: &str = "models";
const DEMO_SCENARIO_PATH: &str = "scenarios/demo.toml";

/// The model of `camera` and `class` built into the binary (from `config/models`).
fn built_in_model(camera: CameraId, class: ColourClass) -> &'static [u8] {
    match (camera, class) {
        (CameraId::Left, ColourClass::Hand) => include_bytes!("../config/models/left-hand.rcm"),
        (CameraId::Left, ColourClass::Objects) => {
            include_bytes!("../config/models/left-objects.rcm")
        }
        (CameraId::Right, ColourClass::Hand) => include_bytes!("../config/models/right-hand.rcm"),
        (CameraId::Right, ColourClass::Objects) => {
            include_bytes!("../config/models/right-objects.rcm")
        }
    }
}

/// The demo scenario built into the binary.
const BUILT_IN_DEMO: &str = include_str!("../config/scenarios/demo.toml");

/// Why the colour models or the scenario cannot be had.
#[derive(Debug, Error)]
pub enum ShippedError {
    /// A folder named by a setting lacks model files.
    #[error(
        "{setting} = {dir}: no {missing} there (looked only there, since {setting} is set; \
         unset, ripley would look in {searched}, then use its built-in models)"
    )]
    IncompleteModelsDir {
        /// `models.dir` or `RIPLEY_MODELS_DIR`.
        setting: &'static str,
        /// The folder.
        dir: PathBuf,
        /// The missing file names, comma-separated.
        missing: String,
        /// The folders a search would have tried, comma-separated.
        searched: String,
    },
    /// A model file that is there does not load.
    #[error("colour model {path}: {source} (train one with `ripley train`)")]
    Model {
        /// The file.
        path: PathBuf,
        /// Why it does not load.
        source: ColourModelError,
    },
    /// A model built into the binary does not load (a build from a damaged tree).
    #[error("built-in colour model {name}: {source}")]
    BuiltInModel {
        /// Its file name.
        name: String,
        /// Why it does not load.
        source: ColourModelError,
    },
    /// The scenario does not load.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// The places a search looks in besides the configured ones: the working directory,
/// the executable's folder and `$RIPLEY_MODELS_DIR`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SearchPlaces {
    /// The working directory (`./config/…` is looked for under it).
    pub working_dir: PathBuf,
    /// The running executable's folder, if it can be told.
    pub exe_dir: Option<PathBuf>,
    /// The value of `$RIPLEY_MODELS_DIR`, if set and not empty.
    pub models_dir_var: Option<PathBuf>,
}

impl SearchPlaces {
    /// The places of the running process.
    pub fn of_this_process() -> Self {
        let exe_dir = std::env::current_exe()
            .ok()
            .and_then(|exe| exe.parent().map(Path::to_path_buf));
        Self {
            working_dir: std::env::current_dir().unwrap_or_default(),
            exe_dir,
            models_dir_var: std::env::var_os(MODELS_DIR_VAR)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from),
        }
    }

    /// Where a shipped file or folder at `share_path` (`models`, `scenarios/demo.toml`)
    /// may be, in search order.
    fn candidates(&self, share_path: &str) -> Vec<PathBuf> {
        let mut places = vec![self.working_dir.join("config").join(share_path)];
        if let Some(exe_dir) = &self.exe_dir {
            if let Some(prefix) = exe_dir.parent() {
                places.push(prefix.join("share").join("ripley").join(share_path));
            }
            places.push(exe_dir.join(share_path));
        }
        places
    }
}

/// Where the four colour models are read from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelsLocation {
    /// A folder of `<camera>-<class>.rcm` files.
    Dir(PathBuf),
    /// The models built into the binary.
    BuiltIn,
}

impl fmt::Display for ModelsLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelsLocation::Dir(dir) => write!(f, "{}", dir.display()),
            ModelsLocation::BuiltIn => f.write_str("the models built into ripley"),
        }
    }
}

/// The model file names of a folder: every camera and class.
fn model_file_names() -> impl Iterator<Item = (CameraId, ColourClass, String)> {
    CameraId::BOTH.into_iter().flat_map(|camera| {
        ColourClass::ALL
            .into_iter()
            .map(move |class| (camera, class, model_file_name(camera, class)))
    })
}

/// The model files `dir` lacks.
fn missing_models(dir: &Path) -> Vec<String> {
    model_file_names()
        .map(|(_, _, name)| name)
        .filter(|name| !dir.join(name).is_file())
        .collect()
}

/// Finds the colour models: `configured` is `models.dir` (already resolved against
/// the config file's folder or the working directory).
pub fn locate_models(
    configured: Option<&Path>,
    places: &SearchPlaces,
) -> Result<ModelsLocation, ShippedError> {
    let searched = places.candidates(MODELS_SUBDIR);
    let named = configured.map(|dir| ("models.dir", dir)).or_else(|| {
        places
            .models_dir_var
            .as_deref()
            .map(|dir| (MODELS_DIR_VAR, dir))
    });
    if let Some((setting, dir)) = named {
        let missing = missing_models(dir);
        if !missing.is_empty() {
            return Err(ShippedError::IncompleteModelsDir {
                setting,
                dir: dir.to_path_buf(),
                missing: missing.join(", "),
                searched: list(&searched),
            });
        }
        return Ok(ModelsLocation::Dir(dir.to_path_buf()));
    }
    for dir in searched {
        let missing = missing_models(&dir);
        if missing.is_empty() {
            return Ok(ModelsLocation::Dir(dir));
        }
        if dir.is_dir() {
            tracing::warn!(dir = %dir.display(), missing = %missing.join(", "), "models folder skipped: incomplete");
        }
    }
    Ok(ModelsLocation::BuiltIn)
}

fn list(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl ModelsLocation {
    /// The folder, when the models come from one (training saves there).
    pub fn dir(&self) -> Option<&Path> {
        match self {
            ModelsLocation::Dir(dir) => Some(dir),
            ModelsLocation::BuiltIn => None,
        }
    }

    /// Loads the model of `camera` and `class`.
    pub fn load(&self, camera: CameraId, class: ColourClass) -> Result<ColourModel, ShippedError> {
        let name = model_file_name(camera, class);
        match self {
            ModelsLocation::Dir(dir) => {
                let path = dir.join(&name);
                ColourModel::load(&path).map_err(|source| ShippedError::Model { path, source })
            }
            ModelsLocation::BuiltIn => ColourModel::from_bytes(built_in_model(camera, class))
                .map_err(|source| ShippedError::BuiltInModel { name, source }),
        }
    }
}

/// Where a scenario is read from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ScenarioLocation {
    /// A scenario file.
    File(PathBuf),
    /// The demo scenario built into the binary.
    BuiltInDemo,
}

impl fmt::Display for ScenarioLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioLocation::File(path) => write!(f, "{}", path.display()),
            ScenarioLocation::BuiltInDemo => f.write_str("the demo scenario built into ripley"),
        }
    }
}

/// The scenario to play: `configured` (`cameras.synthetic.scenario`, resolved), else
/// the demo scenario found as the module documentation says.
pub fn locate_scenario(configured: Option<&Path>, places: &SearchPlaces) -> ScenarioLocation {
    if let Some(path) = configured {
        return ScenarioLocation::File(path.to_path_buf());
    }
    places
        .candidates(DEMO_SCENARIO_PATH)
        .into_iter()
        .find(|path| path.is_file())
        .map_or(ScenarioLocation::BuiltInDemo, ScenarioLocation::File)
}

impl ScenarioLocation {
    /// Reads and checks the scenario.
    pub fn load(&self) -> Result<Scenario, ShippedError> {
        Ok(match self {
            ScenarioLocation::File(path) => Scenario::load(path)?,
            ScenarioLocation::BuiltInDemo => Scenario::parse(BUILT_IN_DEMO, "demo.toml")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn places(root: &Path) -> SearchPlaces {
        SearchPlaces {
            working_dir: root.join("work"),
            exe_dir: Some(root.join("prefix/bin")),
            models_dir_var: None,
        }
    }

    /// A folder holding copies of the shipped models.
    fn models_at(dir: &Path) {
        std::fs::create_dir_all(dir).unwrap();
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/models");
        for (_, _, name) in model_file_names() {
            std::fs::copy(shipped.join(&name), dir.join(&name)).unwrap();
        }
    }

    #[test]
    fn models_are_searched_in_the_documented_order() {
        let root = tempfile::tempdir().unwrap();
        let root = root.path();
        let places = places(root);
        assert_eq!(
            locate_models(None, &places).unwrap(),
            ModelsLocation::BuiltIn
        );
        models_at(&root.join("prefix/bin/models"));
        assert_eq!(
            locate_models(None, &places).unwrap(),
            ModelsLocation::Dir(root.join("prefix/bin/models"))
        );
        models_at(&root.join("prefix/share/ripley/models"));
        assert_eq!(
            locate_models(None, &places).unwrap(),
            ModelsLocation::Dir(root.join("prefix/share/ripley/models"))
        );
        // An incomplete folder is passed over.
        std::fs::create_dir_all(root.join("work/config/models")).unwrap();
        std::fs::copy(
            root.join("prefix/bin/models/left-hand.rcm"),
            root.join("work/config/models/left-hand.rcm"),
        )
        .unwrap();
        assert_eq!(
            locate_models(None, &places).unwrap(),
            ModelsLocation::Dir(root.join("prefix/share/ripley/models"))
        );
        models_at(&root.join("work/config/models"));
        assert_eq!(
            locate_models(None, &places).unwrap(),
            ModelsLocation::Dir(root.join("work/config/models"))
        );
        let with_var = SearchPlaces {
            models_dir_var: Some(root.join("prefix/bin/models")),
            ..places.clone()
        };
        assert_eq!(
            locate_models(None, &with_var).unwrap(),
            ModelsLocation::Dir(root.join("prefix/bin/models"))
        );
        let configured = root.join("prefix/share/ripley/models");
        assert_eq!(
            locate_models(Some(&configured), &with_var).unwrap(),
            ModelsLocation::Dir(configured)
        );
    }

    #[test]
    fn a_named_folder_without_the_models_is_an_error_listing_the_places() {
        let root = tempfile::tempdir().unwrap();
        let places = places(root.path());
        let nowhere = root.path().join("nowhere");
        let error = locate_models(Some(&nowhere), &places)
            .unwrap_err()
            .to_string();
        assert!(error.starts_with("models.dir = "), "{error}");
        assert!(
            error.contains("left-hand.rcm, left-objects.rcm, right-hand.rcm, right-objects.rcm"),
            "{error}"
        );
        for place in places.candidates("models") {
            assert!(error.contains(&place.display().to_string()), "{error}");
        }
        let with_var = SearchPlaces {
            models_dir_var: Some(nowhere),
            ..places
        };
        let error = locate_models(None, &with_var).unwrap_err().to_string();
        assert!(error.starts_with("RIPLEY_MODELS_DIR = "), "{error}");
    }

    #[test]
    fn built_in_models_are_the_shipped_files_and_load() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/models");
        for (camera, class, name) in model_file_names() {
            let file = std::fs::read(shipped.join(&name)).unwrap();
            assert!(built_in_model(camera, class) == file.as_slice(), "{name}");
            ModelsLocation::BuiltIn.load(camera, class).unwrap();
        }
    }

    #[test]
    fn the_demo_scenario_is_found_or_built_in() {
        let root = tempfile::tempdir().unwrap();
        let places = places(root.path());
        let built_in = locate_scenario(None, &places);
        assert_eq!(built_in, ScenarioLocation::BuiltInDemo);
        let demo = built_in.load().unwrap();
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios/demo.toml");
        assert_eq!(demo, Scenario::load(&shipped).unwrap());
        let installed = root.path().join("prefix/share/ripley/scenarios/demo.toml");
        std::fs::create_dir_all(installed.parent().unwrap()).unwrap();
        std::fs::copy(&shipped, &installed).unwrap();
        assert_eq!(
            locate_scenario(None, &places),
            ScenarioLocation::File(installed)
        );
        let named = Path::new("touch.toml");
        assert_eq!(
            locate_scenario(Some(named), &places),
            ScenarioLocation::File(named.to_path_buf())
        );
    }
}
