//! `learner status --connect URL [--json]`: the `Status` reply as a table or as JSON.
use crate::cli::StatusArgs;
use anyhow::{Context, Result};
use serde_json::{json, Value};
use soap_proto::{StatusReply, StatusRequest, Transport};

/// Queries the learner and prints its status.
pub fn run(args: &StatusArgs) -> Result<()> {
    let tls_ca = match &args.tls_ca {
        Some(p) => Some(std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?),
        None => None,
    };
    let token = soap_proto::client::read_token(args.token.as_deref(), args.token_file.as_deref())?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let reply = runtime.block_on(async {
        let mut client =
            soap_proto::client::connect(&args.connect, token.as_deref(), tls_ca.as_deref(), 64 << 20).await?;
        let reply = client
            .status(soap_proto::client::unary(StatusRequest {}))
            .await
            .map_err(|s| anyhow::anyhow!("status: {}", s.message()))?;
        anyhow::Ok(reply.into_inner())
    })?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&to_json(&reply)).context("cannot format JSON")?
        );
    } else {
        print!("{}", table(&reply));
    }
    Ok(())
}

fn transport_name(t: i32) -> &'static str {
    match Transport::try_from(t) {
        Ok(Transport::Grpc) => "grpc",
        Ok(Transport::Shm) => "shm",
        _ => "unknown",
    }
}

/// NaN or unset (no episode yet) becomes null, as JSON has no NaN.
fn num(x: impl Into<Option<f64>>) -> Value {
    match x.into() {
        Some(x) if x.is_finite() => json!(x),
        _ => Value::Null,
    }
}

/// The reply with snake_case keys as in the proto.
pub fn to_json(r: &StatusReply) -> Value {
    let l = r.losses.unwrap_or_default();
    json!({
        "run_id": r.run_id, "algo": r.algo, "env": r.env, "mode": r.mode, "finished": r.finished,
        "version": r.version, "env_steps": r.env_steps, "total_steps": r.total_steps, "updates": r.updates,
        "sps": num(r.sps), "ep_return_mean": num(r.ep_return_mean), "ep_len_mean": num(r.ep_len_mean),
        "episodes": r.episodes,
        "losses": {
            "policy_loss": num(l.policy_loss), "value_loss": num(l.value_loss), "entropy": num(l.entropy),
            "approx_kl": num(l.approx_kl), "clipfrac": num(l.clipfrac), "explained_variance": num(l.explained_variance),
        },
        "queue_depth": r.queue_depth, "rejected_chunks": r.rejected_chunks, "stale_chunks": r.stale_chunks,
        "lost_actors": r.lost_actors, "unauthenticated_calls": r.unauthenticated_calls,
        "checkpoints": r.checkpoints, "mean_policy_lag": num(r.mean_policy_lag),
        "skipped_minibatches": r.skipped_minibatches,
        "actors": r.actors.iter().map(|a| json!({
            "id": a.id, "name": a.name, "host": a.host, "transport": transport_name(a.transport),
            "envs": a.envs, "first_env": a.first_env, "steps": a.steps, "last_seen_s": num(a.last_seen_s),
            "policy_lag": a.policy_lag, "connected": a.connected, "chunks": a.chunks, "rejected": a.rejected,
            "left_reason": a.left_reason, "slices": a.slices.iter().map(|s| json!({"first_env": s.first_env, "n_envs": s.n_envs})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}

/// `s` without control characters (a learner strips them too; this guards the terminal against
/// an old or hostile one), cut to `width` characters.
fn printable(s: &str, width: usize) -> String {
    s.chars().filter(|c| !c.is_control()).take(width).collect()
}

/// The env slices an actor steps, e.g. `0-1,4`.
fn slices(a: &soap_proto::ActorRow) -> String {
    a.slices
        .iter()
        .map(|s| match s.n_envs {
            1 => s.first_env.to_string(),
            n => format!("{}-{}", s.first_env, s.first_env + n - 1),
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// A fixed-width summary and one row per actor.
pub fn table(r: &StatusReply) -> String {
    let l = r.losses.unwrap_or_default();
    let mut out = format!(
        "run {}  {} on {}  ({}{})\n\
         version {}  env steps {}/{}  updates {}  sps {:.0}\n\
         return {:.3}  length {:.1}  episodes {}\n\
         policy_loss {:.4}  value_loss {:.4}  entropy {:.4}  approx_kl {:.4}  clipfrac {:.3}  explained_variance {:.3}\n\
         queue {}  rejected {}  stale {}  lost actors {}  unauthenticated {}  checkpoints {}  mean lag {:.2}\n\n",
        printable(&r.run_id, 128), printable(&r.algo, 32), printable(&r.env, 128), printable(&r.mode, 32),
        if r.finished { ", finished" } else { "" },
        r.version, r.env_steps, r.total_steps, r.updates, r.sps,
        r.ep_return_mean.unwrap_or(f64::NAN), r.ep_len_mean.unwrap_or(f64::NAN), r.episodes,
        l.policy_loss, l.value_loss, l.entropy, l.approx_kl, l.clipfrac, l.explained_variance.unwrap_or(f64::NAN),
        r.queue_depth, r.rejected_chunks, r.stale_chunks, r.lost_actors, r.unauthenticated_calls, r.checkpoints, r.mean_policy_lag,
    );
    out.push_str(&format!(
        "{:>4} {:<20} {:<16} {:<9} {:>5} {:>10} {:>8} {:>9} {:>4} {:>9} {}\n",
        "id", "name", "host", "transport", "envs", "steps", "chunks", "last_seen", "lag", "state", "slices"
    ));
    for a in &r.actors {
        out.push_str(&format!(
            "{:>4} {:<20} {:<16} {:<9} {:>5} {:>10} {:>8} {:>8.1}s {:>4} {:>9} {}\n",
            a.id,
            printable(&a.name, 64),
            printable(&a.host, 64),
            transport_name(a.transport),
            a.envs,
            a.steps,
            a.chunks,
            a.last_seen_s,
            a.policy_lag,
            if a.connected { "connected" } else { "lost" },
            slices(a)
        ));
        if !a.left_reason.is_empty() {
            out.push_str(&format!("     left: {}\n", printable(&a.left_reason, 1000)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every string the learner sends is printed without its control characters: an old or
    /// hostile learner cannot move the cursor or recolour the terminal through the run id, env,
    /// algo, mode, actor names, hosts or leaving reasons.
    #[test]
    fn the_table_prints_no_control_characters_from_the_learner() {
        let evil = "x\u{1b}[2J\u{1b}]0;owned\u{7}\r\ny";
        let reply = StatusReply {
            run_id: evil.into(),
            algo: evil.into(),
            env: evil.into(),
            mode: evil.into(),
            actors: vec![soap_proto::ActorRow {
                name: evil.into(),
                host: evil.into(),
                left_reason: evil.into(),
                ..Default::default()
            }],
            ..Default::default()
        };
        let out = table(&reply);
        assert!(
            !out.contains('\u{1b}') && !out.contains('\u{7}') && !out.contains('\r'),
            "{out:?}"
        );
        assert_eq!(out.matches("x[2J]0;ownedy").count(), 7, "{out}");
    }
}
