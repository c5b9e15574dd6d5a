//! A fused LSTM: one linear map x → 4H for the input and one h → 4H per step, gates in
//! PyTorch's order (input, forget, cell, output).
//!
//! burn's stock `nn::Lstm` runs eight small matmuls per step; this does two.

use burn::module::Module;
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::tensor::activation::{sigmoid, tanh};
use burn::tensor::{Device, Tensor};

/// (h, c), each [batch, hidden].
#[derive(Clone, Debug)]
pub struct LstmState {
    pub h: Tensor<2>,
    pub c: Tensor<2>,
}

#[derive(Module, Debug)]
pub struct FusedLstm {
    /// x → 4H, with the gates' bias.
    pub input: Linear,
    /// h → 4H, no bias (one bias is enough).
    pub hidden: Linear,
}

/// Sizes of a [`FusedLstm`].
#[derive(Clone, Copy, Debug)]
pub struct FusedLstmConfig {
    pub d_input: usize,
    pub d_hidden: usize,
}

impl FusedLstmConfig {
    /// Weights uniform in ±1/√H, as PyTorch initialises its LSTM.
    pub fn init(&self, device: &Device) -> FusedLstm {
        let k = 1.0 / (self.d_hidden as f64).sqrt();
        let init = Initializer::Uniform { min: -k, max: k };
        FusedLstm {
            input: LinearConfig::new(self.d_input, 4 * self.d_hidden).with_initializer(init.clone()).init(device),
            hidden: LinearConfig::new(self.d_hidden, 4 * self.d_hidden).with_bias(false).with_initializer(init).init(device),
        }
    }
}

impl FusedLstm {
    pub fn hidden_size(&self) -> usize {
        self.hidden.weight.dims()[0]
    }

    /// One step from the already projected input gates [B, 4H].
    pub fn cell(&self, gates_x: Tensor<2>, state: LstmState) -> LstmState {
        let hsize = self.hidden_size();
        let gates = gates_x + self.hidden.forward(state.h);
        let [b, _] = gates.dims();
        // σ over all four gates at once, then tanh for the cell gate.
        let act = sigmoid(gates.clone());
        let i = act.clone().slice([0..b, 0..hsize]);
        let f = act.clone().slice([0..b, hsize..2 * hsize]);
        let o = act.slice([0..b, 3 * hsize..4 * hsize]);
        let g = tanh(gates.slice([0..b, 2 * hsize..3 * hsize]));
        let c = f * state.c + i * g;
        let h = o * tanh(c.clone());
        LstmState { h, c }
    }

    /// The last hidden state of a sequence [B, T, D], from zeros.
    ///
    /// Each step projects its own input: projecting the whole sequence ahead (one matmul) and
    /// slicing a step out of it is the same arithmetic, but under autodiff every slice of a
    /// tracked tensor costs, in the backward pass, a zero tensor of the whole sequence's size
    /// (burn's slice gradient is zeros + slice_assign): T of them, [B, T, 4H] each. Slicing
    /// the input instead slices data (or a small tracked [B, T, D]).
    pub fn last_hidden(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, t, d] = x.dims();
        let hsize = self.hidden_size();
        let device = x.device();
        let mut state = LstmState { h: Tensor::zeros([b, hsize], &device), c: Tensor::zeros([b, hsize], &device) };
        for step in 0..t {
            let xt = x.clone().slice([0..b, step..step + 1, 0..d]).reshape([b, d]);
            state = self.cell(self.input.forward(xt), state);
        }
        state.h
    }
}
