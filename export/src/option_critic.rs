//! The committed option of PPOC and DAC as operators (docs/comparison-algorithms.md, "Acting
//! with a sampled option"): the carried state is the one-hot of the option, or the uniform 1/n
//! that marks an episode start, as in the acting loop.
use soap_common::model::layout::OptionCriticLayout;
use soap_common::model::OptionCritic;

use crate::graph::{Attr, Graph};
use crate::layers::{linear, one_hot, trunk, Params};
use crate::transition::eye;
use crate::ExportError;

/// The option a step acts with and the state it carries on.
pub struct Committed {
    /// The one-hot (B × n) of the option acted with.
    pub acting: String,
    /// The state after the step (B × n): the same one-hot, or for the soap-rl PPOC variant the
    /// option drawn for the next step.
    pub next: String,
}

/// Draws (with Gumbel noise; zero noise gives the mode) the option to act with from the
/// option transition H at `feat`, given the carried state `zeta` (B × n).
pub fn commit(
    g: &mut Graph,
    p: Params,
    feat: &str,
    zeta: &str,
    noise: [&str; 2],
    kind: OptionCritic,
    layout: &OptionCriticLayout,
) -> Result<Committed, ExportError> {
    let n = layout.policy.out;
    let h = trunk(g, p, feat, &layout.trunk)?;
    let omega = linear(g, p, &h, &layout.policy)?;
    let omega = g.op("Softmax", &[&omega], vec![("axis", Attr::Int(1))]);
    let beta = linear(g, p, &h, &layout.beta)?;
    let beta = g.op("Sigmoid", &[&beta], vec![]);
    let beta = g.reshape(&beta, &[0, -1, 1]);
    // An episode start: the carried state is not a one-hot (its largest entry is 1/n ≤ 1/2).
    let top = g.op(
        "ReduceMax",
        &[zeta],
        vec![("axes", Attr::Ints(vec![1])), ("keepdims", Attr::Int(1))],
    );
    let half = g.scalar(0.75);
    let start = g.bin("Less", &top, &half);
    let pick = |g: &mut Graph, probs: &str, noise: &str| {
        let logp = g.op("Log", &[probs], vec![]);
        let score = g.bin("Add", &logp, noise);
        g.argmax(&score, 1)
    };
    if kind.draws_before_acting() {
        // A start switches for sure: every row of H is π_Ω.
        let start3 = g.unsqueeze(&start, &[2]);
        let one = g.scalar(1.0);
        let beta = g.op("Where", &[&start3, &one, &beta], vec![]);
        let hmat = transition(g, &omega, &beta, n);
        let first = g.slice(&hmat, 1, 0, 1);
        let first = g.reshape(&first, &[-1, n as i64]);
        let prev = row_of(g, zeta, &hmat, n);
        let row = g.op("Where", &[&start, &first, &prev], vec![]);
        let z = pick(g, &row, noise[0]);
        let acting = one_hot(g, &z, n);
        Ok(Committed {
            next: acting.clone(),
            acting,
        })
    } else {
        let hmat = transition(g, &omega, &beta, n);
        let drawn = pick(g, &omega, noise[0]);
        let kept = g.argmax(zeta, 1);
        let start1 = g.reshape(&start, &[-1]);
        let z = g.op("Where", &[&start1, &drawn, &kept], vec![]);
        let acting = one_hot(g, &z, n);
        let row = row_of(g, &acting, &hmat, n);
        let next = pick(g, &row, noise[1]);
        let next = one_hot(g, &next, n);
        Ok(Committed { acting, next })
    }
}

/// H[z, z'] = (z = z')·(1 − β_z) + β_z·π_Ω(z'), B × n × n, from π_Ω (B × n) and β (B × w × 1).
fn transition(g: &mut Graph, omega: &str, beta: &str, n: usize) -> String {
    let eye = eye(g, n);
    let one = g.scalar(1.0);
    let stay = g.bin("Sub", &one, beta);
    let stay = g.bin("Mul", &eye, &stay);
    let omega = g.unsqueeze(omega, &[1]);
    let switch = g.bin("Mul", beta, &omega);
    g.bin("Add", &stay, &switch)
}

/// The row of H a one-hot `zeta` (B × n) selects, B × n.
fn row_of(g: &mut Graph, zeta: &str, hmat: &str, n: usize) -> String {
    let z = g.unsqueeze(zeta, &[1]);
    let row = g.op("MatMul", &[&z, hmat], vec![]);
    g.reshape(&row, &[-1, n as i64])
}
