//! [`GymEnv`]: one gymnasium env object stepped through the embedded interpreter, behind the
//! same [`Environment`] contract as the native envs (ARCHITECTURE.md, "The gymnasium bridge").
//!
//! Per call one Python method runs (`Bridge.reset`/`Bridge.step` of `bridge.py`) and hands
//! back the flattened observation as float32 bytes, copied straight into the caller's buffer.
//!
//! Python state cannot be serialised, so a checkpoint keeps only what rebuilds the env: its
//! id, spaces, the seed of its first reset and how many resets it has done. A restored env has
//! no Python object yet (the checkpoint is read before the run's imports are installed); the
//! vector env's [`Environment::take_restart_seed`] makes it fresh with `gymnasium.make` and
//! resets it with [`restart_seed`]`(first_seed, resets)`; the episode that was running is
//! dropped.
//!
//! An ALE game (ale_py's `AtariEnv`) gets SB3's Atari preprocessing in Python (`python/soap_rl/atari.py`, shared with the Python package):
//! each step hands back one 84 x 84 frame plus the raw game score and whether the game ended
//! ([`StepOutcome::game`]); the frames are stacked here ([`FrameStack`], 4 by default) into the
//! channel-first `[4, 84, 84]` observation SB3's `VecFrameStack` + `VecTransposeImage` give.
use super::host::{self, Op, SharedHost};
use super::python::{bridge_class, one_line, picture};
use super::settings::params;
use crate::environment::{Action, Environment, GameStep, StepOutcome};
use crate::error::EnvError;
use crate::frame_stack::FrameStack;
use crate::render::Frame;
use crate::space::Space;
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::sync::Arc;

/// One bridged env. Clones share the Python env object (a checkpoint snapshot clones the
/// collector; nothing steps a clone), so a vector env builds each member with [`GymEnv::member`].
#[derive(Clone, Debug)]
pub struct GymEnv {
    /// The id as given (`gym:LunarLander-v3`).
    id: String,
    /// The `Bridge` object; None on an env restored from a checkpoint until it is rebuilt.
    bridge: Option<Backend>,
    observation_space: Space,
    action_space: Space,
    /// Seed of the first seeded reset (SB3: run seed + global env index).
    first_seed: Option<u64>,
    /// Resets done so far, for the restart seed of a restored env.
    resets: u64,
    needs_reset: bool,
    /// A reset that raised: reported by the next [`Environment::take_error`] or `step`.
    failure: Option<String>,
    /// Set on a restored env until the vector env restarts it.
    restart: Option<u64>,
    /// The last frames when observations are stacked (`frame_stack` > 1); the bridge's
    /// observation is then one frame of it.
    stack: Option<FrameStack>,
    /// `[C, H, W]` of one bridged frame when it is a preprocessed Atari screen.
    frame_shape: Option<[usize; 3]>,
    /// Steps carry the game beneath the training episode (an Atari game).
    reports_games: bool,
}

/// The seed a restored env restarts with: distinct from every first-reset seed of the run
/// (`seed + index`) for any number of resets done before the checkpoint.
pub fn restart_seed(first_seed: u64, resets: u64) -> u64 {
    first_seed ^ resets.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

impl GymEnv {
    /// `gymnasium.make(ID, **kwargs)` for `id = "gym:ID"`, after the configured imports, in this
    /// process's interpreter; the spaces are checked here, so an unsupported one fails before
    /// training starts.
    pub fn new(id: &str) -> Result<Self, EnvError> {
        Self::make(id, None)
    }

    /// [`GymEnv::new`] for member `index` of a vector env of `of` envs: in its env host process
    /// when this process hosts its envs ([`host::host_envs`]), else in this process.
    pub fn member(id: &str, index: usize, of: usize) -> Result<Self, EnvError> {
        Self::make(id, host::host_of(index, of))
    }

    fn make(id: &str, host: Option<SharedHost>) -> Result<Self, EnvError> {
        let gym_id = id.strip_prefix(super::GYM_PREFIX).unwrap_or(id);
        let fail = |reason: String| EnvError::Gym {
            id: id.to_owned(),
            reason,
        };
        let settings = params();
        settings.validate().map_err(fail)?;
        let (bridge, described) = match host {
            None => embedded(gym_id, &settings).map_err(fail)?,
            Some(host) => hosted(gym_id, &settings, host).map_err(fail)?,
        };
        let action_space = described.action_space().map_err(fail)?;
        let Described {
            note,
            obs_low: low,
            obs_high: high,
            frame_shape,
            ..
        } = described;
        if let Some(note) = note {
            log_once(note);
        }
        let frame_space = Space::Box { low, high };
        let atari = frame_shape.is_some();
        let depth = settings
            .frame_stack
            .unwrap_or(if atari { ATARI_FRAME_STACK } else { 1 });
        let (observation_space, stack) = stacked(frame_space, depth).map_err(|e| fail(e.to_string()))?;
        Ok(Self {
            id: id.to_owned(),
            bridge: Some(bridge),
            observation_space,
            action_space,
            first_seed: None,
            resets: 0,
            needs_reset: true,
            failure: None,
            restart: None,
            stack,
            frame_shape,
            reports_games: atari,
        })
    }

    /// The id as given (`gym:…`).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Refuses an action outside the env's action space.
    fn check_action(&self, action: Action<'_>) -> Result<(), EnvError> {
        let valid = match (&self.action_space, action) {
            (Space::Discrete(n), Action::Discrete(i)) => i < *n,
            (Space::Box { low, .. }, Action::Continuous(a)) => a.len() == low.len(),
            _ => false,
        };
        if valid {
            Ok(())
        } else {
            Err(EnvError::InvalidAction {
                action: format!("{action:?}"),
                space: self.action_space.clone(),
            })
        }
    }

    fn failed(&self, during: &'static str, message: String) -> EnvError {
        EnvError::EnvFailed {
            id: self.id.clone(),
            env_index: 0,
            during,
            message,
        }
    }
}

/// Where a bridged env's `Bridge` object lives.
#[derive(Debug, Clone)]
enum Backend {
    /// In this process's embedded interpreter.
    Embedded(Arc<Py<PyAny>>),
    /// In an env host process.
    Hosted(Arc<HostedEnv>),
}

/// An env of an env host process, closed there when its last clone drops.
#[derive(Debug)]
struct HostedEnv {
    host: SharedHost,
    env: u32,
}

impl Drop for HostedEnv {
    fn drop(&mut self) {
        // A host that has exited has nothing left to close.
        let _ = host::lock(&self.host).call(Op::Close, self.env, &[]);
    }
}

/// What a `Bridge` says of its env once made (`host.py` sends the same as JSON).
#[derive(Debug, Deserialize)]
struct Described {
    note: Option<String>,
    obs_low: Vec<f32>,
    obs_high: Vec<f32>,
    discrete: bool,
    /// Actions of a discrete space.
    n: usize,
    /// Bounds of a continuous action.
    act_bounds: Option<(Vec<f32>, Vec<f32>)>,
    /// `[C, H, W]` of one preprocessed Atari frame.
    frame_shape: Option<[usize; 3]>,
}

impl Described {
    fn action_space(&self) -> Result<Space, String> {
        if self.discrete {
            return Ok(Space::Discrete(self.n));
        }
        let (low, high) = self.act_bounds.clone().ok_or("a continuous action without bounds")?;
        Ok(Space::Box { low, high })
    }
}

/// The arguments of `Bridge(...)` for `gym_id` under `settings`.
type BridgeArgs<'a> = (&'a str, String, Vec<String>, Option<bool>, Option<bool>);

fn bridge_args<'a>(gym_id: &'a str, settings: &super::GymParams) -> BridgeArgs<'a> {
    (
        gym_id,
        settings.kwargs_json(),
        settings.wrappers.clone(),
        settings.atari,
        settings.terminal_on_life_loss,
    )
}

/// A `Bridge` made in this process's interpreter, and what it says of its env.
fn embedded(gym_id: &str, settings: &super::GymParams) -> Result<(Backend, Described), String> {
    Python::attach(|py| {
        let class = bridge_class(py, &settings.imports)?;
        let bridge = class
            .call1(bridge_args(gym_id, settings))
            .map_err(|e| one_line(py, &e))?;
        let read = || -> PyResult<Described> {
            let discrete: bool = bridge.getattr("discrete")?.extract()?;
            Ok(Described {
                note: bridge.getattr("note")?.extract()?,
                obs_low: bridge.getattr("obs_low")?.extract()?,
                obs_high: bridge.getattr("obs_high")?.extract()?,
                discrete,
                n: if discrete { bridge.getattr("n")?.extract()? } else { 0 },
                act_bounds: if discrete {
                    None
                } else {
                    Some(bridge.getattr("act_bounds")?.extract()?)
                },
                frame_shape: bridge.getattr("frame_shape")?.extract()?,
            })
        };
        let described = read().map_err(|e| one_line(py, &e))?;
        Ok((Backend::Embedded(Arc::new(bridge.unbind())), described))
    })
}

/// A `Bridge` made in the env host process `host`, and what it says of its env.
fn hosted(gym_id: &str, settings: &super::GymParams, host: SharedHost) -> Result<(Backend, Described), String> {
    let request = serde_json::json!({
        "imports": settings.imports,
        "args": bridge_args(gym_id, settings),
    })
    .to_string();
    let mut guard = host::lock(&host);
    let env = guard.next_env();
    let reply = guard.call(Op::New, env, &[request.as_bytes()])?;
    let described: Described =
        serde_json::from_slice(reply).map_err(|e| format!("the env host's description is malformed: {e}"))?;
    drop(guard);
    Ok((Backend::Hosted(Arc::new(HostedEnv { host, env })), described))
}

/// Copies one bridged observation (`bytes`, float32) into `obs`, through the frame stack when
/// there is one: restarted by a reset, shifted by a step.
fn fill(stack: Option<&mut FrameStack>, bytes: &[u8], obs: &mut [f32], reset: bool) -> Result<(), String> {
    match stack {
        Some(stack) => {
            copy_obs(bytes, if reset { stack.restart() } else { stack.shift() })?;
            obs.copy_from_slice(stack.as_slice());
            Ok(())
        }
        None => copy_obs(bytes, obs),
    }
}

/// Why a restored env has no `Bridge` object.
const NOT_REBUILT: &str = "the env restored from the checkpoint could not be rebuilt";

/// Frames per observation of an Atari game unless the config says otherwise (SB3, rl-zoo).
pub const ATARI_FRAME_STACK: usize = 4;

/// The observation space of `depth` stacked frames of `frame` (its bounds repeated, oldest
/// frame first) and the stack itself; no stack for depth 1.
/// Logs a note of the bridge once per process (every env of a run would repeat it).
fn log_once(note: String) {
    static SEEN: std::sync::Mutex<std::collections::BTreeSet<String>> =
        std::sync::Mutex::new(std::collections::BTreeSet::new());
    if SEEN.lock().unwrap_or_else(|e| e.into_inner()).insert(note.clone()) {
        tracing::info!("{note}");
    }
}

fn stacked(frame: Space, depth: usize) -> Result<(Space, Option<FrameStack>), EnvError> {
    if depth == 1 {
        return Ok((frame, None));
    }
    let Space::Box { low, high } = frame else {
        return Err(EnvError::InvalidParameter {
            reason: "frame stacking needs a Box observation".to_owned(),
        });
    };
    let stack = FrameStack::new(depth, low.len())?;
    let repeat = |v: Vec<f32>| v.iter().copied().cycle().take(v.len() * depth).collect::<Vec<_>>();
    Ok((
        Space::Box {
            low: repeat(low),
            high: repeat(high),
        },
        Some(stack),
    ))
}

/// What the bridge's `step` returns: the observation's bytes, the reward, `terminated`,
/// `truncated`, and the game's state for envs that report games.
type StepReturn<'py> = (Bound<'py, PyBytes>, f64, bool, bool, Option<GameStep>);

/// Calls the bridge's `step` with `action` (a continuous action as the raw bytes of its f32s)
/// and reads its return; a Python error becomes its one-line message.
fn step_call<'py>(
    py: Python<'py>,
    bridge: &Bound<'py, PyAny>,
    action: Action<'_>,
    reports_games: bool,
) -> Result<StepReturn<'py>, String> {
    let out = match action {
        Action::Discrete(i) => bridge.call_method1(intern!(py, "step"), (i,)),
        Action::Continuous(a) => {
            // Written straight into the Python bytes object: no Rust buffer per step.
            let raw = PyBytes::new_with(py, std::mem::size_of_val(a), |buf| {
                for (dst, v) in buf.chunks_exact_mut(4).zip(a) {
                    dst.copy_from_slice(&v.to_ne_bytes());
                }
                Ok(())
            })
            .map_err(|e| one_line(py, &e))?;
            bridge.call_method1(intern!(py, "step"), (raw,))
        }
    }
    .map_err(|e| one_line(py, &e))?;
    if reports_games {
        let (bytes, reward, terminated, truncated, score, over): (Bound<'_, PyBytes>, f64, bool, bool, f64, bool) =
            out.extract().map_err(|e| one_line(py, &e))?;
        Ok((bytes, reward, terminated, truncated, Some(GameStep { score, over })))
    } else {
        let (bytes, reward, terminated, truncated): (Bound<'_, PyBytes>, f64, bool, bool) =
            out.extract().map_err(|e| one_line(py, &e))?;
        Ok((bytes, reward, terminated, truncated, None))
    }
}

/// Reads a host's reply to a step (`host.py`'s `STEP_HEAD`, then the observation's bytes).
fn hosted_step(
    reply: &[u8],
    reports_games: bool,
    stack: Option<&mut FrameStack>,
    obs: &mut [f32],
) -> Result<StepOutcome, String> {
    let (head, bytes) = reply
        .split_at_checked(20)
        .ok_or("the env host's step reply is truncated")?;
    let f64_at = |at: usize| f64::from_le_bytes(head[at..at + 8].try_into().expect("8 bytes"));
    let (reward, terminated, truncated, game) = (f64_at(0), head[8] != 0, head[9] != 0, head[10] != 0);
    let game = (reports_games && game).then(|| GameStep {
        score: f64_at(11),
        over: head[19] != 0,
    });
    fill(stack, bytes, obs, false)?;
    Ok(StepOutcome {
        reward,
        terminated,
        truncated,
        game,
    })
}

/// Reads a host's reply to a render: `0`, or `1`, height and width (u32) and the RGB bytes.
fn hosted_picture(reply: &[u8]) -> Result<Option<Frame>, String> {
    match reply {
        [0] => Ok(None),
        [1, rest @ ..] if rest.len() >= 8 => {
            let u32_at = |at: usize| u32::from_le_bytes(rest[at..at + 4].try_into().expect("4 bytes")) as usize;
            Ok(Some(Frame {
                height: u32_at(0),
                width: u32_at(4),
                rgb: rest[8..].to_vec(),
                strip: false,
            }))
        }
        _ => Err("the env host's render reply is malformed".to_owned()),
    }
}

/// Copies the bridge's float32 bytes into `obs`, or says why they do not fit.
fn copy_obs(bytes: &[u8], obs: &mut [f32]) -> Result<(), String> {
    if bytes.len() != obs.len() * 4 {
        return Err(format!(
            "the observation has {} values, the space {}",
            bytes.len() / 4,
            obs.len()
        ));
    }
    for (dst, src) in obs.iter_mut().zip(bytes.chunks_exact(4)) {
        *dst = f32::from_ne_bytes([src[0], src[1], src[2], src[3]]);
    }
    Ok(())
}

impl Environment for GymEnv {
    fn observation_space(&self) -> Space {
        self.observation_space.clone()
    }

    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        let _deadline = super::watchdog::guard(|| format!("a render of {}", self.id));
        let result = match &self.bridge {
            None => Err(NOT_REBUILT.to_owned()),
            Some(Backend::Embedded(bridge)) => {
                let _turn = super::python::one_call();
                Python::attach(|py| {
                    bridge
                        .bind(py)
                        .call_method0(intern!(py, "render"))
                        .and_then(|v| picture(&v))
                        .map_err(|e| one_line(py, &e))
                })
            }
            Some(Backend::Hosted(h)) => host::lock(&h.host)
                .call(Op::Render, h.env, &[])
                .and_then(hosted_picture),
        };
        result.map_err(|message| self.failed("render", message))
    }

    fn action_space(&self) -> Space {
        self.action_space.clone()
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if self.first_seed.is_none() {
            self.first_seed = seed;
        }
        self.resets += 1;
        self.restart = None;
        let _deadline = super::watchdog::guard(|| format!("reset of {} (seed {seed:?})", self.id));
        let stack = self.stack.as_mut();
        let result = match &self.bridge {
            None => Err(NOT_REBUILT.to_owned()),
            Some(Backend::Embedded(bridge)) => {
                let _turn = super::python::one_call();
                Python::attach(|py| {
                    let out = bridge
                        .bind(py)
                        .call_method1(intern!(py, "reset"), (seed,))
                        .map_err(|e| one_line(py, &e))?;
                    let bytes = out.cast::<PyBytes>().map_err(|e| e.to_string())?;
                    fill(stack, bytes.as_bytes(), obs, true)
                })
            }
            Some(Backend::Hosted(h)) => {
                let (given, value) = ([u8::from(seed.is_some())], seed.unwrap_or(0).to_le_bytes());
                let mut host = host::lock(&h.host);
                host.call(Op::Reset, h.env, &[&given, &value])
                    .and_then(|bytes| fill(stack, bytes, obs, true))
            }
        };
        match result {
            Ok(()) => {
                self.needs_reset = false;
                self.failure = None;
            }
            Err(message) => {
                obs.fill(0.0);
                self.needs_reset = true;
                // A failed rebuild's reason (set just before) says more than "no env".
                self.failure.get_or_insert(message);
            }
        }
    }

    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if let Some(message) = self.failure.take() {
            return Err(self.failed("reset", message));
        }
        if self.needs_reset {
            return Err(EnvError::NeedsReset);
        }
        self.check_action(action)?;
        let _deadline = super::watchdog::guard(|| {
            format!(
                "a step of {} (the env first reset with seed {:?})",
                self.id, self.first_seed
            )
        });
        let (stack, reports_games) = (self.stack.as_mut(), self.reports_games);
        let result = match &self.bridge {
            None => Err(NOT_REBUILT.to_owned()),
            Some(Backend::Embedded(bridge)) => {
                let _turn = super::python::one_call();
                Python::attach(|py| -> Result<StepOutcome, String> {
                    let (bytes, reward, terminated, truncated, game) =
                        step_call(py, bridge.bind(py), action, reports_games)?;
                    fill(stack, bytes.as_bytes(), obs, false)?;
                    Ok(StepOutcome {
                        reward,
                        terminated,
                        truncated,
                        game,
                    })
                })
            }
            Some(Backend::Hosted(h)) => {
                // A tag byte, then the index (i64) or the f32s.
                let (index, floats): ([u8; 8], Vec<u8>);
                let (tag, body): (u8, &[u8]) = match action {
                    Action::Discrete(i) => {
                        index = (i as i64).to_le_bytes();
                        (0, &index)
                    }
                    Action::Continuous(a) => {
                        floats = a.iter().flat_map(|v| v.to_le_bytes()).collect();
                        (1, &floats)
                    }
                };
                let mut host = host::lock(&h.host);
                host.call(Op::Step, h.env, &[&[tag], body])
                    .and_then(|reply| hosted_step(reply, reports_games, stack, obs))
            }
        };
        match result {
            Ok(outcome) => {
                self.needs_reset = outcome.done();
                Ok(outcome)
            }
            Err(message) => {
                self.needs_reset = true;
                Err(self.failed("step", message))
            }
        }
    }

    fn take_error(&mut self) -> Option<EnvError> {
        let message = self.failure.take()?;
        Some(self.failed("reset", message))
    }

    fn image_shape(&self) -> Option<[usize; 3]> {
        let [c, h, w] = self.frame_shape?;
        Some([c * self.frame_stack(), h, w])
    }

    fn frame_stack(&self) -> usize {
        self.stack.as_ref().map_or(1, FrameStack::depth)
    }

    fn reports_games(&self) -> bool {
        self.reports_games
    }

    fn take_restart_seed(&mut self, (index, of): (usize, usize)) -> Option<u64> {
        let seed = self.restart.take()?;
        // Rebuilt now, with the run's settings installed; a failure surfaces in the reset.
        match GymEnv::member(&self.id, index, of) {
            Ok(fresh) => self.bridge = fresh.bridge,
            Err(e) => self.failure = Some(e.to_string()),
        }
        Some(seed)
    }
}

/// What a checkpoint keeps of a bridged env.
#[derive(Serialize, Deserialize)]
struct GymEnvState {
    id: String,
    observation_space: Space,
    action_space: Space,
    first_seed: Option<u64>,
    resets: u64,
    /// Absent in checkpoints written before frame stacking (no stack).
    #[serde(default)]
    stack: Option<FrameStack>,
    #[serde(default)]
    frame_shape: Option<[usize; 3]>,
    #[serde(default)]
    reports_games: bool,
}

impl Serialize for GymEnv {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        GymEnvState {
            id: self.id.clone(),
            observation_space: self.observation_space.clone(),
            action_space: self.action_space.clone(),
            first_seed: self.first_seed,
            resets: self.resets,
            stack: self.stack.clone(),
            frame_shape: self.frame_shape,
            reports_games: self.reports_games,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for GymEnv {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let state = GymEnvState::deserialize(deserializer)?;
        Ok(GymEnv {
            id: state.id,
            bridge: None,
            observation_space: state.observation_space,
            action_space: state.action_space,
            first_seed: state.first_seed,
            resets: state.resets,
            needs_reset: true,
            failure: None,
            restart: Some(restart_seed(state.first_seed.unwrap_or(0), state.resets)),
            stack: state.stack,
            frame_shape: state.frame_shape,
            reports_games: state.reports_games,
        })
    }
}
