//! What a `gym:ID` env needs besides its id: the modules that register it and its `make`
//! kwargs (a run's config, [`GymParams`]), and where the Python packages live (the machine's,
//! [`python_venv`]).
//!
//! The params are process-wide ([`configure`]): every `make_env("gym:…")` of a run, the
//! config check's probe, the collector's envs, a restored checkpoint's envs, builds the same
//! env, and `make_env` keeps its one-argument contract for the native ids. The learner installs
//! them from its config, an actor from the config the learner sends (ARCHITECTURE.md, "The gymnasium bridge").
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Mutex;

/// The `[gym]` section of a run's config (also spelled `[env] kwargs`/`imports`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GymParams {
    /// Python modules imported before `gymnasium.make` (packages that register their ids on
    /// import: `popgym`, `minigrid`, a test module of one's own); `--gym-import`.
    pub imports: Vec<String>,
    /// Keyword arguments of `gymnasium.make(id, **kwargs)`.
    pub kwargs: toml::Table,
    /// Wrapper classes applied after `make`, innermost first, by dotted path
    /// (`minigrid.wrappers.ImgObsWrapper` drops MiniGrid's text mission).
    pub wrappers: Vec<String>,
    /// SB3's Atari preprocessing (`AtariWrapper` defaults: no-op reset, max-and-skip 4,
    /// episodic life, fire reset, 84 x 84 grayscale, clipped rewards). None: on for every ALE
    /// game (ale_py's `AtariEnv`), off otherwise; `true` on a non-ALE env is an error.
    pub atari: Option<bool>,
    /// Whether losing a life ends a training episode under the Atari preprocessing (SB3's
    /// `AtariWrapper(terminal_on_life_loss)`). None: SB3's default, on; the paper's PPO-LSTM
    /// Atari entry turns it off. An error on an env without the preprocessing.
    pub terminal_on_life_loss: Option<bool>,
    /// Seconds a `reset` or `step` of the env may take before the run stops (a hung env):
    /// the process then says which env and exits 3 ([`super::watchdog`]). None: 300 s; 0:
    /// no deadline.
    pub step_timeout: Option<f64>,
    /// Frames per observation (SB3 `VecFrameStack`, oldest first). None: 4 for a preprocessed
    /// Atari game, 1 (no stacking) otherwise. Must be at least 1. On a non-Atari env the
    /// flattened observations are concatenated (SB3's stacking only for 1-d observations).
    pub frame_stack: Option<usize>,
}

impl GymParams {
    /// No imports and no kwargs: the section is left out of written configs.
    pub fn is_empty(&self) -> bool {
        self.imports.is_empty()
            && self.kwargs.is_empty()
            && self.wrappers.is_empty()
            && self.atari.is_none()
            && self.terminal_on_life_loss.is_none()
            && self.step_timeout.is_none()
            && self.frame_stack.is_none()
    }

    /// The kwargs as a JSON object, how they cross into Python (`json.loads`) and the wire.
    pub fn kwargs_json(&self) -> String {
        serde_json::to_string(&self.kwargs).unwrap_or_else(|_| "{}".to_owned())
    }

    /// Checks what the types do not: a frame stack of at least one frame, a deadline that is
    /// a number of seconds.
    pub fn validate(&self) -> Result<(), String> {
        if self.frame_stack == Some(0) {
            return Err("gym.frame_stack must be at least 1 (1: no stacking)".to_owned());
        }
        match self.step_timeout {
            Some(t) if !(t.is_finite() && t >= 0.0) => Err(format!(
                "gym.step_timeout must be a number of seconds >= 0 (0: no deadline), got {t}"
            )),
            _ => Ok(()),
        }
    }

    /// The deadline of one call into the env (None: none).
    pub fn call_timeout(&self) -> Option<std::time::Duration> {
        match self.step_timeout.unwrap_or(DEFAULT_STEP_TIMEOUT) {
            0.0 => None,
            t => Some(std::time::Duration::from_secs_f64(t)),
        }
    }

    /// The params from their wire form (the kwargs as [`GymParams::kwargs_json`] wrote them);
    /// `atari`, `terminal_on_life_loss` and `frame_stack` are set by the caller afterwards.
    pub fn from_json(imports: Vec<String>, kwargs_json: &str, wrappers: Vec<String>) -> Result<Self, String> {
        let kwargs = if kwargs_json.is_empty() {
            toml::Table::new()
        } else {
            serde_json::from_str(kwargs_json).map_err(|e| format!("gym kwargs are not a JSON object: {e}"))?
        };
        Ok(Self {
            imports,
            kwargs,
            wrappers,
            ..Self::default()
        })
    }
}

/// `gym.step_timeout` when the config says nothing: generous for any real env's step or reset.
pub const DEFAULT_STEP_TIMEOUT: f64 = 300.0;

/// The params every `gym:` env of this process is built with.
static PARAMS: Mutex<Option<GymParams>> = Mutex::new(None);

/// Installs the params of the run this process serves (the learner's config, or the one an
/// actor received); later `gym:` envs are built with them.
pub fn configure(params: &GymParams) {
    super::watchdog::set_timeout(params.call_timeout());
    *PARAMS.lock().unwrap_or_else(|e| e.into_inner()) = Some(params.clone());
}

/// The installed params (empty until [`configure`]).
pub fn params() -> GymParams {
    PARAMS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
        .unwrap_or_default()
}

/// The venv whose site-packages the embedded interpreter adds to `sys.path`, first of:
/// `SOAP_PYTHON_VENV` (the binaries' `--python-venv` sets it), `VIRTUAL_ENV` (an activated
/// venv), and the venv `make` builds (`.build/venv`, baked in at build time as
/// `SOAP_GYM_VENV`). None: only the interpreter's own packages.
pub fn python_venv() -> Option<PathBuf> {
    ["SOAP_PYTHON_VENV", "VIRTUAL_ENV"]
        .into_iter()
        .filter_map(std::env::var_os)
        .find(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| option_env!("SOAP_GYM_VENV").map(PathBuf::from))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kwargs_cross_as_json() {
        let params: GymParams =
            toml::from_str("imports = [\"minigrid\"]\n[kwargs]\nsize = 11\nname = \"x\"\n").unwrap();
        assert_eq!(params.imports, ["minigrid"]);
        let json: serde_json::Value = serde_json::from_str(&params.kwargs_json()).unwrap();
        assert_eq!(json, serde_json::json!({"size": 11, "name": "x"}));
        assert!(GymParams::default().is_empty() && !params.is_empty());
        assert!(toml::from_str::<GymParams>("import = []").is_err(), "typos are errors");
        let back = GymParams::from_json(params.imports.clone(), &params.kwargs_json(), vec![]).unwrap();
        assert_eq!(back, params);
        assert!(GymParams::from_json(vec![], "[1]", vec![]).is_err());
        let atari: GymParams = toml::from_str("atari = false\nframe_stack = 2\n").unwrap();
        assert_eq!((atari.atari, atari.frame_stack), (Some(false), Some(2)));
        assert!(!atari.is_empty() && atari.validate().is_ok());
        let zero: GymParams = toml::from_str("frame_stack = 0").unwrap();
        assert!(zero.validate().unwrap_err().contains("frame_stack"));
    }
}
