//! The values the op's methods take and give in groups: a recurrence's tape, the decoder
//! window's start, maps and tape (structs of tensor primitives that cross burn's dispatch as
//! one argument each).

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, ExtensionType};

/// What [`LstmOps::lstm_recurrence_backward`] returns: the gradients on gx, hc0 and w.
pub type RecurrenceGrads<B> = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);

/// What a recurrence's backward needs from its forward: the gates after σ / tanh [T, B, 4H],
/// h_{t−1} [T, B, H] and c_t for t = 0..T [T + 1, B, H].
#[derive(ExtensionType, Clone, Debug)]
#[extension_type(fusion)]
pub struct RecurrenceTape<B: Backend> {
    pub act: FloatTensor<B>,
    pub h_prev: FloatTensor<B>,
    pub c: FloatTensor<B>,
}

/// Where one window of the decoder starts: z's part of the gates and the bias gz [B, 4H], the
/// state hc0 [B, 2H], the seed [B, D, R] (the last D poses, oldest first) and the teacher's
/// poses [B, T, R] (data: no gradient flows into them).
#[derive(ExtensionType, Clone, Debug)]
#[extension_type(fusion)]
pub struct DecodeStart<B: Backend> {
    pub gz: FloatTensor<B>,
    pub hc0: FloatTensor<B>,
    pub seed: FloatTensor<B>,
    pub teacher: FloatTensor<B>,
}

/// The decoder's maps: the pose input's w_in [P, 4H], the hidden map w_hh [H, 4H], the output
/// layer's w_out [H, R] and its bias b_out [R].
#[derive(ExtensionType, Clone, Debug)]
#[extension_type(fusion)]
pub struct DecoderMaps<B: Backend> {
    pub w_in: FloatTensor<B>,
    pub w_hh: FloatTensor<B>,
    pub w_out: FloatTensor<B>,
    pub b_out: FloatTensor<B>,
}

/// What the decoder window's backward needs from its forward: each step's pose input
/// [T, B, P], the gates after σ / tanh [T, B, 4H], h_t and c_t for t = 0..T [T + 1, B, H].
#[derive(ExtensionType, Clone, Debug)]
#[extension_type(fusion)]
pub struct DecodeTape<B: Backend> {
    pub p: FloatTensor<B>,
    pub act: FloatTensor<B>,
    pub h: FloatTensor<B>,
    pub c: FloatTensor<B>,
}
