//! The LSTM cell's gate arithmetic as two cubecl kernels, one for a step forward and one for
//! its backward: the Cube backend's (wgpu, and cubecl's CUDA, ROCm and CPU runtimes)
//! implementation of [`LstmOps::lstm_cell`] and [`LstmOps::lstm_cell_backward`].
//!
//! A step's products stay burn's matmul; everything elementwise of a step is one launch over
//! its B × H units: forward σ on the input, forget and output gates, tanh on the cell gate,
//! the new cell and hidden state (and the activations kept for the backward); backward the
//! four gates' gradients and the cell's carried gradient. Composed of burn's ops, burn's
//! fusion made several kernels of each, and the slices and concatenations between them
//! (docs/model.md). Under burn's fusion the two ops are opaque operations in its stream
//! (`#[fusion(meta = …)]` on the trait), run by this unfused backend.
//!
//! The kernels read and write their tensors as contiguous rows of f32 (inputs are made
//! contiguous first); training and generation are f32 throughout.

use burn::backend::tensor::FloatTensor;
use burn::backend::{DType, TensorMetadata};
use burn_cubecl::CubeBackend;
use burn_cubecl::cubecl;
use burn_cubecl::cubecl::calculate_cube_count_elemwise;
use burn_cubecl::cubecl::prelude::*;
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::empty_device_contiguous_dtype;
use burn_cubecl::tensor::CubeTensor;

use super::lstm_op::LstmOps;

/// σ(x) = 1 / (1 + e^−x): e^−x overflows to ∞ for very negative x and gives 0, never NaN.
#[cube]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// tanh as 2σ(2x) − 1, with [`sigmoid`]'s range safety (a plain (e^2x − 1)/(e^2x + 1) is ∞/∞
/// for large x).
#[cube]
fn tanh(x: f32) -> f32 {
    2.0 * sigmoid(2.0 * x) - 1.0
}

/// One unit (row b, unit j) of a step: pre [B, 4H] and c_prev [B, H] in, the activations
/// [B, 4H], h and c [B, H] out.
#[cube(launch)]
fn cell_forward_kernel(
    pre: &Tensor<f32>,
    c_prev: &Tensor<f32>,
    act: &mut Tensor<f32>,
    h: &mut Tensor<f32>,
    c: &mut Tensor<f32>,
    hidden: u32,
) {
    let unit = ABSOLUTE_POS;
    if unit >= h.len() {
        terminate!();
    }
    let hidden = hidden as usize;
    let base = (unit / hidden) * 4 * hidden + unit % hidden;
    let i = sigmoid(pre[base]);
    let f = sigmoid(pre[base + hidden]);
    let g = tanh(pre[base + 2 * hidden]);
    let o = sigmoid(pre[base + 3 * hidden]);
    act[base] = i;
    act[base + hidden] = f;
    act[base + 2 * hidden] = g;
    act[base + 3 * hidden] = o;
    let c_new = f * c_prev[unit] + i * g;
    c[unit] = c_new;
    h[unit] = o * tanh(c_new);
}

/// One unit of a step back: from the activations, c_{t−1}, c_t and the gradients dh, dc on
/// h_t and c_t, the gradient on the step's pre-activation gates [B, 4H] and on c_{t−1}.
#[cube(launch)]
fn cell_backward_kernel(
    act: &Tensor<f32>,
    c_prev: &Tensor<f32>,
    c_t: &Tensor<f32>,
    dh: &Tensor<f32>,
    dc: &Tensor<f32>,
    dpre: &mut Tensor<f32>,
    dc_prev: &mut Tensor<f32>,
    hidden: u32,
) {
    let unit = ABSOLUTE_POS;
    if unit >= dc_prev.len() {
        terminate!();
    }
    let hidden = hidden as usize;
    let base = (unit / hidden) * 4 * hidden + unit % hidden;
    let i = act[base];
    let f = act[base + hidden];
    let g = act[base + 2 * hidden];
    let o = act[base + 3 * hidden];
    let tanh_c = tanh(c_t[unit]);
    let dh = dh[unit];
    // dc_t = dc + dh · o · (1 − tanh² c_t)
    let dct = dc[unit] + dh * o * (1.0 - tanh_c * tanh_c);
    dpre[base] = dct * g * i * (1.0 - i);
    dpre[base + hidden] = dct * c_prev[unit] * f * (1.0 - f);
    dpre[base + 2 * hidden] = dct * i * (1.0 - g * g);
    dpre[base + 3 * hidden] = dh * tanh_c * o * (1.0 - o);
    dc_prev[unit] = dct * f;
}

/// A contiguous f32 tensor of `shape`, its values unset, on `like`'s device.
fn empty(like: &CubeTensor, shape: [usize; 2]) -> CubeTensor {
    empty_device_contiguous_dtype(like.client.clone(), like.device.clone(), shape.into(), DType::F32)
}

/// The launch grid of one thread per unit.
fn grid(like: &CubeTensor, units: usize) -> (CubeCount, CubeDim) {
    let dim = CubeDim::new(&like.client, units);
    (calculate_cube_count_elemwise(&like.client, units, dim), dim)
}

/// The inputs as contiguous f32 rows; the kernels are written for f32 only.
fn rows(t: CubeTensor) -> CubeTensor {
    assert_eq!(t.dtype, DType::F32, "the LSTM cell kernels are f32 only");
    into_contiguous(t)
}

impl LstmOps for CubeBackend {
    fn lstm_cell(pre: FloatTensor<Self>, c_prev: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (pre, c_prev) = (rows(pre), rows(c_prev));
        let [b, g4] = pre.shape().dims::<2>();
        let hidden = g4 / 4;
        let (act, h, c) = (empty(&pre, [b, g4]), empty(&pre, [b, hidden]), empty(&pre, [b, hidden]));
        let (count, dim) = grid(&pre, b * hidden);
        let client = pre.client.clone();
        cell_forward_kernel::launch(
            &client,
            count,
            dim,
            pre.into_tensor_arg(),
            c_prev.into_tensor_arg(),
            act.clone().into_tensor_arg(),
            h.clone().into_tensor_arg(),
            c.clone().into_tensor_arg(),
            hidden as u32,
        );
        (act, h, c)
    }

    fn lstm_cell_backward(
        act: FloatTensor<Self>,
        c_prev: FloatTensor<Self>,
        c_t: FloatTensor<Self>,
        dh: FloatTensor<Self>,
        dc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (act, c_prev, c_t, dh, dc) = (rows(act), rows(c_prev), rows(c_t), rows(dh), rows(dc));
        let [b, g4] = act.shape().dims::<2>();
        let hidden = g4 / 4;
        let (dpre, dc_prev) = (empty(&act, [b, g4]), empty(&act, [b, hidden]));
        let (count, dim) = grid(&act, b * hidden);
        let client = act.client.clone();
        cell_backward_kernel::launch(
            &client,
            count,
            dim,
            act.into_tensor_arg(),
            c_prev.into_tensor_arg(),
            c_t.into_tensor_arg(),
            dh.into_tensor_arg(),
            dc.into_tensor_arg(),
            dpre.clone().into_tensor_arg(),
            dc_prev.clone().into_tensor_arg(),
            hidden as u32,
        );
        (dpre, dc_prev)
    }
}
