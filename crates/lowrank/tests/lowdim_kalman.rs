//! The low-dimensional Kalman filter and smoother: parity with filterpy (`scripts/fixtures/gen_lowdim_kalman.py`,
//! `fixtures/lowrank/lowdim_kalman.json`) and with a dense batch reference written here, recovery of a known
//! low-dimensional linear motion from noisy frames with missing coordinates, save/load, and the edge cases.

use serde_json::Value;
use skelfilt_lowrank::{
    Components, LowDimFilterParams, LowDimKalman, LowDimModel, LowDimParams, LowDimStep, Mat, MatRef,
    Provenance,
};

fn fixture() -> Value {
    let path = format!(
        "{}/../../fixtures/lowrank/lowdim_kalman.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("rows").iter().map(floats).collect()
}

/// Seconds as rounded nanoseconds (test times are small and positive).
#[expect(
    clippy::cast_possible_truncation,
    reason = "test times of seconds fit i64 nanoseconds"
)]
fn nanoseconds(seconds: f64) -> i64 {
    (seconds * 1e9).round() as i64
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn filter_and_smoother_match_filterpy() {
    let f = fixture();
    let dim = usize::try_from(f["dim"].as_u64().expect("dim")).expect("fits");
    let model = LowDimModel::from_parts(
        dim,
        1,
        true,
        floats(&f["mean"]),
        floats(&f["basis"]),
        floats(&f["process_noise"]),
        floats(&f["initial_variance"]),
        floats(&f["residual_variance"]),
    )
    .expect("valid model");
    let sigma = f["measurement_std"].as_f64().expect("sigma");
    let dt = f["dt"].as_f64().expect("dt");
    let params = LowDimFilterParams::new(sigma, 1.0, 10, None, false).expect("params");
    let frames = rows(&f["frames"]);
    let want_x = rows(&f["filtered_states"]);
    let want_p = rows(&f["filtered_covariances"]);
    let want_s = rows(&f["smoothed_states"]);
    let times: Vec<i64> = (0..frames.len()).map(|t| nanoseconds(t as f64 * dt)).collect();
    let mut filter = LowDimKalman::new(&model, params);
    let (mut out, mut flags) = (vec![0.0; dim], vec![Provenance::Missing; dim]);
    for (t, frame) in frames.iter().enumerate() {
        let kind = filter.step(times[t], frame, &mut out, &mut flags);
        let expected = if frame.iter().any(|v| v.is_finite()) {
            LowDimStep::Updated
        } else {
            LowDimStep::Predicted
        };
        assert_eq!(kind, expected, "frame {t}");
        let dx = max_abs_diff(filter.state(), &want_x[t]);
        let dp = max_abs_diff(filter.covariance(), &want_p[t]);
        assert!(
            dx < 1e-9 && dp < 1e-9,
            "frame {t}: state differs by {dx:e}, covariance by {dp:e}"
        );
    }
    let flat: Vec<f64> = frames.iter().flatten().copied().collect();
    let mut out = vec![0.0; flat.len()];
    let mut flags = vec![Provenance::Missing; flat.len()];
    let states = filter
        .smooth(&times, &flat, &mut out, &mut flags)
        .expect("smooth");
    let n = model.state_len();
    for (t, want) in want_s.iter().enumerate() {
        let d = max_abs_diff(&states[t * n..(t + 1) * n], want);
        assert!(d < 1e-9, "smoothed state of frame {t} differs by {d:e}");
    }
    // The fully missing frame 12 is filled from both sides; observed coordinates are filtered.
    assert!(flags[12 * dim..13 * dim].iter().all(|&f| f == Provenance::Filled));
    assert!(out.iter().all(|v| v.is_finite()));
}

/// splitmix64, for reproducible test data.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1_u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

const POINTS: usize = 8;
const DIM: usize = 3 * POINTS;
const RATE: f64 = 100.0;

/// A known linear model: 3 orthonormal shape vectors with zero centroid, a mean shape, and the translation.
struct Truth {
    mean: Vec<f64>,
    basis: Vec<Vec<f64>>,
}

impl Truth {
    fn new(rng: &mut Rng) -> Self {
        let mut basis: Vec<Vec<f64>> = Vec::new();
        for _ in 0..3 {
            let mut v: Vec<f64> = (0..DIM).map(|_| rng.normal()).collect();
            for axis in 0..3 {
                let m = (0..POINTS).map(|j| v[3 * j + axis]).sum::<f64>() / POINTS as f64;
                for j in 0..POINTS {
                    v[3 * j + axis] -= m;
                }
            }
            for b in &basis {
                let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
                for (x, y) in v.iter_mut().zip(b) {
                    *x -= d * y;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            basis.push(v.iter().map(|x| x / norm).collect());
        }
        let mut mean: Vec<f64> = (0..DIM).map(|_| 0.3 * rng.normal()).collect();
        for axis in 0..3 {
            let m = (0..POINTS).map(|j| mean[3 * j + axis]).sum::<f64>() / POINTS as f64;
            for j in 0..POINTS {
                mean[3 * j + axis] -= m;
            }
        }
        Self { mean, basis }
    }

    /// `frames x DIM` clean frames: coefficients are sums of sinusoids, the translation drifts.
    fn motion(&self, frames: usize, phase: f64, amplitude: f64) -> Vec<f64> {
        let mut out = vec![0.0; frames * DIM];
        for t in 0..frames {
            let s = t as f64 / RATE;
            let a = [
                amplitude * 0.20 * (2.0 * std::f64::consts::PI * 0.9 * s + phase).sin(),
                amplitude * 0.12 * (2.0 * std::f64::consts::PI * 1.7 * s + 2.0 * phase).cos(),
                amplitude * 0.06 * (2.0 * std::f64::consts::PI * 2.6 * s + 0.5).sin(),
            ];
            let c = [1.0 + 0.5 * s, 0.9 + 0.05 * (3.0 * s).sin(), -0.3 + 0.2 * s];
            for col in 0..DIM {
                let shape: f64 = (0..3).map(|k| a[k] * self.basis[k][col]).sum();
                out[t * DIM + col] = self.mean[col] + shape + c[col % 3];
            }
        }
        out
    }
}

fn rmse(a: &[f64], b: &[f64]) -> f64 {
    let (sum, n) = a
        .iter()
        .zip(b)
        .filter(|(x, _)| x.is_finite())
        .fold((0.0, 0_usize), |(s, n), (x, y)| (s + (x - y) * (x - y), n + 1));
    assert_eq!(n, a.len(), "every estimate must be finite");
    (sum / n as f64).sqrt()
}

/// Per-coordinate linear interpolation between observed samples (edges held).
fn interpolate(noisy: &[f64], frames: usize) -> Vec<f64> {
    let mut out = noisy.to_vec();
    for c in 0..DIM {
        let known: Vec<usize> = (0..frames).filter(|&t| noisy[t * DIM + c].is_finite()).collect();
        for t in 0..frames {
            if noisy[t * DIM + c].is_finite() {
                continue;
            }
            let after = known.iter().position(|&k| k > t);
            let v = match after {
                Some(0) => noisy[known[0] * DIM + c],
                None => noisy[known[known.len() - 1] * DIM + c],
                Some(i) => {
                    let (a, b) = (known[i - 1], known[i]);
                    let w = (t - a) as f64 / (b - a) as f64;
                    (1.0 - w) * noisy[a * DIM + c] + w * noisy[b * DIM + c]
                }
            };
            out[t * DIM + c] = v;
        }
    }
    out
}

/// A model trained on one clean motion, and a different motion of the same model with noise and gaps.
fn synthetic() -> (LowDimModel, Vec<f64>, Vec<f64>, Vec<i64>) {
    let mut rng = Rng(7);
    let truth_model = Truth::new(&mut rng);
    let train = truth_model.motion(600, 0.0, 1.0);
    let train = Mat::from_fn(600, DIM, |t, c| train[t * DIM + c]);
    let params = LowDimParams {
        components: Components::Energy(0.9999),
        order: 1,
        translation: true,
        rate_hz: RATE,
    };
    let model = LowDimModel::fit(&[train.as_ref()], &params).expect("fit");
    let frames = 400;
    let truth = truth_model.motion(frames, 1.3, 0.8);
    let mut noisy: Vec<f64> = truth.iter().map(|v| v + 0.005 * rng.normal()).collect();
    for (i, v) in noisy.iter_mut().enumerate() {
        if i >= DIM && rng.next() < 0.3 {
            *v = f64::NAN;
        }
    }
    for t in 200..205 {
        noisy[t * DIM..(t + 1) * DIM].fill(f64::NAN);
    }
    let times = (0..frames).map(|t| nanoseconds(t as f64 / RATE)).collect();
    (model, truth, noisy, times)
}

#[test]
fn recovers_a_known_low_dimensional_motion_better_than_interpolation() {
    let (model, truth, noisy, times) = synthetic();
    assert_eq!(
        model.rank(),
        3,
        "the training motion spans exactly 3 shape directions"
    );
    let frames = times.len();
    let params = LowDimFilterParams::new(0.005, 1.0, 10, None, false).expect("params");
    let mut filter = LowDimKalman::new(&model, params);
    let mut causal = vec![0.0; noisy.len()];
    let mut flags = vec![Provenance::Missing; noisy.len()];
    for (t, &t_ns) in times.iter().enumerate() {
        let r = t * DIM..(t + 1) * DIM;
        filter.step(t_ns, &noisy[r.clone()], &mut causal[r.clone()], &mut flags[r]);
    }
    let mut smoothed = vec![0.0; noisy.len()];
    let mut sflags = vec![Provenance::Missing; noisy.len()];
    filter
        .smooth(&times, &noisy, &mut smoothed, &mut sflags)
        .expect("smooth");
    let interp = interpolate(&noisy, frames);
    let (e_causal, e_smooth, e_interp) = (
        rmse(&causal, &truth),
        rmse(&smoothed, &truth),
        rmse(&interp, &truth),
    );
    eprintln!(
        "rmse: causal {e_causal:.5}, smoothed {e_smooth:.5}, interpolation {e_interp:.5} (noise 0.005)"
    );
    // Measured: causal 0.00211, smoothed 0.00083, interpolation 0.00474 (noise std 0.005).
    assert!(
        e_causal < 0.6 * e_interp,
        "causal {e_causal} vs interpolation {e_interp}"
    );
    assert!(
        e_smooth < 0.5 * e_causal,
        "smoothed {e_smooth} vs causal {e_causal}"
    );
    assert!(
        e_smooth < 0.25 * 0.005,
        "smoothed error {e_smooth} is not well below the noise"
    );
    // The whole-frame gap is predicted online and filled offline.
    assert!(
        flags[202 * DIM..203 * DIM]
            .iter()
            .all(|&f| f == Provenance::Predicted)
    );
    assert!(
        sflags[202 * DIM..203 * DIM]
            .iter()
            .all(|&f| f == Provenance::Filled)
    );
    let missing = (DIM..noisy.len())
        .find(|&i| noisy[i].is_nan() && i / DIM != 202)
        .expect("a gap");
    assert_eq!(flags[missing], Provenance::Filled);
}

/// The batch Kalman update of one frame with dense matrices (`K = P H^T S^-1`, Joseph form).
fn dense_update(x: &mut Mat<f64>, p: &mut Mat<f64>, h: MatRef<'_, f64>, r: &[f64], z: &[f64]) {
    use faer::linalg::solvers::Solve as _;
    let n = x.nrows();
    let obs: Vec<usize> = (0..z.len()).filter(|&c| z[c].is_finite()).collect();
    if obs.is_empty() {
        return;
    }
    let m = obs.len();
    let ho = Mat::from_fn(m, n, |i, j| h[(obs[i], j)]);
    let ro = Mat::from_fn(m, m, |i, j| if i == j { r[obs[i]] } else { 0.0 });
    let zo = Mat::from_fn(m, 1, |i, _| z[obs[i]]);
    let s = &ho * &*p * ho.transpose() + &ro;
    let llt = s.llt(faer::Side::Lower).expect("S positive definite");
    let kt = llt.solve(&ho * &*p);
    let k = kt.transpose().to_owned();
    let nu = &zo - &ho * &*x;
    *x = &*x + &k * nu;
    let ikh = Mat::<f64>::identity(n, n) - &k * &ho;
    *p = &ikh * &*p * ikh.transpose() + &k * &ro * k.transpose();
}

#[test]
fn sequential_joseph_update_matches_the_dense_batch_update() {
    let (model, _, noisy, times) = synthetic();
    let sigma = 0.005;
    let params = LowDimFilterParams::new(sigma, 1.0, 10, None, false).expect("params");
    let mut filter = LowDimKalman::new(&model, params);
    let n = model.state_len();
    let (rank, d) = (model.rank(), model.order() + 1);
    let h = Mat::from_fn(DIM, n, |c, j| {
        let (k, deriv) = (j / d, j % d);
        match (deriv, k < rank) {
            (0, true) => model.basis_vector(k)[c],
            (0, false) => f64::from(u8::from(k - rank == c % 3)),
            _ => 0.0,
        }
    });
    let r: Vec<f64> = model
        .residual_variance()
        .iter()
        .map(|rho| sigma * sigma + rho)
        .collect();
    let mut x = Mat::<f64>::zeros(n, 1);
    let mut p = Mat::<f64>::zeros(n, n);
    let dt = 1.0 / RATE;
    let f = Mat::from_fn(n, n, |i, j| match (i / d == j / d, i % d, j % d) {
        (true, a, b) if a == b => 1.0,
        (true, 0, 1) => dt,
        _ => 0.0,
    });
    let mut q = Mat::<f64>::zeros(n, n);
    for (k, qk) in model.process_noise().iter().enumerate() {
        q[(2 * k, 2 * k)] = qk * dt.powi(3) / 3.0;
        q[(2 * k, 2 * k + 1)] = qk * dt.powi(2) / 2.0;
        q[(2 * k + 1, 2 * k)] = qk * dt.powi(2) / 2.0;
        q[(2 * k + 1, 2 * k + 1)] = qk * dt;
    }
    let (mut out, mut flags) = (vec![0.0; DIM], vec![Provenance::Missing; DIM]);
    let mut worst: f64 = 0.0;
    for t in 0..120 {
        let z: Vec<f64> = (0..DIM).map(|c| noisy[t * DIM + c] - model.mean()[c]).collect();
        if t == 0 {
            let json: Value = serde_json::from_str(&model.to_json().expect("json")).expect("parse");
            let p0 = floats(&json["initial_variance"]);
            for (i, v) in p0.iter().enumerate() {
                p[(i, i)] = *v;
            }
        } else {
            x = &f * &x;
            p = &f * &p * f.transpose() + &q;
        }
        dense_update(&mut x, &mut p, h.as_ref(), &r, &z);
        filter.step(times[t], &noisy[t * DIM..(t + 1) * DIM], &mut out, &mut flags);
        let scale = p.norm_max().max(1e-30);
        let dx: f64 = (0..n)
            .map(|i| (filter.state()[i] - x[(i, 0)]).abs())
            .fold(0.0, f64::max);
        let dp: f64 = (0..n * n)
            .map(|i| (filter.covariance()[i] - p[(i / n, i % n)]).abs() / scale)
            .fold(0.0, f64::max);
        worst = worst.max(dx).max(dp);
    }
    assert!(worst < 1e-8, "sequential and batch updates differ by {worst:e}");
}

#[test]
fn json_round_trip_keeps_the_model_and_rejects_other_files() {
    let (model, _, noisy, times) = synthetic();
    let names: Vec<String> = (0..POINTS).map(|j| format!("p{j}")).collect();
    let model = model.with_points(names.clone()).expect("names");
    let loaded = LowDimModel::from_json(&model.to_json().expect("json")).expect("load");
    // serde_json parses within an ulp of what it wrote.
    assert_eq!(
        (loaded.dim(), loaded.rank(), loaded.order()),
        (model.dim(), model.rank(), model.order())
    );
    assert!(max_abs_diff(loaded.mean(), model.mean()) < 1e-15);
    assert!(max_abs_diff(loaded.basis_vector(2), model.basis_vector(2)) < 1e-15);
    assert_eq!(loaded.points(), names.as_slice());
    let params = LowDimFilterParams::new(0.005, 1.0, 10, None, false).expect("params");
    let (mut a, mut b) = (
        LowDimKalman::new(&model, params),
        LowDimKalman::new(&loaded, params),
    );
    let (mut oa, mut ob, mut fa, mut fb) = (
        vec![0.0; DIM],
        vec![0.0; DIM],
        vec![Provenance::Missing; DIM],
        vec![Provenance::Missing; DIM],
    );
    for t in 0..50 {
        a.step(times[t], &noisy[t * DIM..(t + 1) * DIM], &mut oa, &mut fa);
        b.step(times[t], &noisy[t * DIM..(t + 1) * DIM], &mut ob, &mut fb);
        assert!(max_abs_diff(&oa, &ob) < 1e-12, "frame {t}");
        assert_eq!(fa, fb);
    }
    let err = LowDimModel::from_json("{\"format\": 3}").unwrap_err();
    assert!(err.to_string().contains("malformed"), "{err}");
    let other = model
        .to_json()
        .expect("json")
        .replace("skelfilt.lowdim_kalman.v1", "something.else");
    let err = LowDimModel::from_json(&other).unwrap_err();
    assert!(err.to_string().contains("something.else"), "{err}");
    let json: Value = serde_json::from_str(&model.to_json().expect("json")).expect("parse");
    let mut broken = json.clone();
    broken["residual_variance"] = serde_json::json!([1.0, 2.0]);
    let err = LowDimModel::from_json(&broken.to_string()).unwrap_err();
    assert!(err.to_string().contains("residual_variance"), "{err}");
}

#[test]
fn stale_timestamps_repeat_the_output_and_long_gaps_lose_the_state() {
    let (model, _, noisy, times) = synthetic();
    let params = LowDimFilterParams::new(0.005, 1.0, 3, None, false).expect("params");
    let mut filter = LowDimKalman::new(&model, params);
    let (mut out, mut flags) = (vec![0.0; DIM], vec![Provenance::Missing; DIM]);
    let missing = vec![f64::NAN; DIM];
    assert_eq!(
        filter.step(0, &missing, &mut out, &mut flags),
        LowDimStep::NoState
    );
    assert!(out.iter().all(|v| v.is_nan()) && flags.iter().all(|&f| f == Provenance::Missing));
    assert_eq!(
        filter.step(times[1], &noisy[DIM..2 * DIM], &mut out, &mut flags),
        LowDimStep::Updated
    );
    let first = out.clone();
    assert_eq!(
        filter.step(times[1], &noisy[2 * DIM..3 * DIM], &mut out, &mut flags),
        LowDimStep::Stale
    );
    assert_eq!(out, first);
    assert_eq!(filter.stale_timestamps(), 1);
    for &t_ns in &times[2..5] {
        assert_eq!(
            filter.step(t_ns, &missing, &mut out, &mut flags),
            LowDimStep::Predicted
        );
    }
    assert_eq!(
        filter.step(times[5], &missing, &mut out, &mut flags),
        LowDimStep::NoState
    );
    assert!(!filter.is_initialised());
    assert_eq!(
        filter.step(times[6], &noisy[6 * DIM..7 * DIM], &mut out, &mut flags),
        LowDimStep::Updated
    );
}

#[test]
fn gate_rejects_an_outlier_coordinate() {
    let (model, truth, _, times) = synthetic();
    let params = LowDimFilterParams::new(0.005, 1.0, 10, Some(5.0), false).expect("params");
    let mut filter = LowDimKalman::new(&model, params);
    let (mut out, mut flags) = (vec![0.0; DIM], vec![Provenance::Missing; DIM]);
    for t in 0..60 {
        let mut frame = truth[t * DIM..(t + 1) * DIM].to_vec();
        if t == 59 {
            frame[4] += 0.5;
        }
        filter.step(times[t], &frame, &mut out, &mut flags);
    }
    assert_eq!(flags[4], Provenance::Rejected);
    assert!(
        (out[4] - truth[59 * DIM + 4]).abs() < 0.01,
        "{} vs {}",
        out[4],
        truth[59 * DIM + 4]
    );
    assert_eq!(flags[5], Provenance::Filtered);
}

#[test]
fn parameters_and_fits_are_validated() {
    assert!(LowDimFilterParams::new(0.0, 1.0, 1, None, false).is_err());
    assert!(LowDimFilterParams::new(0.01, f64::NAN, 1, None, false).is_err());
    assert!(LowDimFilterParams::new(0.01, 1.0, 1, Some(-1.0), false).is_err());
    let short = Mat::<f64>::zeros(3, DIM);
    let err = LowDimModel::fit(
        &[short.as_ref()],
        &LowDimParams {
            components: Components::Rank(4),
            ..LowDimParams::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("complete frames"), "{err}");
    let a = Mat::<f64>::zeros(30, DIM);
    let b = Mat::<f64>::zeros(30, DIM - 3);
    assert!(LowDimModel::fit(&[a.as_ref(), b.as_ref()], &LowDimParams::default()).is_err());
}
