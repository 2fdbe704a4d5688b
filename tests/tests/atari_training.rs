//! Atari end to end: the NatureCNN option policy acting on real Breakout frames, its
//! rollouts through the frame-deduplicating chunk codec, and a short SOAP run over an actor
//! process whose checkpoint `learner eval` plays.
#![cfg(feature = "gym")]

use soap_common::acting::{Collector, Lanes};
use soap_common::candle_nn::VarMap;
use soap_common::config::ConfigLayers;
use soap_common::model::{Features, InferenceNet, OptionPolicy};
use soap_common::trajectory::Rollout;
use soap_envs::VecEnv;
use soap_proto::chunk::{self, ChunkSpec, Expect, Header};
use soap_tests::cluster::params;
use soap_tests::{bin, progress_columns, scratch_dir, summary, train};

const BREAKOUT: &str = "gym:BreakoutNoFrameskip-v4";

/// Chunks of a Breakout actor (2 envs × 16 steps, a CNN SOAP policy) rebuild on the learner's
/// side to exactly the stacks the actor saw, across chunk boundaries and the episode (life) and
/// game ends inside them, while carrying each frame once.
#[test]
fn breakout_chunks_rebuild_the_actors_stacks_from_single_frames() {
    let config = ConfigLayers::new().flag("env", BREAKOUT).build().unwrap();
    soap_envs::gym::configure(&config.gym);
    let probe = VecEnv::new(BREAKOUT, 1, 0).unwrap();
    assert_eq!(probe.image_shape(), Some([4, 84, 84]));
    let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
    assert_eq!(spec.features, Features::NatureCnn { shape: [4, 84, 84] });
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 3).unwrap();
    let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();

    let (n_envs, steps) = (2, 16);
    let chunk_spec = ChunkSpec {
        n_options: spec.n_options,
        obs_dim: 4 * 84 * 84,
        act_dim: 1,
        n_actions: Some(4),
        chunk_steps: steps,
        normalize: false,
        state_dim: 0,
        state_one_hot: false,
        frame_stack: 4,
        games: true,
    };
    let mut collector = Collector::slice(BREAKOUT, 0, n_envs, spec.n_options, 7).unwrap();
    let mut rollout = Rollout::new(collector.shape(steps));
    assert_eq!(rollout.shape.frame_stack, 4);
    let (mut dones, mut games, mut wire_bytes, mut f32_bytes) = (0, 0, 0usize, 0usize);
    for seq in 0..40u64 {
        collector.collect(&net, &mut rollout).unwrap();
        let wire = chunk::encode(
            &rollout,
            Header {
                actor_id: 1,
                seq,
                first_env: 0,
            },
            Default::default(),
            collector.last_raw_reward(),
            collector.last_game_over(),
            None,
        );
        assert!(wire.obs.is_empty(), "chunk {seq}: the stacks went as frames");
        wire_bytes += prost::Message::encoded_len(&wire);
        f32_bytes += 4 * rollout.obs.len();
        let decoded = chunk::decode(
            wire,
            &chunk_spec,
            &Expect {
                envs: 0..n_envs,
                version: 0,
            },
        )
        .unwrap();
        assert!(decoded.rollout.obs == rollout.obs, "chunk {seq}: rebuilt stacks differ");
        dones += rollout.done.iter().filter(|&&d| d).count();
        games += decoded.game_over.as_ref().unwrap().iter().filter(|&&g| g).count();
    }
    let per_step = wire_bytes as f64 / (40 * n_envs * steps) as f64;
    eprintln!(
        "Breakout chunks: {per_step:.0} bytes per env step on the wire, {:.0} as f32 stacks ({:.1}x); {dones} lives lost, {games} games over",
        f32_bytes as f64 / (40 * n_envs * steps) as f64,
        f32_bytes as f64 / wire_bytes as f64
    );
    assert!(
        dones > games && games >= 1,
        "lives and games ended inside the chunks: {dones} dones, {games} games"
    );
    assert!(per_step < 9_000.0, "about one 7 KB frame per step, got {per_step}");
}

/// A CNN SOAP policy for Breakout, with the run's gym settings installed.
fn breakout_policy() -> InferenceNet {
    let config = ConfigLayers::new().flag("env", BREAKOUT).build().unwrap();
    soap_envs::gym::configure(&config.gym);
    let probe = VecEnv::new(BREAKOUT, 1, 0).unwrap();
    let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 3).unwrap();
    InferenceNet::from_varmap(&spec, &varmap).unwrap()
}

/// Collects `rounds` rollouts of 100 steps with `alone` by itself and with `laned` in 2 lanes,
/// and asserts they record the same; returns the games and the lives that ended.
fn lanes_match(net: &InferenceNet, alone: &mut Collector, laned: &mut Collector, rounds: usize) -> (usize, usize) {
    let mut lanes = Lanes::new(2);
    assert_eq!(lanes.used(laned), 2);
    let mut want = Rollout::new(alone.shape(100));
    let mut got = Rollout::new(laned.shape(100));
    let (mut games, mut lives) = (0, 0);
    for round in 0..rounds {
        alone.collect(net, &mut want).unwrap();
        lanes.collect(laned, net, &mut got).unwrap();
        assert!(got == want, "round {round}: the rollouts differ");
        assert_eq!(laned.last_raw_reward(), alone.last_raw_reward());
        assert_eq!(laned.last_game_over(), alone.last_game_over());
        assert_eq!(laned.last_episodes(), alone.last_episodes(), "round {round}");
        assert_eq!(laned.stats(), alone.stats());
        games += alone.last_episodes().len();
        lives += want.done.iter().filter(|&&d| d).count();
    }
    (games, lives)
}

/// In-process acting in lanes on Breakout (3 envs in 2 lanes, a CNN SOAP policy): the same
/// rollouts, raw scores, game ends and finished games, in the same order, as one collector,
/// across lost lives and whole games.
#[test]
fn breakout_lanes_act_as_one_collector() {
    let net = breakout_policy();
    let n_options = net.spec().n_options;
    let mut alone = Collector::new(BREAKOUT, 3, n_options, 5).unwrap();
    let mut laned = Collector::new(BREAKOUT, 3, n_options, 5).unwrap();
    let (games, lives) = lanes_match(&net, &mut alone, &mut laned, 3);
    assert!(
        games >= 2 && lives > games,
        "games end inside the rollouts: {games} games, {lives} lives"
    );
}

/// Lanes whose envs live in two env host processes act as one collector stepping every env in
/// this process, also after a checkpoint round trip (the restored envs are rebuilt in their
/// lanes' hosts); a host killed mid-run is then an error that names it.
#[test]
fn breakout_lanes_in_env_host_processes_act_as_one_collector() {
    let net = breakout_policy();
    let n_options = net.spec().n_options;
    let mut alone = Collector::new(BREAKOUT, 3, n_options, 5).unwrap();
    soap_envs::gym::host_envs(2).unwrap();
    let mut hosted = Collector::new(BREAKOUT, 3, n_options, 5).unwrap();
    lanes_match(&net, &mut alone, &mut hosted, 2);
    let restore = |c: &Collector| -> Collector { serde_json::from_str(&serde_json::to_string(c).unwrap()).unwrap() };
    let (mut alone, mut hosted) = (restore(&alone), restore(&hosted));
    lanes_match(&net, &mut alone, &mut hosted, 1);
    let hosts = soap_envs::gym::host::pids();
    assert_eq!(hosts.len(), 2, "one host per lane");
    // SAFETY: kill has no memory effects; the pid is the second host's, a child of this process.
    assert_eq!(unsafe { libc::kill(hosts[1] as i32, libc::SIGKILL) }, 0);
    let mut rollout = Rollout::new(hosted.shape(100));
    let err = Lanes::new(2).collect(&mut hosted, &net, &mut rollout).unwrap_err();
    let message = format!("{err:#}");
    assert!(
        message.contains(&format!("the env host process {} was killed by signal 9", hosts[1])),
        "{message}"
    );
    soap_envs::gym::host_envs(0).unwrap();
}

/// SOAP with the paper's CnnPolicy on Breakout for 1024 steps, acting in one actor process over
/// loopback, then `learner eval` plays the checkpoint for a whole game.
#[test]
fn breakout_soap_trains_over_an_actor_process_and_eval_plays_the_checkpoint() {
    let dir = scratch_dir("atari-smoke");
    let args = [
        "--env",
        BREAKOUT,
        "--algo",
        "soap",
        "--seed",
        "1",
        "--total-steps",
        "1024",
        "--set",
        "ppo.n_envs=2",
        "--listen",
        "127.0.0.1:0",
        "--local-actors",
        "1",
    ];
    train(&dir, &args);
    let s = summary(&dir);
    assert_eq!(s["env_steps"], 1024, "{s}");
    assert_eq!(s["updates"], 4, "2 envs x 128 steps per update: {s}");
    assert_eq!(s["learner_backend"], "fast", "SOAP's CNN trains on the fast path: {s}");
    let episodes = s["episodes"].as_u64().unwrap();
    assert!(episodes >= 1, "Breakout games of five lives end within 512 steps: {s}");
    let ret = s["final_return_mean"].as_f64().unwrap();
    assert!(ret.is_finite() && ret >= 0.0, "returns are raw game scores: {s}");

    let out = std::process::Command::new(bin("learner"))
        .args(["eval", "--run-dir", dir.to_str().unwrap(), "--episodes", "1"])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(report["episodes"], 1, "{report}");
    let (ret, len) = (
        report["return_mean"].as_f64().unwrap(),
        report["len_mean"].as_f64().unwrap(),
    );
    assert!(ret >= 0.0 && ret.fract() == 0.0, "a whole game's raw score: {report}");
    assert!(len >= 5.0, "a game spans five lives: {report}");
}

/// A sync SOAP run on Breakout whose two envs are stepped by two actor processes (one env each)
/// ends with exactly the parameters of the in-process run: the acting NatureCNN gives a frame the
/// same features whatever the batch it is acted in, and the learner is the same.
#[test]
fn breakout_sync_local_actors_equal_in_process_bit_for_bit() {
    let args = [
        "--env",
        BREAKOUT,
        "--algo",
        "soap",
        "--seed",
        "2",
        "--total-steps",
        "512",
        "--set",
        "ppo.n_envs=2",
    ];
    let root = scratch_dir("atari-sync-eq");
    let local = root.join("in-process");
    train(&local, &args);
    let actors = root.join("local-actors");
    let mut with_actors = args.to_vec();
    with_actors.extend_from_slice(&["--sync", "--listen", "127.0.0.1:0", "--local-actors", "2"]);
    train(&actors, &with_actors);
    let (a, b) = (params(&local), params(&actors));
    assert_eq!(a.len(), b.len());
    for (name, values) in &a {
        assert!(b[name] == *values, "{name} differs between the two runs");
    }
    assert_eq!(summary(&actors)["env_steps"], 512);
}

/// The baselines and PPOEM take the same CnnPolicy as SOAP (one NatureCNN under every head,
/// `net_arch = []`): each trains two updates on Breakout in-process, on candle, with finite
/// losses, and the first update (at the full learning rate; the linear schedule reaches 0 at the
/// last one, as SB3's does) moves the policy (approx_kl > 0).
#[test]
fn every_algorithm_trains_on_breakout_with_the_nature_cnn() {
    for algo in ["ppo", "ppoem", "ppoc", "dac", "ppo-lstm"] {
        let dir = scratch_dir(&format!("atari-{algo}"));
        let args = [
            "--env",
            BREAKOUT,
            "--algo",
            algo,
            "--seed",
            "3",
            "--total-steps",
            "256",
            "--set",
            "ppo.n_envs=2",
            "--set",
            "ppo.n_steps=64",
            "--set",
            "ppo.batch_size=64",
            "--set",
            "ppo.n_epochs=2",
        ];
        train(&dir, &args);
        let s = summary(&dir);
        assert_eq!(
            (s["env_steps"].as_u64(), s["updates"].as_u64()),
            (Some(256), Some(2)),
            "{algo}: {s}"
        );
        // The fast path covers SOAP, PPOEM and PPO, NatureCNN included; the others train on candle.
        let backend = if ["ppo", "ppoem"].contains(&algo) {
            "fast"
        } else {
            "candle"
        };
        assert_eq!(s["learner_backend"], backend, "{algo}: {s}");
        let progress = progress_columns(&dir);
        assert_eq!(progress["updates"].len(), 2, "{algo}: {progress:?}");
        for name in ["policy_loss", "value_loss", "entropy", "approx_kl"] {
            assert!(
                progress[name].iter().all(|v| v.is_finite()),
                "{algo}: {name} in {progress:?}"
            );
        }
        assert!(
            progress["approx_kl"][0] > 0.0,
            "{algo}: the policy did not move: {progress:?}"
        );
    }
}
