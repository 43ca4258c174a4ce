//! # skelfilt-lowrank
//!
//! Low-rank methods over a window of frames seen as a matrix (rows frames, columns 3 x points), on faer.
//!
//! Missing entries are given by a [`Mask`] (`false` = missing; [`Mask::from_nan`] builds one from `NaN`s). Every
//! method comes twice, in faer's pattern: a convenience function that allocates ([`tsvd_denoise`],
//! [`pca_fill`], [`svt_complete`], [`soft_impute`], [`rpca`], [`nnmf`]) and a workspace built once for a shape whose calls do
//! not allocate ([`TsvdWorkspace`], [`PcaFillWorkspace`], [`SvtWorkspace`], [`SoftImputeWorkspace`],
//! [`RpcaWorkspace`], [`NnmfWorkspace`]). Each workspace implements [`WindowMethod`], so it also runs on a time-delay embedding
//! ([`hankel`]) and as a causal streaming operator ([`Streaming`]). Iteration caps and tolerances are
//! parameters; hitting the cap is [`LowRankError::NotConverged`]. Parallelism is an explicit [`Par`].
//!
//! Per frame rather than per window: a [`Dictionary`] trained by K-SVD ([`Dictionary::train_ksvd`]) codes each
//! frame with orthogonal matching pursuit ([`OmpWorkspace::code`], allocation-free), using only the observed
//! coordinates and reconstructing all of them, which fills missing markers.
//!
//! ```
//! use skelfilt_lowrank::{Mask, Mat, Provenance, SoftImputeParams, SoftImputeWorkspace, Streaming, StreamingParams};
//! use skelfilt_lowrank::{Stopping, Threshold, soft_impute};
//!
//! // 30 frames of 2 points (6 columns) moving together; one coordinate missing.
//! let mut x = Mat::from_fn(30, 6, |t, c| (0.1 * t as f64 + c as f64).sin());
//! x[(12, 4)] = f64::NAN;
//! let params = SoftImputeParams {
//!     lambda: Threshold::Relative(1e-3),
//!     stopping: Stopping::new(5000, 1e-12),
//!     keep_observed: true,
//!     ..SoftImputeParams::default()
//! };
//! let done = soft_impute(x.as_ref(), &Mask::from_nan(x.as_ref()), &params)?;
//! assert!((done.matrix[(12, 4)] - (1.2_f64 + 4.0).sin()).abs() < 0.05);
//!
//! // The same method, causal, over a sliding window of 20 frames (no allocation per frame).
//! let mut op = Streaming::<SoftImputeWorkspace>::new(StreamingParams::default(), 6, &params)?;
//! let (mut out, mut flags) = ([0.0; 6], [Provenance::Missing; 6]);
//! for t in 0..30 {
//!     let frame: Vec<f64> = (0..6).map(|c| x[(t, c)]).collect();
//!     op.push(&frame, &mut out, &mut flags)?;
//! }
//! assert_eq!(flags[0], Provenance::Measured);
//! # Ok::<(), skelfilt_lowrank::LowRankError>(())
//! ```

mod centred;
mod dictionary;
mod dictionary_model;
mod eigen;
mod error;
pub mod hankel;
mod lowdim_kalman;
mod mask;
mod method;
mod nnmf;
mod online_pca;
mod pca_fill;
mod rpca;
mod soft_impute;
mod streaming;
mod svd;
mod svt;
mod tsvd;

pub use centred::Centred;
pub use dictionary::{Dictionary, DictionaryLoadError, KsvdParams, OmpWorkspace};
pub use dictionary_model::{
    DICTIONARY_FORMAT, DictionaryFilter, DictionaryModel, DictionaryModelLoadError, DictionaryModelParams,
};
pub use error::LowRankError;
pub use faer::{Mat, MatMut, MatRef, Par};
pub use lowdim_kalman::{
    Components, LOWDIM_FORMAT, LowDimFilterParams, LowDimKalman, LowDimLoadError, LowDimModel, LowDimParams,
    LowDimStep,
};
pub use mask::Mask;
pub use method::{Solution, Stopping, Threshold, WindowMethod, seed_row};
pub use nnmf::{NNMF_EPSILON, NnmfParams, NnmfWorkspace, nnmf};
pub use online_pca::{OnlinePpca, OnlinePpcaParams, OnlinePpcaStep, marchenko_pastur_median};
pub use pca_fill::{PcaFillParams, PcaFillWorkspace, pca_fill};
pub use rpca::{RpcaOutput, RpcaParams, RpcaWorkspace, rpca};
pub use skelfilt_filters::Provenance;
pub use soft_impute::{SoftImputeParams, SoftImputeWorkspace, soft_impute};
pub use streaming::{StepInfo, Streaming, StreamingParams};
pub use svd::SvdAlgorithm;
pub use svt::{Completion, SvtParams, SvtWorkspace, svt_complete};
pub use tsvd::{
    OutlierTrim, RankRule, TsvdOutput, TsvdParams, TsvdWorkspace, gavish_donoho_omega,
    gavish_donoho_soft_threshold, gavish_donoho_threshold, tsvd_denoise,
};
