use super::*;
use crate::norm;
use crate::TrajectoryChunk;
use soap_common::trajectory::RolloutShape;

fn spec(normalize: bool, n_actions: Option<usize>) -> ChunkSpec {
    ChunkSpec {
        n_options: 2,
        obs_dim: 3,
        act_dim: 1,
        n_actions,
        chunk_steps: 4,
        normalize,
        state_dim: 0,
        state_one_hot: false,
        frame_stack: 0,
        games: false,
    }
}

fn expect() -> Expect {
    Expect { envs: 2..4, version: 3 }
}

fn rollout() -> Rollout {
    let mut r = Rollout::new(RolloutShape {
        n_envs: 2,
        n_steps: 4,
        n_options: 2,
        obs_dim: 3,
        act_dim: 1,
        state_dim: 0,
        frame_stack: 0,
    });
    for (i, x) in r.obs.iter_mut().enumerate() {
        *x = i as f32 * 0.5 - 3.0;
    }
    r.actions.iter_mut().enumerate().for_each(|(i, a)| *a = (i % 2) as f32);
    r.reward.iter_mut().enumerate().for_each(|(i, x)| *x = i as f32 * 0.25);
    r.zeta.fill(0.5);
    r.psi.fill(0.5);
    r.log_pi.fill(-0.7);
    r.value.fill(0.1);
    r.value_next.fill(0.2);
    r.terminated[2] = true;
    r.done[2] = true;
    r.truncated[5] = true;
    r.done[5] = true;
    r.version = 3;
    r
}

const HEADER: Header = Header {
    actor_id: 1,
    seq: 2,
    first_env: 2,
};

/// A report of plausible moments of one chunk's data.
fn report() -> NormStats {
    let mut before = NormStats::new(3);
    before.obs.update(&[0.0; 3]);
    let mut after = before.clone();
    after.obs.update(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    after.ret.update(&[0.5, -0.5]);
    after.since(&before).unwrap()
}

fn good() -> TrajectoryChunk {
    encode(&rollout(), HEADER, Default::default(), None, None, None)
}

fn good_normalized() -> TrajectoryChunk {
    let raw: Vec<f32> = (0..8).map(|i| i as f32 * 10.0).collect();
    encode(
        &rollout(),
        HEADER,
        Default::default(),
        Some(&raw),
        None,
        Some(&report()),
    )
}

fn err(chunk: TrajectoryChunk, spec: &ChunkSpec) -> ChunkError {
    decode(chunk, spec, &expect()).unwrap_err()
}

#[test]
fn round_trip_keeps_every_field() {
    let d = decode(good(), &spec(false, Some(2)), &expect()).unwrap();
    assert_eq!(d.rollout, rollout());
    assert_eq!(d.header, HEADER);
    assert_eq!((d.raw_reward.as_deref(), d.normalizer_report.as_ref()), (None, None));
    assert_eq!(d.raw_reward(), &rollout().reward[..]);

    let d = decode(good_normalized(), &spec(true, Some(2)), &expect()).unwrap();
    assert_eq!(d.rollout, rollout());
    assert_eq!(d.raw_reward()[3], 30.0);
    assert_eq!(d.normalizer_report, Some(report()));
}

#[test]
fn header_and_shape_errors_name_the_field() {
    let s = spec(false, Some(2));
    let future = TrajectoryChunk { version: 4, ..good() };
    assert!(matches!(
        err(future, &s),
        ChunkError::FutureVersion { version: 4, current: 3 }
    ));
    let elsewhere = TrajectoryChunk { first_env: 0, ..good() };
    assert!(matches!(err(elsewhere, &s), ChunkError::EnvRange { first_env: 0, .. }));
    let more = TrajectoryChunk { n_envs: 3, ..good() };
    assert!(matches!(err(more, &s), ChunkError::EnvRange { n_envs: 3, .. }));
    let steps = TrajectoryChunk { n_steps: 5, ..good() };
    assert!(matches!(
        err(steps, &s),
        ChunkError::Shape {
            field: "n_steps",
            got: 5,
            want: 4
        }
    ));
    for field in [
        "obs",
        "actions",
        "reward",
        "zeta",
        "log_pi",
        "psi",
        "value",
        "value_next",
    ] {
        let mut c = good();
        let v = match field {
            "obs" => &mut c.obs,
            "actions" => &mut c.actions,
            "reward" => &mut c.reward,
            "zeta" => &mut c.zeta,
            "log_pi" => &mut c.log_pi,
            "psi" => &mut c.psi,
            "value" => &mut c.value,
            _ => &mut c.value_next,
        };
        let want = v.len();
        v.pop();
        let e = err(c, &s);
        assert_eq!(
            e,
            ChunkError::Shape {
                field,
                got: want - 1,
                want
            },
            "{field}"
        );
    }
    let mut c = good();
    c.terminated = vec![0u8; 7].into();
    assert!(matches!(
        err(c, &s),
        ChunkError::Shape {
            field: "terminated",
            got: 7,
            want: 8
        }
    ));
}

#[test]
fn value_errors_name_the_first_offender() {
    let s = spec(false, Some(2));
    type Corrupt = fn(&mut TrajectoryChunk);
    type Expect = fn(&ChunkError) -> bool;
    let cases: [(Corrupt, Expect); 9] = [
        (
            |c| c.reward[3] = f32::NAN,
            |e| {
                matches!(
                    e,
                    ChunkError::NotFinite {
                        field: "reward",
                        index: 3
                    }
                )
            },
        ),
        (
            |c| c.value[1] = f32::INFINITY,
            |e| {
                matches!(
                    e,
                    ChunkError::NotFinite {
                        field: "value",
                        index: 1
                    }
                )
            },
        ),
        (
            |c| c.zeta[2] = 0.2,
            |e| {
                matches!(
                    e,
                    ChunkError::RowSum {
                        field: "zeta",
                        row: 1,
                        ..
                    }
                )
            },
        ),
        (
            |c| c.psi[5] = 1.5,
            |e| {
                matches!(
                    e,
                    ChunkError::NotAProbability {
                        field: "psi",
                        index: 5,
                        ..
                    }
                )
            },
        ),
        (
            |c| c.zeta[0] = -0.5,
            |e| {
                matches!(
                    e,
                    ChunkError::NotAProbability {
                        field: "zeta",
                        index: 0,
                        ..
                    }
                )
            },
        ),
        (
            |c| c.actions[0] = 2.0,
            |e| {
                matches!(
                    e,
                    ChunkError::Action {
                        index: 0,
                        n_actions: 2,
                        ..
                    }
                )
            },
        ),
        (
            |c| c.actions[1] = 0.5,
            |e| matches!(e, ChunkError::Action { index: 1, .. }),
        ),
        (
            |c| c.log_pi[0] = 0.5,
            |e| {
                matches!(
                    e,
                    ChunkError::OutOfRange {
                        field: "log_pi",
                        index: 0,
                        ..
                    }
                )
            },
        ),
        (
            |c| {
                let mut t = c.terminated.to_vec();
                t[1] = 7;
                c.terminated = t.into();
            },
            |e| {
                matches!(
                    e,
                    ChunkError::Flags {
                        field: "terminated",
                        index: 1,
                        value: 7
                    }
                )
            },
        ),
    ];
    for (i, (corrupt, expected)) in cases.into_iter().enumerate() {
        let mut c = good();
        corrupt(&mut c);
        let e = err(c, &s);
        assert!(expected(&e), "case {i}: {e}");
    }
}

#[test]
fn finite_but_huge_values_are_refused() {
    let discrete = spec(false, Some(2));
    let boxed = spec(false, None);
    type Corrupt = fn(&mut TrajectoryChunk);
    let cases: [(Corrupt, &ChunkSpec, &str); 9] = [
        (|c| c.log_pi[3] = -1e30, &discrete, "log_pi"),
        (|c| c.log_pi[3] = -1e30, &boxed, "log_pi"),
        (|c| c.log_pi[3] = 2e4, &boxed, "log_pi"),
        (|c| c.reward[0] = 3e38, &discrete, "reward"),
        (|c| c.reward[0] = -2e6, &discrete, "reward"),
        (|c| c.obs[7] = 1e7, &discrete, "obs"),
        (|c| c.value[2] = -1e9, &discrete, "value"),
        (|c| c.value_next[2] = 1e9, &discrete, "value_next"),
        (|c| c.actions[0] = 1e7, &boxed, "actions"),
    ];
    for (corrupt, s, field) in cases {
        let mut c = good();
        corrupt(&mut c);
        let e = err(c, s);
        assert!(
            matches!(e, ChunkError::OutOfRange { field: f, .. } if f == field),
            "{field}: {e}"
        );
    }
    // Honest extremes pass: a Gaussian log-density above 1 for Box actions, big raw obs.
    let mut c = good();
    c.log_pi[0] = 50.0;
    c.actions[0] = -3.5;
    c.obs[0] = 9e5;
    decode(c, &boxed, &expect()).unwrap();
}

#[test]
fn raw_rewards_come_iff_the_run_normalises() {
    let e = err(good_normalized(), &spec(false, Some(2)));
    assert!(
        matches!(
            e,
            ChunkError::Shape {
                field: "raw_reward",
                got: 8,
                want: 0
            }
        ),
        "{e}"
    );
    let mut c = good_normalized();
    c.raw_reward.pop();
    let e = err(c, &spec(true, Some(2)));
    assert!(
        matches!(
            e,
            ChunkError::Shape {
                field: "raw_reward",
                got: 7,
                want: 8
            }
        ),
        "{e}"
    );
    let mut c = good_normalized();
    c.raw_reward[2] = 1e20;
    let e = err(c, &spec(true, Some(2)));
    assert!(
        matches!(
            e,
            ChunkError::OutOfRange {
                field: "raw_reward",
                index: 2,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn normaliser_reports_are_bounded_and_checked() {
    let norm = spec(true, Some(2));
    let with = |f: fn(&mut crate::NormStats)| {
        let mut c = good_normalized();
        f(c.normalizer_report.as_mut().unwrap());
        err(c, &norm)
    };
    assert!(matches!(
        with(|m| m.obs.as_mut().unwrap().mean[1] = 1e300),
        ChunkError::NormReport(NormReportError::Mean {
            part: "obs",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        with(|m| m.ret.as_mut().unwrap().mean[0] = -1e300),
        ChunkError::NormReport(NormReportError::Mean {
            part: "ret",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        with(|m| m.obs.as_mut().unwrap().var[0] = 1e300),
        ChunkError::NormReport(NormReportError::Var {
            part: "obs",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        with(|m| m.obs.as_mut().unwrap().var[2] = -1.0),
        ChunkError::NormReport(NormReportError::Var {
            part: "obs",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        with(|m| m.obs.as_mut().unwrap().mean[0] = f64::NAN),
        ChunkError::NormReport(NormReportError::NotFinite { part: "obs", index: 0 })
    ));
    assert!(matches!(
        with(|m| m.obs.as_mut().unwrap().var.push(1.0)),
        ChunkError::NormReport(NormReportError::Structure(crate::norm::NormError::Lengths {
            part: "obs",
            ..
        }))
    ));
    assert!(matches!(
        with(|m| {
            let o = m.obs.as_mut().unwrap();
            o.mean.push(0.0);
            o.var.push(1.0);
        }),
        ChunkError::NormReport(NormReportError::Dim {
            part: "obs",
            got: 4,
            want: 3
        })
    ));
    assert!(matches!(
        with(|m| m.ret.as_mut().unwrap().count = 1e9),
        ChunkError::NormReport(NormReportError::Count { part: "ret", .. })
    ));
    assert!(matches!(
        with(|m| m.obs.as_mut().unwrap().count = 0.0),
        ChunkError::NormReport(NormReportError::Count { part: "obs", .. })
    ));
    assert!(matches!(
        with(|m| m.ret = None),
        ChunkError::NormReport(NormReportError::Structure(_))
    ));
    let mut c = good_normalized();
    c.normalizer_report = None;
    assert!(matches!(
        err(c, &norm),
        ChunkError::NormReport(NormReportError::Missing)
    ));
    let mut c = good();
    c.normalizer_report = Some(norm::to_wire(&report()));
    assert!(matches!(
        err(c, &spec(false, Some(2))),
        ChunkError::NormReport(NormReportError::Unexpected)
    ));
}

/// DAC's `state0` (docs/comparison-algorithms.md, "On the wire: state0"): n floats per env, each env's the one-hot of
/// its
/// previous option or all zeros at an episode start; anything else is refused with the field
/// named, and it round-trips with the rest of the rollout.
#[test]
fn dac_state0_is_a_one_hot_option_per_env() {
    let dac = ChunkSpec {
        state_dim: 2,
        state_one_hot: true,
        ..spec(false, Some(2))
    };
    let mut r = rollout();
    r.shape.state_dim = 2;
    r.state0 = vec![0.0, 1.0, 0.0, 0.0];
    let chunk = encode(&r, HEADER, Default::default(), None, None, None);
    assert_eq!(decode(chunk.clone(), &dac, &expect()).unwrap().rollout, r);

    let short = TrajectoryChunk {
        state0: vec![1.0, 0.0],
        ..chunk.clone()
    };
    assert!(matches!(
        err(short, &dac),
        ChunkError::State0 {
            got: 2,
            n_envs: 2,
            state_dim: 2
        }
    ));
    let nan = TrajectoryChunk {
        state0: vec![0.0, f32::NAN, 0.0, 0.0],
        ..chunk.clone()
    };
    assert!(matches!(
        err(nan, &dac),
        ChunkError::NotFinite {
            field: "state0",
            index: 1
        }
    ));
    for bad in [
        vec![1.0, 1.0, 0.0, 0.0],
        vec![0.0, 0.0, 0.5, 0.5],
        vec![0.0, 0.0, 2.0, 0.0],
    ] {
        let chunk = TrajectoryChunk {
            state0: bad.clone(),
            ..chunk.clone()
        };
        let e = err(chunk, &dac);
        assert!(matches!(e, ChunkError::StateOption { .. }), "{bad:?}: {e}");
    }
    // A run without state refuses any.
    let extra = TrajectoryChunk {
        state0: vec![0.0; 4],
        ..good()
    };
    assert!(matches!(
        err(extra, &spec(false, Some(2))),
        ChunkError::State0 { state_dim: 0, .. }
    ));
}

/// `ppo-lstm` chunks carry the recurrent state each env stream starts from (`state0`, envs ×
/// state_dim): it round-trips, and a wrong length, a NaN or a finite but huge value is refused;
/// a feed-forward run refuses any state0.
#[test]
fn state0_is_checked_for_length_finiteness_and_bounds() {
    const STATE_DIM: usize = 3;
    let recurrent = ChunkSpec {
        state_dim: STATE_DIM,
        ..spec(false, Some(2))
    };
    let with_state = || {
        let mut r = rollout();
        r.shape.state_dim = STATE_DIM;
        r.state0 = (0..2 * STATE_DIM).map(|i| i as f32 * 0.25 - 0.5).collect();
        r
    };
    let chunk = |r: &Rollout| encode(r, HEADER, Default::default(), None, None, None);
    let d = decode(chunk(&with_state()), &recurrent, &expect()).unwrap();
    assert_eq!(d.rollout, with_state());

    let mut short = chunk(&with_state());
    short.state0.pop();
    let e = err(short, &recurrent);
    assert_eq!(
        e,
        ChunkError::State0 {
            got: 5,
            n_envs: 2,
            state_dim: STATE_DIM
        }
    );
    assert!(
        e.to_string().contains("state0 has 5 values, expected 2 envs × 3"),
        "{e}"
    );

    let mut nan = chunk(&with_state());
    nan.state0[4] = f32::NAN;
    assert_eq!(
        err(nan, &recurrent),
        ChunkError::NotFinite {
            field: "state0",
            index: 4
        }
    );
    let mut huge = chunk(&with_state());
    huge.state0[1] = 1e9;
    assert!(matches!(
        err(huge, &recurrent),
        ChunkError::OutOfRange {
            field: "state0",
            index: 1,
            ..
        }
    ));

    // A feed-forward run's chunks have no state; one that sends some is refused.
    let e = err(chunk(&with_state()), &spec(false, Some(2)));
    assert!(
        matches!(
            e,
            ChunkError::State0 {
                got: 6,
                state_dim: 0,
                ..
            }
        ),
        "{e:?}"
    );
    // And a recurrent run refuses a chunk without its state.
    assert!(matches!(err(good(), &recurrent), ChunkError::State0 { got: 0, .. }));
}

/// A run whose env reports games (Atari): chunks carry the game scores in `raw_reward` and a
/// `game_over` byte per step; `episode_ends` is game over, not every (lost-life) done.
fn games_chunk() -> (TrajectoryChunk, Vec<f32>, Vec<bool>) {
    let scores: Vec<f32> = (0..8).map(|i| i as f32 * 100.0).collect();
    // Steps 2 and 5 are done (see `rollout`): the life lost at 2 ends no game, 5 ends one.
    let game_over: Vec<bool> = (0..8).map(|i| i == 5).collect();
    let chunk = encode(
        &rollout(),
        HEADER,
        Default::default(),
        Some(&scores),
        Some(&game_over),
        None,
    );
    (chunk, scores, game_over)
}

fn games_spec() -> ChunkSpec {
    ChunkSpec {
        games: true,
        ..spec(false, Some(2))
    }
}

#[test]
fn game_scores_and_ends_round_trip() {
    let (chunk, scores, game_over) = games_chunk();
    let d = decode(chunk, &games_spec(), &expect()).unwrap();
    assert_eq!(d.rollout, rollout());
    assert_eq!(d.raw_reward(), &scores[..]);
    assert_eq!(d.game_over.as_deref(), Some(&game_over[..]));
    assert_eq!(d.episode_ends(), &game_over[..]);
    // Without games, episodes end at every done.
    let d = decode(good(), &spec(false, Some(2)), &expect()).unwrap();
    assert_eq!((d.game_over.as_deref(), d.episode_ends()), (None, &rollout().done[..]));
    // Normalised and games: the scores are still what returns are summed from.
    let both = ChunkSpec {
        normalize: true,
        ..games_spec()
    };
    let (_, scores, game_over) = games_chunk();
    let c = encode(
        &rollout(),
        HEADER,
        Default::default(),
        Some(&scores),
        Some(&game_over),
        Some(&report()),
    );
    assert_eq!(decode(c, &both, &expect()).unwrap().raw_reward(), &scores[..]);
}

#[test]
fn game_flags_are_checked() {
    let games = games_spec();
    let with = |f: fn(&mut TrajectoryChunk)| {
        let (mut c, ..) = games_chunk();
        f(&mut c);
        c
    };
    // A chunk in which no game ends is fine.
    let none = decode(with(|c| c.game_over = vec![0u8; 8].into()), &games, &expect()).unwrap();
    assert_eq!(none.episode_ends(), &[false; 8]);
    // Game over on a step that is not done (step 3 is not).
    let e = err(
        with(|c| {
            let mut g = c.game_over.to_vec();
            g[3] = 1;
            c.game_over = g.into();
        }),
        &games,
    );
    assert_eq!(e, ChunkError::GameOverWithoutDone { index: 3 });
    let e = err(
        with(|c| {
            let mut g = c.game_over.to_vec();
            g[2] = 2;
            c.game_over = g.into();
        }),
        &games,
    );
    assert_eq!(
        e,
        ChunkError::Flags {
            field: "game_over",
            index: 2,
            value: 2
        }
    );
    let e = err(with(|c| c.game_over = c.game_over.slice(..7)), &games);
    assert_eq!(
        e,
        ChunkError::Shape {
            field: "game_over",
            got: 7,
            want: 8
        }
    );
    // Missing where the run reports games; present where it does not.
    let e = err(with(|c| c.game_over = Default::default()), &games);
    assert_eq!(
        e,
        ChunkError::Shape {
            field: "game_over",
            got: 0,
            want: 8
        }
    );
    let e = err(with(|c| c.raw_reward.clear()), &games);
    assert_eq!(
        e,
        ChunkError::Shape {
            field: "raw_reward",
            got: 0,
            want: 8
        }
    );
    let (c, ..) = games_chunk();
    let e = err(c, &spec(false, Some(2)));
    assert_eq!(
        e,
        ChunkError::Shape {
            field: "game_over",
            got: 8,
            want: 0
        }
    );
}
