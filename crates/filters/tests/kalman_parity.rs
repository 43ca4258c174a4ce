//! Parity of the linear Kalman family with filterpy 2.0 (`KalmanFilter`, `rts_smoother`) and of the chi-square
//! quantiles with scipy. Fixtures: `scripts/fixtures/gen_kalman.py` -> `fixtures/kalman/*.json`.

use std::path::PathBuf;

use serde_json::Value;
use skelfilt_filters::kalman::{Kalman, KalmanParams, chi2_quantile, rts_smooth};
use skelfilt_filters::{GapPolicy, PointFilter, Provenance};

fn fixture(name: &str) -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/kalman")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// `|a - b| <= 1e-9 (1 + |b|)`: 1e-9 absolute for values near unity, relative for large covariances.
#[track_caller]
fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
        "{what}: rust {a} vs filterpy {b} (diff {:e})",
        a - b
    );
}

struct Case {
    params: Value,
    t_ns: Vec<i64>,
    z: Vec<[f64; 3]>,
    conf: Vec<f64>,
}

fn load(name: &str) -> Case {
    let params = fixture(name);
    let t_ns = params["t_ns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    let z = params["z"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| {
            let r = row.as_array().unwrap();
            [num(&r[0]), num(&r[1]), num(&r[2])]
        })
        .collect();
    let conf = params["confidence"].as_array().unwrap().iter().map(num).collect();
    Case {
        params,
        t_ns,
        z,
        conf,
    }
}

fn params<const N: usize>(case: &Case) -> KalmanParams<N> {
    let p0: Vec<f64> = case.params["p0"].as_array().unwrap().iter().map(num).collect();
    KalmanParams::<N>::new(num(&case.params["q"]), num(&case.params["r"]))
        .unwrap()
        .with_initial_variance(p0.try_into().unwrap())
        .unwrap()
        .with_gap(GapPolicy::new(1000))
}

fn filter_parity<const N: usize>(name: &str) {
    let case = load(name);
    assert_eq!(case.params["states"].as_u64(), Some(N as u64));
    let mut kf = Kalman::new(params::<N>(&case));
    let mut predicted = 0;
    for (k, (&t, &z)) in case.t_ns.iter().zip(&case.z).enumerate() {
        let out = kf.step(t, z, case.conf[k]);
        if z[0].is_nan() {
            assert_eq!(out.flag, Provenance::Predicted, "frame {k}");
            predicted += 1;
        }
        for axis in 0..3 {
            for i in 0..N {
                close(
                    kf.state(axis)[i],
                    num(&case.params["x"][k][axis][i]),
                    &format!("{name} frame {k} x[{axis}][{i}]"),
                );
            }
            close(out.xyz[axis], kf.state(axis)[0], "output is the position");
        }
        for i in 0..N {
            for j in 0..N {
                close(
                    kf.covariance()[(i, j)],
                    num(&case.params["P"][k][i][j]),
                    &format!("{name} frame {k} P[{i}][{j}]"),
                );
            }
        }
    }
    assert!(
        predicted > 10,
        "fixture exercises predict-only steps ({predicted})"
    );
}

fn rts_parity<const N: usize>(name: &str) {
    let case = load(name);
    let out = rts_smooth(&params::<N>(&case), &case.t_ns, &case.z, Some(&case.conf)).unwrap();
    let mut filled = 0;
    for k in 0..case.t_ns.len() {
        for axis in 0..3 {
            for i in 0..N {
                close(
                    out.states[k][axis][i],
                    num(&case.params["rts_x"][k][axis][i]),
                    &format!("{name} RTS frame {k} x[{axis}][{i}]"),
                );
            }
        }
        for i in 0..N {
            for j in 0..N {
                close(
                    out.covariances[k][0][(i, j)],
                    num(&case.params["rts_P"][k][i][j]),
                    &format!("{name} RTS frame {k} P[{i}][{j}]"),
                );
            }
        }
        let expect = if case.z[k][0].is_nan() {
            Provenance::Filled
        } else {
            Provenance::Filtered
        };
        assert_eq!(out.flags[k], expect, "{name} RTS frame {k}");
        filled += usize::from(expect == Provenance::Filled);
    }
    assert!(filled > 10);
}

#[test]
fn order0_matches_filterpy() {
    filter_parity::<1>("filterpy_pos.json");
}

#[test]
fn constant_velocity_matches_filterpy() {
    filter_parity::<2>("filterpy_cv.json");
}

#[test]
fn constant_acceleration_matches_filterpy() {
    filter_parity::<3>("filterpy_ca.json");
}

#[test]
fn rts_order0_matches_filterpy() {
    rts_parity::<1>("filterpy_pos.json");
}

#[test]
fn rts_constant_velocity_matches_filterpy() {
    rts_parity::<2>("filterpy_cv.json");
}

#[test]
fn rts_constant_acceleration_matches_filterpy() {
    rts_parity::<3>("filterpy_ca.json");
}

#[test]
fn chi2_quantiles_match_scipy() {
    let table = fixture("chi2.json");
    let rows = table["table"].as_array().unwrap();
    assert!(rows.len() >= 30);
    for row in rows {
        let dof = u32::try_from(row["dof"].as_u64().unwrap()).unwrap();
        let p = num(&row["p"]);
        let want = num(&row["quantile"]);
        let got = chi2_quantile(dof, p);
        assert!(
            (got - want).abs() <= 1e-10 * want,
            "chi2_quantile({dof}, {p}) = {got}, scipy {want}"
        );
    }
}
