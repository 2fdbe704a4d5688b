//! `learner inspect`, black-box, against the corridor's rules: a SOAP run that solves corridor-l3
//! is tabulated per colour; the visit counts are what an episode of L + 1 steps implies, the
//! return is (yellow − grey) / episodes, every distribution sums to 1, and the memory is visible
//! as the two cues reaching the white cells with beliefs that answer differently.
use soap_envs::corridor::Corridor;
use soap_tests::{corridor_l3_soap, learner, scratch_dir, train};

/// The corridor's colour codes as the observation carries them.
const WHITE: f64 = Corridor::WHITE as f64;
const BLUE: f64 = Corridor::BLUE as f64;
const RED: f64 = Corridor::RED as f64;
const YELLOW: f64 = Corridor::YELLOW as f64;
const GREY: f64 = Corridor::GREY as f64;
const UP: usize = Corridor::UP;

fn close(x: f64, y: f64) -> bool {
    (x - y).abs() < 1e-4
}

#[test]
fn inspect_tabulates_a_solved_corridor_per_colour() {
    let dir = scratch_dir("inspect-l3");
    train(&dir, &corridor_l3_soap(&["--total-steps", "8000", "--seed", "1"]));
    let episodes = 300u64;
    let o = learner(&[
        "inspect",
        "--run-dir",
        dir.to_str().unwrap(),
        "--episodes",
        &episodes.to_string(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "inspect: {}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("soap corridor-l3: 300 episodes (sampled actions)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("ζ on arrival by the episode's first observation"),
        "{stdout}"
    );

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("inspect.json")).unwrap()).unwrap();
    let table = &report["table"];
    let (n, a_len) = (table["n_options"].as_u64().unwrap() as usize, 2usize);
    assert_eq!(n, 4, "the paper's four options");
    assert_eq!(table["n_actions"], 2);
    let rows = table["rows"].as_array().unwrap();
    let colour = |r: &serde_json::Value| r["obs"][0].as_f64().unwrap();
    let visits = |c: f64| -> u64 {
        rows.iter()
            .filter(|r| colour(r) == c)
            .map(|r| r["visits"].as_u64().unwrap())
            .sum()
    };
    // Every episode: the cue, two white cells (L − 1 = 2), then up or down: 4 steps.
    assert_eq!(visits(BLUE) + visits(RED), episodes);
    assert_eq!(visits(WHITE), 2 * episodes);
    assert_eq!(visits(YELLOW) + visits(GREY), episodes);
    assert_eq!(table["untabulated_visits"], 0);
    assert!(rows.len() <= 5, "five colours at most");
    let ret = report["return_mean"].as_f64().unwrap();
    let by_colour = (visits(YELLOW) as f64 - visits(GREY) as f64) / episodes as f64;
    assert!(
        close(ret, by_colour),
        "return {ret} is +1 per yellow and −1 per grey ({by_colour})"
    );
    assert!(ret >= 0.8, "the run solves corridor-l3: {ret}");

    let f = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    for r in rows {
        let (pi, zeta, psi) = (f(&r["pi"]), f(&r["zeta"]), f(&r["psi"]));
        assert_eq!(
            (pi.len(), zeta.len(), psi.len(), f(&r["values"]).len()),
            (n * a_len, n, n * n, n)
        );
        assert!(
            pi.chunks(a_len).all(|p| close(p.iter().sum(), 1.0)),
            "π(·|s,z) sums to 1"
        );
        assert!(psi.chunks(n).all(|p| close(p.iter().sum(), 1.0)), "Ψ[z,·] sums to 1");
        assert!(close(zeta.iter().sum(), 1.0), "ζ sums to 1");
    }
    // At the cue every episode starts from ζ = 1/n.
    let cue = rows.iter().find(|r| colour(r) == BLUE).unwrap();
    assert!(f(&cue["zeta"]).iter().all(|&z| close(z, 0.25)));

    // The memory: the mixture's answer at the white cells, by the episode's cue.
    let white = rows.iter().find(|r| colour(r) == WHITE).unwrap();
    let pi_up: Vec<f64> = f(&white["pi"]).chunks(a_len).map(|p| p[UP]).collect();
    let p_up_after = |cue: f64| -> f64 {
        let g = white["zeta_by_first"]
            .as_array()
            .unwrap()
            .iter()
            .find(|g| colour(&rows[g["first"].as_u64().unwrap() as usize]) == cue)
            .expect("both cues reach the white cells");
        f(&g["zeta"]).iter().zip(&pi_up).map(|(z, p)| z * p).sum()
    };
    let (up_blue, up_red) = (p_up_after(BLUE), p_up_after(RED));
    assert!(
        up_blue > 0.8 && up_red < 0.2,
        "after blue the belief answers up, after red down: P(up) {up_blue:.3} / {up_red:.3}"
    );
}

#[test]
fn inspect_refuses_a_directory_without_a_checkpoint() {
    let dir = scratch_dir("inspect-none");
    std::fs::create_dir_all(&dir).unwrap();
    let o = learner(&["inspect", "--run-dir", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no checkpoint"), "{err}");
}

#[test]
fn inspect_refuses_a_policy_without_a_belief() {
    let dir = scratch_dir("inspect-lstm");
    let mut args = corridor_l3_soap(&["--total-steps", "512"]);
    args[3] = "ppo-lstm";
    train(&dir, &args);
    let o = learner(&["inspect", "--run-dir", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("LSTM policy has no option belief"), "{err}");
}
