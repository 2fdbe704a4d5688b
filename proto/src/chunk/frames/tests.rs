//! The frame codec through the whole chunk codec: stacks that follow SB3's `VecFrameStack`
//! rebuild exactly from each frame sent once, across chunk and episode boundaries; anything
//! else falls back to f32s and still round-trips; hostile frames are refused by name.
use crate::chunk::{decode, encode, ChunkError, ChunkSpec, Expect, Header};
use crate::TrajectoryChunk;
use prost::Message;
use soap_common::trajectory::{Rollout, RolloutShape};

const K: usize = 4;
const HEADER: Header = Header {
    actor_id: 1,
    seq: 0,
    first_env: 0,
};

fn spec(frame: usize, n_steps: usize) -> ChunkSpec {
    ChunkSpec {
        n_options: 2,
        obs_dim: K * frame,
        act_dim: 1,
        n_actions: Some(2),
        chunk_steps: n_steps,
        normalize: false,
        state_dim: 0,
        state_one_hot: false,
        frame_stack: K,
        games: false,
    }
}

fn expect(n_envs: usize) -> Expect {
    Expect {
        envs: 0..n_envs,
        version: 0,
    }
}

/// One env's observations over `done.len()` steps as `VecFrameStack` builds them: the stack
/// is zeros but the newest frame at the stream's first step and after each done, else the
/// previous stack shifted by one frame. Frames are bytes that depend on (env, step, position),
/// zeros included.
fn stream(env: usize, frame: usize, done: &[bool]) -> Vec<f32> {
    let mut stack = vec![0.0f32; K * frame];
    let mut out = Vec::with_capacity(done.len() * K * frame);
    for t in 0..done.len() {
        if t == 0 || done[t - 1] {
            stack.fill(0.0);
        } else {
            stack.rotate_left(frame);
        }
        for (j, x) in stack[(K - 1) * frame..].iter_mut().enumerate() {
            *x = ((env * 131 + t * 37 + j * 11) % 256) as f32;
        }
        out.extend_from_slice(&stack);
    }
    out
}

/// Chunk `c` (steps `c·T..(c+1)·T`) of the streams of envs whose done flags are `dones`.
fn chunk_rollout(dones: &[Vec<bool>], frame: usize, n_steps: usize, c: usize) -> Rollout {
    let n_envs = dones.len();
    let mut r = Rollout::new(RolloutShape {
        n_envs,
        n_steps,
        n_options: 2,
        obs_dim: K * frame,
        act_dim: 1,
        state_dim: 0,
        frame_stack: K,
    });
    let steps = c * n_steps..(c + 1) * n_steps;
    for (e, done) in dones.iter().enumerate() {
        let obs = stream(e, frame, done);
        let d = K * frame;
        r.obs[e * n_steps * d..(e + 1) * n_steps * d].copy_from_slice(&obs[steps.start * d..steps.end * d]);
        for (t, s) in steps.clone().enumerate() {
            let i = r.index(e, t);
            // Alternate terminations and truncations: both are dones to the stacks.
            r.terminated[i] = done[s] && s % 2 == 0;
            r.truncated[i] = done[s] && s % 2 == 1;
            r.done[i] = done[s];
        }
    }
    r.actions.iter_mut().enumerate().for_each(|(i, a)| *a = (i % 2) as f32);
    r.zeta.fill(0.5);
    r.psi.fill(0.5);
    r.log_pi.fill(-0.7);
    r
}

/// Done flags of `n_steps` steps set at `at`.
fn dones_at(n_steps: usize, at: &[usize]) -> Vec<bool> {
    (0..n_steps).map(|t| at.contains(&t)).collect()
}

/// Through protobuf bytes and back, as both transports carry a chunk.
fn wire(chunk: &TrajectoryChunk) -> TrajectoryChunk {
    TrajectoryChunk::decode(&chunk.encode_to_vec()[..]).unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

const FRAME: usize = 5;
const T: usize = 6;

/// Three chunks of three envs: env 0 ends episodes mid-chunk (t = 2) and at a chunk's last
/// step (t = 5, so chunk 1 starts an episode); env 1 at chunk 1's first step and the next
/// (a one-step episode) and at the very last step; env 2 never, so its stacks roll across
/// every chunk boundary. Every env's stream starts an episode at chunk 0's first step.
fn episodes() -> Vec<Vec<bool>> {
    vec![
        dones_at(3 * T, &[2, 5, 9]),
        dones_at(3 * T, &[6, 7, 17]),
        dones_at(3 * T, &[]),
    ]
}

#[test]
fn stacks_round_trip_exactly_from_each_frame_once() {
    let dones = episodes();
    let s = spec(FRAME, T);
    for c in 0..3 {
        let r = chunk_rollout(&dones, FRAME, T, c);
        let chunk = encode(&r, HEADER, Default::default(), None, None, None);
        assert!(chunk.obs.is_empty(), "chunk {c}: stacks go as frames");
        assert_eq!(chunk.frames.len(), 3 * (K + T - 1) * FRAME, "chunk {c}");
        let d = decode(wire(&chunk), &s, &expect(3)).unwrap();
        assert_eq!(bits(&d.rollout.obs), bits(&r.obs), "chunk {c}");
        assert_eq!(d.rollout, r, "chunk {c}");
    }
    // The cases the streams were built for are there: chunk 1 of env 0 starts an episode
    // (zeros but the newest frame), env 2's rolls over from chunk 0.
    let r1 = chunk_rollout(&dones, FRAME, T, 1);
    assert!(r1.obs[..(K - 1) * FRAME].iter().all(|&x| x == 0.0));
    let r0 = chunk_rollout(&dones, FRAME, T, 0);
    let last0 = &r0.obs[(3 * T - 1) * K * FRAME..];
    let first1 = &r1.obs[2 * T * K * FRAME..(2 * T + 1) * K * FRAME];
    assert_eq!(&first1[..(K - 1) * FRAME], &last0[FRAME..]);
    assert!(first1[..(K - 1) * FRAME].iter().any(|&x| x != 0.0));
}

#[test]
fn anything_but_byte_stacks_falls_back_to_f32_and_round_trips() {
    let dones = episodes();
    let s = spec(FRAME, T);
    let base = || chunk_rollout(&dones, FRAME, T, 1);
    let frame_elsewhere = |r: &mut Rollout, x: f32| {
        // An older frame of env 1's step 3 (which continues step 2): not the previous newest.
        let i = r.index(1, 3);
        r.obs[i * K * FRAME + FRAME + 1] = x;
    };
    type Spoil = Box<dyn Fn(&mut Rollout)>;
    let cases: Vec<(&str, Spoil)> = vec![
        ("a fraction", Box::new(|r| r.obs[7] = 3.5)),
        ("above 255", Box::new(|r| r.obs[7] = 256.0)),
        ("negative", Box::new(|r| r.obs[7] = -1.0)),
        ("minus zero", Box::new(|r| *r.obs.last_mut().unwrap() = -0.0)),
        ("not the shifted stack", Box::new(move |r| frame_elsewhere(r, 200.0))),
        (
            "not zeros after a done",
            Box::new(|r| {
                // env 0's step 4 follows its done at step 3 (stream step 9).
                let i = r.index(0, 4);
                r.obs[i * K * FRAME] = 1.0;
            }),
        ),
        (
            "normalised",
            Box::new(|r| r.obs.iter_mut().for_each(|x| *x = (*x - 128.0) / 64.0)),
        ),
    ];
    for (what, spoil) in cases {
        let mut r = base();
        spoil(&mut r);
        let chunk = encode(&r, HEADER, Default::default(), None, None, None);
        assert!(chunk.frames.is_empty(), "{what}: f32s");
        assert_eq!(chunk.obs.len(), r.obs.len(), "{what}");
        let d = decode(wire(&chunk), &s, &expect(3)).unwrap();
        assert_eq!(bits(&d.rollout.obs), bits(&r.obs), "{what}");
        assert_eq!(d.rollout, r, "{what}");
    }
}

#[test]
fn hostile_frames_are_refused_by_name() {
    let dones = episodes();
    let s = spec(FRAME, T);
    let r = chunk_rollout(&dones, FRAME, T, 0);
    let good = encode(&r, HEADER, Default::default(), None, None, None);
    let want = 3 * (K + T - 1) * FRAME;
    let err = |c: TrajectoryChunk, s: &ChunkSpec| decode(c, s, &expect(3)).unwrap_err();

    let mut short = good.clone();
    short.frames = short.frames.slice(..want - 1);
    assert_eq!(
        err(short, &s),
        ChunkError::Shape {
            field: "frames",
            got: want - 1,
            want
        }
    );
    let mut long = good.clone();
    long.frames = [&long.frames[..], &[0u8; FRAME][..]].concat().into();
    assert_eq!(
        err(long, &s),
        ChunkError::Shape {
            field: "frames",
            got: want + FRAME,
            want
        }
    );
    // A chunk whose frames were cut to one step's worth per env (k + T − 1 frames expected).
    let mut steps_only = good.clone();
    steps_only.frames = steps_only.frames.slice(..3 * T * FRAME);
    assert!(matches!(err(steps_only, &s), ChunkError::Shape { field: "frames", .. }));
    let both = TrajectoryChunk {
        obs: r.obs.clone(),
        ..good.clone()
    };
    assert_eq!(
        err(both, &s),
        ChunkError::ObsTwice {
            obs: r.obs.len(),
            frames: want
        }
    );
    let neither = TrajectoryChunk {
        frames: Default::default(),
        ..good.clone()
    };
    assert_eq!(
        err(neither, &s),
        ChunkError::Shape {
            field: "obs",
            got: 0,
            want: r.obs.len()
        }
    );
    // A run without frame stacks takes no frames (and an f32 stack of the wrong width fails
    // its own shape check).
    let flat = ChunkSpec {
        frame_stack: 1,
        ..s.clone()
    };
    assert_eq!(
        err(good.clone(), &flat),
        ChunkError::Shape {
            field: "frames",
            got: want,
            want: 0
        }
    );
    // Frames of another frame size: the length no longer fits the run's.
    let other = chunk_rollout(&dones, FRAME + 1, T, 0);
    let c = encode(&other, HEADER, Default::default(), None, None, None);
    assert!(matches!(err(c, &s), ChunkError::Shape { field: "frames", .. }));
    // The untouched chunk passes.
    decode(good, &s, &expect(3)).unwrap();
}

/// Bytes per env step of a 4 × 84 × 84 Atari chunk of 8 envs × 16 steps on the wire, framed
/// and as f32s: each new frame is 7 KB, a whole f32 stack 113 KB.
#[test]
fn atari_chunks_are_an_order_of_magnitude_smaller() {
    const FRAME: usize = 84 * 84;
    let (n_envs, n_steps) = (8, 16);
    let dones: Vec<Vec<bool>> = (0..n_envs).map(|e| dones_at(n_steps, &[3 + e])).collect();
    let r = chunk_rollout(&dones, FRAME, n_steps, 0);
    let framed = encode(&r, HEADER, Default::default(), None, None, None);
    assert!(framed.obs.is_empty());
    let f32s = encode(
        &Rollout {
            shape: RolloutShape {
                frame_stack: 0,
                ..r.shape
            },
            ..r.clone()
        },
        HEADER,
        Default::default(),
        None,
        None,
        None,
    );
    assert!(f32s.frames.is_empty());
    let steps = (n_envs * n_steps) as f64;
    let per_step = |c: &TrajectoryChunk| c.encoded_len() as f64 / steps;
    let (small, big) = (per_step(&framed), per_step(&f32s));
    eprintln!(
        "4x84x84 stacks, {n_envs} envs x {n_steps} steps: {small:.0} bytes/step framed, {big:.0} bytes/step as f32 \
         ({:.1}x smaller; chunk {} vs {} bytes)",
        big / small,
        framed.encoded_len(),
        f32s.encoded_len()
    );
    assert!(big / small >= 10.0, "{small} vs {big} bytes per step");
    // Each step costs its new frame; the first step's history (k − 1 frames per env) is
    // spread over the chunk's steps.
    let frames_per_step = (K + n_steps - 1) as f64 / n_steps as f64;
    assert!(small < frames_per_step * FRAME as f64 + 100.0, "{small}");
    let d = decode(wire(&framed), &spec(FRAME, n_steps), &expect(n_envs)).unwrap();
    assert_eq!(d.rollout, r);
}
