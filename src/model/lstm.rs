//! An LSTM layer: one linear map x → 4H for the input and the recurrence, a whole sequence
//! as one fused op ([`super::lstm_op::sequence`]; the decoder steps through its window op,
//! [`super::lstm_op::decode_window`]), gates in PyTorch's order (input, forget, cell, output).
//! Its state is [h, c] in one [B, 2H] tensor, as the op takes and returns it.

use burn::module::Module;
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

use super::lstm_op::sequence;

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

    /// The last hidden state of a sequence [B, T, D], from zeros.
    pub fn last_hidden(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, _, _] = x.dims();
        let h = self.hidden_size();
        let device = self.hidden.weight.device();
        let bias = match &self.input.bias {
            Some(bias) => bias.val(),
            None => Tensor::zeros([4 * h], &device),
        };
        // Step-major, so that each step's input is one contiguous block for the op.
        let hc = sequence(x.swap_dims(0, 1), self.input.weight.val(), bias, Tensor::zeros([b, 2 * h], &device), self.hidden.weight.val());
        hc.slice([0..b, 0..h])
    }
}
