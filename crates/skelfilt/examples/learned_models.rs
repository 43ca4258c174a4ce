//! Leave-one-out evaluation of the learned stages (`lowdim_kalman`, `dictionary`) on the CMU joint recordings,
//! against `kalman_cv` and cubic fill; prints the table of `docs/learned-models.md`.
//!
//! ```text
//! cargo run -p skelfilt --example learned_models > /tmp/table.md
//! ```

#[path = "../tests/learned/loo.rs"]
mod loo;

fn main() {
    let models = std::env::temp_dir().join(format!("skelfilt-learned-{}", std::process::id()));
    let (rows, ranks) = loo::leave_one_out(&models);
    println!("{}", loo::table(&rows));
    for (file, rank) in ranks {
        println!("- held out {file}: subspace rank {rank} (energy {})", loo::ENERGY);
    }
    let _ = std::fs::remove_dir_all(&models);
}
