//! The dictionary frame model: training with translation atoms, JSON save/load, masked coding of a frame far
//! from the training volume.

use skelfilt_lowrank::{
    DictionaryFilter, DictionaryModel, DictionaryModelParams, KsvdParams, Mat, Provenance,
};

const POINTS: usize = 6;
const DIM: usize = 3 * POINTS;

/// A two-parameter family of shapes, translated along x by `shift`.
fn frame(t: usize, shift: f64) -> Vec<f64> {
    let s = t as f64 * 0.05;
    (0..DIM)
        .map(|c| {
            let k = c as f64;
            0.2 * (0.7 * k).sin() * s.sin()
                + 0.1 * (0.3 * k).cos() * (1.3 * s).cos()
                + 0.05 * k
                + if c % 3 == 0 { shift } else { 0.0 }
        })
        .collect()
}

fn model(translation: bool) -> DictionaryModel {
    let rows: Vec<Vec<f64>> = (0..200).map(|t| frame(t, 0.0)).collect();
    let train = Mat::from_fn(rows.len(), DIM, |i, c| rows[i][c]);
    DictionaryModel::fit(
        &[train.as_ref()],
        &DictionaryModelParams {
            ksvd: KsvdParams {
                atoms: 16,
                sparsity: 3,
                iterations: 10,
                seed: 2,
                centre: true,
            },
            translation,
        },
    )
    .expect("fit")
}

/// Largest error on point 2 (missing) of a frame shifted 1 m along x.
fn fill_error(model: DictionaryModel) -> f64 {
    let mut coder = DictionaryFilter::new(model, None, false).expect("coder");
    let truth = frame(333, 1.0);
    let mut input = truth.clone();
    input[6..9].fill(f64::NAN);
    let (mut out, mut flags) = (vec![0.0; DIM], vec![Provenance::Missing; DIM]);
    coder.step(&input, &mut out, &mut flags);
    assert!(flags[6..9].iter().all(|&f| f == Provenance::Filled));
    assert_eq!(flags[0], Provenance::Filtered);
    (6..9).map(|c| (out[c] - truth[c]).abs()).fold(0.0, f64::max)
}

#[test]
fn translation_atoms_let_the_model_fill_frames_anywhere() {
    let with = fill_error(model(true));
    let without = fill_error(model(false));
    // Measured: 0 with translation atoms (the shape family is exactly sparse), 1.10 m without (shift 1 m).
    assert!(with < 0.02, "with translation atoms: {with} m");
    assert!(without > 5.0 * with, "without: {without} m, with: {with} m");
}

#[test]
fn json_round_trip_and_checks() {
    let names: Vec<String> = (0..POINTS).map(|j| format!("p{j}")).collect();
    let m = model(true).with_points(names.clone()).expect("names");
    assert_eq!(m.sparsity(), 6);
    let loaded = DictionaryModel::from_json(&m.to_json().expect("json")).expect("load");
    assert_eq!(loaded.points(), names.as_slice());
    // serde_json parses within an ulp of what it wrote.
    let (a, b) = (loaded.dictionary(), m.dictionary());
    assert_eq!((a.dim(), a.atoms()), (b.dim(), b.atoms()));
    for k in 0..a.atoms() {
        let d = a
            .atom(k)
            .iter()
            .zip(b.atom(k))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-15, "atom {k} differs by {d:e}");
    }
    let bad = m
        .to_json()
        .expect("json")
        .replace("\"sparsity\":6", "\"sparsity\":0");
    let err = DictionaryModel::from_json(&bad).unwrap_err();
    assert!(err.to_string().contains("sparsity"), "{err}");
    let other = m
        .to_json()
        .expect("json")
        .replace("skelfilt.dictionary.v1", "skelfilt.lowdim_kalman.v1");
    let err = DictionaryModel::from_json(&other).unwrap_err();
    assert!(err.to_string().contains("skelfilt.lowdim_kalman.v1"), "{err}");
    assert!(model(true).with_points(vec!["a".into()]).is_err());
    assert!(DictionaryFilter::new(m, Some(0), false).is_err());
}
