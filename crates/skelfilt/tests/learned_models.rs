//! Leave-one-out proof of the learned stages on the three CMU joint recordings (see `learned/loo.rs` and
//! `docs/learned-models.md`): the orderings that held when measured, with margins below the measured ratios.

#[path = "learned/loo.rs"]
mod loo;

#[test]
fn learned_stages_beat_kalman_on_held_out_motions_of_a_seen_subject() {
    let models = std::env::temp_dir().join(format!("skelfilt-learned-models-{}", std::process::id()));
    let (rows, _) = loo::leave_one_out(&models);
    eprintln!("{}", loo::table(&rows));
    let _ = std::fs::remove_dir_all(&models);
    let m = |file: &str, noise: &str, method: &str| loo::mpjpe(&rows, file, noise, method);
    // Held out: the walk (trained on 01_01 and the run) and the run (trained on 01_01 and the walk); subject 02
    // is in each training set. Measured ratios to kalman_cv (walk, run): lowdim_rts LEJ 0.53, 0.61; HEJ 0.38,
    // 0.42; MKE 0.52, 0.59; lowdim_kalman LEJ 0.70, 0.80; HEJ 0.58, 0.62; MKE 0.69, 0.78;
    // lowdim_rts_fill on MK 0.40, 0.19; dictionary / input on LEJ 0.59, 0.65.
    for file in ["cmu_02_01_walk_joints", "cmu_02_03_run_joints"] {
        for noise in ["LEJ", "HEJ", "MKE"] {
            let kalman = m(file, noise, "kalman_cv");
            let rts = m(file, noise, "lowdim_rts");
            let causal = m(file, noise, "lowdim_kalman");
            assert!(
                rts < 0.75 * kalman,
                "{file} {noise}: lowdim_rts {rts} mm vs kalman_cv {kalman} mm"
            );
            assert!(
                causal < 0.9 * kalman,
                "{file} {noise}: lowdim_kalman {causal} mm vs kalman_cv {kalman} mm"
            );
        }
        for noise in ["LEJ", "HEJ", "MK", "MKE"] {
            let (rts, causal) = (m(file, noise, "lowdim_rts"), m(file, noise, "lowdim_kalman"));
            assert!(
                rts < causal,
                "{file} {noise}: smoothed {rts} mm vs causal {causal} mm"
            );
        }
        let (fill, kalman) = (m(file, "MK", "lowdim_rts_fill"), m(file, "MK", "kalman_cv"));
        assert!(
            fill < 0.6 * kalman,
            "{file} MK: lowdim_rts_fill {fill} mm vs kalman_cv {kalman} mm"
        );
        // Random single-coordinate dropouts at 120 Hz: cubic interpolation stays the best filler.
        assert!(m(file, "MK", "fill_cubic") < fill, "{file} MK: cubic fill");
        let (dict, input) = (m(file, "LEJ", "dictionary"), m(file, "LEJ", "input"));
        assert!(
            dict < 0.75 * input,
            "{file} LEJ: dictionary {dict} mm vs input {input} mm"
        );
    }
}
