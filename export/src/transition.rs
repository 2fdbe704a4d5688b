//! π_ψ(z'|s, a, z) and the causal forward of ζ as operators (ARCHITECTURE.md, "The option
//! policy network", "The causal forward: ζ and α"): the belief a SOAP or PPOEM agent carries
//! into its next step, given the action it took.
use soap_common::model::layout::TransitionLayout;
use soap_common::model::transition::PSI_SMOOTHING;
use soap_common::model::PolicySpec;

use crate::graph::{Attr, Graph};
use crate::layers::{activate, linear, trunk, Params};
use crate::ExportError;

/// π_ψ (B × n × n) at features `feat` for the embedded action `embed` (one-hot or raw):
/// `(1 − 1e−8)·[(1 − g)·I + g·softmax(logits)] + 1e−8/n`.
pub fn psi(
    g: &mut Graph,
    p: Params,
    feat: &str,
    embed: &str,
    spec: &PolicySpec,
    layout: &TransitionLayout,
) -> Result<String, ExportError> {
    let n = spec.n_options as i64;
    let tr = trunk(g, p, feat, &layout.trunk)?;
    let x = g.op("Concat", &[&tr, embed], vec![("axis", Attr::Int(1))]);
    let mut h: Option<String> = None;
    for layer in &layout.mixer {
        let input = match &h {
            None => x.clone(),
            Some(h) => g.op("Concat", &[&x, h], vec![("axis", Attr::Int(1))]),
        };
        let z = linear(g, p, &input, layer)?;
        h = Some(activate(g, &z, layout.activation));
    }
    let m = match &h {
        None => x,
        Some(h) => g.op("Concat", &[&x, h], vec![("axis", Attr::Int(1))]),
    };
    let logits = linear(g, p, &m, &layout.logits)?;
    let logits = g.reshape(&logits, &[-1, n, n]);
    let soft = g.op("Softmax", &[&logits], vec![("axis", Attr::Int(2))]);
    let gate = linear(g, p, &m, &layout.gate)?;
    let bias = g.scalar(spec.switch_bias as f32);
    let gate = g.bin("Add", &gate, &bias);
    let gate = g.op("Sigmoid", &[&gate], vec![]);
    let gate = g.reshape(&gate, &[-1, 1, 1]);
    let (one, eye) = (g.scalar(1.0), eye(g, spec.n_options));
    let stay = g.bin("Sub", &one, &gate);
    let stay = g.bin("Mul", &eye, &stay);
    let switch = g.bin("Mul", &gate, &soft);
    let mixed = g.bin("Add", &stay, &switch);
    let keep = g.scalar((1.0 - PSI_SMOOTHING) as f32);
    let floor = g.scalar((PSI_SMOOTHING / spec.n_options as f64) as f32);
    let kept = g.bin("Mul", &keep, &mixed);
    Ok(g.bin("Add", &kept, &floor))
}

/// ζ_{t+1}(z') = Σ_z ζ_t(z)·π(a_t|s_t,z)·Ψ_t[z,z'] / α_t (eqs. 18–19), from ζ_t (B × n), the
/// per-option probabilities of the taken action (B × n) and Ψ_t (B × n × n, or 1 × n × n).
pub fn zeta_next(g: &mut Graph, zeta: &str, pi_a: &str, psi: &str, n: usize) -> String {
    let w = g.bin("Mul", zeta, pi_a);
    let w = g.unsqueeze(&w, &[1]);
    let un = g.op("MatMul", &[&w, psi], vec![]);
    let un = g.reshape(&un, &[-1, n as i64]);
    let alpha = g.sum(&un, &[1], true);
    g.bin("Div", &un, &alpha)
}

/// The identity (1 × n × n), Ψ without a transition model.
pub fn eye(g: &mut Graph, n: usize) -> String {
    let data = (0..n * n).map(|i| if i / n == i % n { 1.0 } else { 0.0 }).collect();
    g.f32s(&[1, n, n], data)
}
