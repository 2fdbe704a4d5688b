//! `learner eval --video DIR`: one file per episode with one picture per agent step. The MP4s
//! decode under ffprobe (Debian's ffmpeg, an independent decoder) with as many frames as the
//! episode had steps; the corridor's PNG strips decode with one 48-pixel strip per step.
use soap_tests::{bin, scratch_dir, train};
use std::path::Path;
use std::process::Command;

/// Whether ffmpeg and ffprobe run, else a SKIP line (`make setup` installs them).
fn have_ffmpeg(what: &str) -> bool {
    let runs = |tool: &str| {
        Command::new(tool)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let ok = runs("ffmpeg") && runs("ffprobe");
    if !ok {
        eprintln!("SKIP {what}: ffmpeg/ffprobe not found (make setup installs Debian's ffmpeg)");
    }
    ok
}

/// Runs `learner eval --run-dir DIR --video DIR/video ARGS` and returns eval.json's lengths.
fn eval_with_video(dir: &Path, args: &[&str]) -> Vec<u64> {
    let video = dir.join("video");
    let out = Command::new(bin("learner"))
        .args([
            "eval",
            "--run-dir",
            dir.to_str().unwrap(),
            "--video",
            video.to_str().unwrap(),
        ])
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let eval: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("eval.json")).unwrap()).unwrap();
    eval["lengths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect()
}

/// ffprobe's count of the decoded video frames of `file`.
fn decoded_frames(file: &Path) -> u64 {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_frames"])
        .args([
            "-show_entries",
            "stream=nb_read_frames,codec_name",
            "-of",
            "default=nw=1",
        ])
        .arg(file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("codec_name=h264"), "{text}");
    let count = text
        .lines()
        .find_map(|l| l.strip_prefix("nb_read_frames="))
        .expect("a frame count");
    count.trim().parse().unwrap()
}

#[test]
fn cartpole_episodes_become_mp4s_with_one_frame_per_step() {
    if !have_ffmpeg("CartPole video") {
        return;
    }
    let dir = scratch_dir("video-cartpole");
    train(
        &dir,
        &[
            "--env",
            "CartPole-v1",
            "--algo",
            "ppo",
            "--seed",
            "1",
            "--total-steps",
            "20000",
        ],
    );
    let lengths = eval_with_video(&dir, &["--episodes", "3", "--video-episodes", "2"]);
    assert_eq!(lengths.len(), 3);
    for (k, &len) in lengths.iter().take(2).enumerate() {
        let file = dir.join(format!("video/episode-{k:03}.mp4"));
        assert_eq!(decoded_frames(&file), len, "{}", file.display());
    }
    assert!(
        !dir.join("video/episode-002.mp4").exists(),
        "only the first two episodes"
    );
}

#[test]
fn corridor_episodes_become_png_strips() {
    let dir = scratch_dir("video-corridor");
    train(
        &dir,
        &[
            "--env",
            "corridor-l3",
            "--algo",
            "soap",
            "--seed",
            "1",
            "--total-steps",
            "4096",
        ],
    );
    let lengths = eval_with_video(&dir, &["--episodes", "2"]);
    for (k, &len) in lengths.iter().enumerate() {
        let file = std::fs::File::open(dir.join(format!("video/episode-{k:03}.png"))).unwrap();
        let reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().unwrap();
        let info = reader.info();
        // corridor-l3: 4 columns of 16 pixels, a strip of 3 rows of cells a step.
        assert_eq!((info.width, info.height), (64, 48 * len as u32));
    }
}

/// A game of Breakout through gymnasium's rgb_array render mode (the full 210 × 160 screen).
#[cfg(feature = "gym")]
#[test]
fn a_breakout_game_becomes_one_mp4() {
    if !have_ffmpeg("Breakout video") {
        return;
    }
    let dir = scratch_dir("video-breakout");
    let args = ["--env", "gym:BreakoutNoFrameskip-v4", "--algo", "ppo", "--seed", "1"];
    train(
        &dir,
        &[&args[..], &["--total-steps", "1024", "--set", "ppo.n_envs=2"]].concat(),
    );
    let lengths = eval_with_video(&dir, &["--episodes", "1"]);
    assert_eq!(decoded_frames(&dir.join("video/episode-000.mp4")), lengths[0]);
}

/// A native MuJoCo episode, drawn by gymnasium's renderer (OSMesa) in the native env's state.
#[cfg(all(feature = "mujoco", feature = "gym"))]
#[test]
fn a_native_hopper_episode_becomes_an_mp4_drawn_by_gymnasium() {
    if !have_ffmpeg("Hopper video") {
        return;
    }
    let dir = scratch_dir("video-hopper");
    let args = [
        "--env",
        "Hopper-v5",
        "--algo",
        "ppo",
        "--seed",
        "1",
        "--total-steps",
        "256",
    ];
    train(&dir, &[&args[..], &["--set", "ppo.n_steps=256"]].concat());
    let lengths = eval_with_video(&dir, &["--episodes", "1"]);
    assert_eq!(decoded_frames(&dir.join("video/episode-000.mp4")), lengths[0]);
}
