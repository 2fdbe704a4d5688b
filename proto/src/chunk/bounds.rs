//! Magnitude bounds on every value of an inbound chunk.
//!
//! Finite is not enough: a `reward` of 3e38 or a `log_pi` of −1e30 is finite, passes a NaN
//! check and still overflows the loss. Each bound below is orders of magnitude above what any
//! honest actor of a supported env produces, so it never refuses real data, and low enough that
//! sums over a whole rollout and squares in the value loss stay far inside f32 range.

/// |observation| (raw or normalised). Normalised observations are clipped to ±10 (SB3's
/// `clip_obs`); raw ones of the supported envs (one-hot corridor cells, CartPole state, MuJoCo
/// positions and velocities) stay below ~1e3. Squared: 1e12, well inside f32.
pub const MAX_ABS_OBS: f32 = 1e6;

/// |reward| per step, raw or normalised. Normalised rewards are clipped to ±10; raw per-step
/// rewards of the supported envs are O(10) (MuJoCo forward rewards, ±1 on the corridor). A
/// million-step episode of 1e6 rewards sums to 1e12, still exact enough in f64 and finite in f32.
pub const MAX_ABS_REWARD: f32 = 1e6;

/// |V(s, z)| and |Vnext|, the actor's copy of the learner's value head: discounted returns of
/// the supported envs stay below ~1e4 (HalfCheetah with γ = 0.98 is ~1e3).
pub const MAX_ABS_VALUE: f32 = 1e6;

/// |recurrent state| (`state0`, ppo-lstm's LSTM h and c): h = o·tanh(c) lies in (−1, 1), and
/// |c_t| ≤ |c_{t−1}| + 1 (c_t = f·c_{t−1} + i·g with f, i ∈ (0, 1), |g| < 1) grows by less
/// than 1 per step since the last reset, so an honest actor stays below the episode length.
pub const MAX_ABS_STATE: f32 = 1e6;
/// |action| for a Box space, before the env's clipping: a Gaussian sample around the policy
/// mean, whose honest values are within a few σ of [−1, 1].
pub const MAX_ABS_ACTION: f32 = 1e6;

/// Lowest log π(a | s, z): the log-softmax of f32 logits bottoms out near −1e2, a Gaussian
/// log-density of an in-range action with log σ ≥ −20 over ≤ 20 dims near −1e3.
pub const MIN_LOG_PI: f32 = -1e4;

/// Highest log π(a | s, z) of a discrete action: the log of a probability is ≤ 0; the slack
/// covers f32 rounding of a log-softmax at probability 1.
pub const MAX_LOG_PI_DISCRETE: f32 = 1e-4;

/// Highest log-density of a Box action: a Gaussian density exceeds 1 when σ is small
/// (−log σ − ½ log 2π per dim: about 20 per dim at log σ = −20, 400 over 20 dims).
pub const MAX_LOG_PI_BOX: f32 = 1e4;

/// Tolerance on a probability vector's sum (f32 arithmetic over a few terms, then smoothing).
pub const SUM_TOL: f32 = 1e-3;

/// |mean| of a normaliser report's observation moments: a mean of observations bounded by
/// [`MAX_ABS_OBS`].
pub const MAX_REPORT_OBS_MEAN: f64 = MAX_ABS_OBS as f64;

/// Variance of a normaliser report's observation moments: at most the square of the bound.
pub const MAX_REPORT_OBS_VAR: f64 = MAX_REPORT_OBS_MEAN * MAX_REPORT_OBS_MEAN;

/// |mean| of the discounted-return moments: |r| ≤ [`MAX_ABS_REWARD`] summed with γ ≤ 0.9999
/// (a 1e4 horizon) gives 1e10.
pub const MAX_REPORT_RET_MEAN: f64 = 1e10;

/// Variance of the discounted-return moments: at most the square of their mean bound.
pub const MAX_REPORT_RET_VAR: f64 = MAX_REPORT_RET_MEAN * MAX_REPORT_RET_MEAN;
