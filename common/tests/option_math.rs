//! Option math against the independent reference vectors (docs/testing.md): the ζ
//! forward and α (paper eqs. 18-19), SOAP's per-option GAE and value targets (eqs. 37-39), GOA
//! (eq. 43) and PPOEM's backward feedback, posterior and GAE (eqs. 20, 26, 28-31).
//!
//! Every `*.json` in `common/tests/data/option_math` (committed with the crate, found through
//! `CARGO_MANIFEST_DIR`, so a clone of this repository alone has them) and, when
//! `SOAP_OPTION_MATH_VECTORS` is set, every `*.json` in that directory too (same format), is run
//! through the f64 path and compared field by field at 1e−9 relative. A missing or empty
//! directory, a missing committed case or a missing field fails the test; nothing is skipped.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::Value;
use soap_common::option_math::{alpha_from, zeta_forward_owned, Backward, StreamInputs, Targets};

/// Relative tolerance the reference vectors are specified to, in f64.
const REL_TOL: f64 = 1e-9;
/// Absolute floor: a quantity that is mathematically 0 (e.g. a Q whose terms cancel) comes out
/// as ±1e−17-ish rounding noise from both implementations, and a pure relative test would then
/// compare two noise values. 1e−12 is far below every magnitude the vectors care about (their
/// entries are O(1e−3..1e1)) and far above f64 rounding at those magnitudes.
const ABS_FLOOR: f64 = 1e-12;

/// The expected fields, every one of which must be present and match.
const FIELDS: [&str; 13] = [
    "zeta",
    "zeta_after",
    "alpha",
    "soap_gae",
    "soap_q",
    "soap_returns",
    "goa",
    "ppoem_beta_next",
    "ppoem_joint",
    "ppoem_cond",
    "ppoem_gae",
    "ppoem_q",
    "ppoem_returns",
];

/// The committed reference vectors, produced by an independent implementation.
fn vectors_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/option_math")
}

/// The cases committed in [`vectors_dir`]: losing one must fail, not shrink the check.
const COMMITTED: [&str; 6] = [
    "case_1_n1_T5.json",
    "case_2_n2_T9.json",
    "case_3_n4_T16.json",
    "case_4_n4_T64.json",
    "case_5_n3_T33.json",
    "case_6_n8_T40.json",
];

/// A nested JSON list flattened row-major, with the shape it had.
fn flatten(v: &Value, out: &mut Vec<f64>) -> Result<(), String> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|x| flatten(x, out)),
        Value::Number(x) => {
            out.push(x.as_f64().ok_or("number out of f64 range")?);
            Ok(())
        }
        other => Err(format!("expected a number or list, found {other}")),
    }
}

fn field(obj: &Value, key: &str) -> Result<Vec<f64>, String> {
    let v = obj.get(key).ok_or_else(|| format!("missing field `{key}`"))?;
    let mut out = Vec::new();
    flatten(v, &mut out).map_err(|e| format!("field `{key}`: {e}"))?;
    Ok(out)
}

fn scalar(obj: &Value, key: &str) -> Result<f64, String> {
    obj.get(key)
        .and_then(Value::as_f64)
        .ok_or_else(|| format!("missing or non-numeric input `{key}`"))
}

/// Compares one field; appends a line per mismatching entry (capped) to `report`.
fn compare(report: &mut String, file: &str, name: &str, rank: usize, n: usize, expected: &[f64], actual: &[f64]) {
    if expected.len() != actual.len() {
        let _ = writeln!(
            report,
            "{file}: field `{name}`: expected {} entries, computed {}",
            expected.len(),
            actual.len()
        );
        return;
    }
    let mut shown = 0;
    for (i, (&e, &a)) in expected.iter().zip(actual).enumerate() {
        let ok = (e - a).abs() <= REL_TOL * e.abs().max(a.abs()) + ABS_FLOOR;
        if !ok {
            let idx = match rank {
                1 => format!("[{i}]"),
                2 => format!("[{}][{}]", i / n, i % n),
                _ => format!("[{}][{}][{}]", i / (n * n), (i / n) % n, i % n),
            };
            let _ = writeln!(
                report,
                "{file}: field `{name}` index {idx} (flat {i}): expected {e:.17e}, actual {a:.17e}"
            );
            shown += 1;
            if shown == 5 {
                let _ = writeln!(report, "{file}: field `{name}`: further mismatches not shown");
                return;
            }
        }
    }
}

/// Runs one vector file through the f64 path and returns the number of entries compared, or a
/// report naming file, field, index, expected and actual of every mismatch.
fn check_file(path: &Path) -> Result<usize, String> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{file}: {e}"))?;
    let json: Value = serde_json::from_str(&text).map_err(|e| format!("{file}: {e}"))?;
    let inp = json.get("inputs").ok_or_else(|| format!("{file}: missing `inputs`"))?;
    let exp = json
        .get("expected")
        .ok_or_else(|| format!("{file}: missing `expected`"))?;
    let e = |s: String| format!("{file}: {s}");

    let n = inp
        .get("n_options")
        .and_then(Value::as_u64)
        .ok_or_else(|| e("missing `n_options`".into()))? as usize;
    let t_len = inp
        .get("T")
        .and_then(Value::as_u64)
        .ok_or_else(|| e("missing `T`".into()))? as usize;
    let gamma = scalar(inp, "gamma").map_err(e)?;
    let gae_lambda = scalar(inp, "gae_lambda").map_err(e)?;
    let zeta0 = field(inp, "zeta0").map_err(e)?;
    let log_pi = field(inp, "log_pi").map_err(e)?;
    let psi = field(inp, "psi").map_err(e)?;
    let reward = field(inp, "reward").map_err(e)?;
    let terminated = field(inp, "terminated").map_err(e)?;
    let truncated = field(inp, "truncated").map_err(e)?;
    let value = field(inp, "value").map_err(e)?;
    let value_next = field(inp, "value_next").map_err(e)?;
    if reward.len() != t_len || terminated.len() != t_len || truncated.len() != t_len {
        return Err(e(format!("inputs disagree with T = {t_len}")));
    }
    let done: Vec<bool> = terminated
        .iter()
        .zip(&truncated)
        .map(|(&a, &b)| a != 0.0 || b != 0.0)
        .collect();
    if zeta0.len() != n || log_pi.len() != t_len * n || psi.len() != t_len * n * n {
        return Err(e(format!("zeta0/log_pi/psi disagree with n = {n}, T = {t_len}")));
    }

    let mut expected = Vec::with_capacity(FIELDS.len());
    let mut report = String::new();
    for name in FIELDS {
        match field(exp, name) {
            Ok(v) => expected.push(v),
            Err(msg) => {
                let _ = writeln!(report, "{file}: expected {msg}");
                expected.push(Vec::new());
            }
        }
    }
    if !report.is_empty() {
        return Err(report);
    }

    // ζ from the causal forward starting at zeta0.
    let (zeta, alpha, zeta_after) = zeta_forward_owned(n, &zeta0, &log_pi, &psi, &done);

    // The backward passes read ζ as recorded; feeding them the reference ζ keeps a forward
    // discrepancy from being reported again in every later field.
    let expected_zeta = &expected[0];
    let stream_zeta: &[f64] = if expected_zeta.len() == zeta.len() {
        expected_zeta
    } else {
        &zeta
    };
    let inputs = StreamInputs {
        n,
        gamma,
        gae_lambda,
        zeta: stream_zeta,
        log_pi: &log_pi,
        psi: &psi,
        reward: &reward,
        done: &done,
        value: &value,
        value_next: &value_next,
    };
    inputs.validate().map_err(|err| e(err.to_string()))?;
    let mut alpha_recomputed = vec![0.0; t_len];
    alpha_from(n, stream_zeta, &log_pi, &psi, &mut alpha_recomputed);
    // The learner's own backward pass, over a rollout of this one stream.
    let mut soap = Targets::default();
    soap.compute(Backward::Goa, &[inputs]);
    let mut ppoem = Targets::default();
    ppoem.compute(Backward::Posterior, &[inputs]);

    // (expected field, what computed it, rank of the nested list, our values)
    let computed: [(&str, &str, usize, &[f64]); 14] = [
        ("zeta", "zeta", 2, &zeta),
        ("zeta_after", "zeta_after", 1, &zeta_after),
        ("alpha", "alpha (zeta_forward)", 1, &alpha),
        ("alpha", "alpha (alpha_from)", 1, &alpha_recomputed),
        ("soap_gae", "soap_gae", 2, &soap.gae),
        ("soap_q", "soap_q", 3, &soap.q),
        ("soap_returns", "soap_returns", 2, &soap.returns),
        ("goa", "goa", 2, &soap.goa),
        ("ppoem_beta_next", "ppoem_beta_next", 2, &ppoem.beta_next),
        ("ppoem_joint", "ppoem_joint", 3, &ppoem.joint),
        ("ppoem_cond", "ppoem_cond", 3, &ppoem.cond),
        ("ppoem_gae", "ppoem_gae", 2, &ppoem.gae),
        ("ppoem_q", "ppoem_q", 3, &ppoem.q),
        ("ppoem_returns", "ppoem_returns", 2, &ppoem.returns),
    ];
    let mut entries = 0;
    for (name, label, rank, actual) in computed {
        let k = FIELDS.iter().position(|f| *f == name).expect("known field");
        compare(&mut report, &file, label, rank, n, &expected[k], actual);
        entries += expected[k].len();
    }
    if report.is_empty() {
        Ok(entries)
    } else {
        Err(report)
    }
}

/// Checks every `*.json` in `dir`; a missing or empty directory is an error. Returns the
/// number of files checked.
fn check_dir(dir: &Path) -> Result<usize, String> {
    let listing = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = listing
        .filter_map(|entry| entry.ok().map(|x| x.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no *.json reference vectors", dir.display()));
    }
    let mut report = String::new();
    for path in &files {
        if let Err(msg) = check_file(path) {
            report.push_str(&msg);
        }
    }
    if report.is_empty() {
        Ok(files.len())
    } else {
        Err(report)
    }
}

#[test]
fn option_math_reference_vectors() {
    let dir = vectors_dir();
    let missing: Vec<&str> = COMMITTED.iter().copied().filter(|f| !dir.join(f).is_file()).collect();
    assert!(
        missing.is_empty(),
        "{}: committed reference vectors missing: {missing:?}",
        dir.display()
    );
    match check_dir(&dir) {
        Ok(count) => assert!(count >= COMMITTED.len(), "only {count} reference vectors read"),
        Err(report) => panic!("option math mismatches:\n{report}"),
    }
}

#[test]
fn option_math_extra_vectors() {
    let Some(dir) = std::env::var_os("SOAP_OPTION_MATH_VECTORS") else {
        eprintln!("SOAP_OPTION_MATH_VECTORS not set: no extra vectors to check");
        return;
    };
    match check_dir(Path::new(&dir)) {
        Ok(count) => assert!(count > 0, "no extra vectors read"),
        Err(report) => panic!("option math mismatches (SOAP_OPTION_MATH_VECTORS):\n{report}"),
    }
}

/// A fresh directory under the system temp dir, unique per test and process.
fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("soap-option-math-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

fn load_reference(name: &str) -> Value {
    let text = std::fs::read_to_string(vectors_dir().join(name)).expect("reference vector");
    serde_json::from_str(&text).expect("valid JSON")
}

/// The comparison provably can fail: one expected entry moved by 1e−7 relative (100× the
/// tolerance) must be reported with its file, field and index.
#[test]
fn option_math_perturbed_vector_is_reported() {
    let mut json = load_reference("case_3_n4_T16.json");
    let entry = &mut json["expected"]["goa"][5][2];
    let original = entry.as_f64().expect("number");
    *entry = Value::from(original * (1.0 + 1e-7));
    let dir = scratch_dir("perturbed");
    std::fs::write(dir.join("perturbed.json"), json.to_string()).expect("write vector");

    let report = check_dir(&dir).expect_err("a perturbed vector must be reported");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(report.contains("perturbed.json"), "{report}");
    assert!(report.contains("field `goa` index [5][2]"), "{report}");
    assert_eq!(
        report.lines().count(),
        1,
        "only the perturbed entry may differ:\n{report}"
    );
}

/// A vector file without one of the expected fields is a failure, not a silent skip; so is an
/// empty or missing directory.
#[test]
fn option_math_missing_field_and_empty_dir_are_reported() {
    let mut json = load_reference("case_2_n2_T9.json");
    json["expected"].as_object_mut().expect("object").remove("ppoem_cond");
    let dir = scratch_dir("missing-field");
    std::fs::write(dir.join("missing.json"), json.to_string()).expect("write vector");
    let report = check_dir(&dir).expect_err("a missing field must be reported");
    assert!(report.contains("ppoem_cond"), "{report}");
    std::fs::remove_file(dir.join("missing.json")).expect("remove vector");
    assert!(check_dir(&dir).is_err(), "an empty directory must fail");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(check_dir(&dir).is_err(), "a missing directory must fail");
}
