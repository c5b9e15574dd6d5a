//! The CPU's numeric kernels, on row-major slices, vectorised for the CPU it runs on: the one
//! run-time choice of vector code ([`simd`]), the LSTM cell's elementwise step forward and back
//! ([`cell`]: the CPU's one copy of the gate arithmetic), the products (the `gemm` crate and our
//! packed [`panels`]), and on them the recurrence ([`recurrence`]) and the decoder's window
//! ([`decode`]). The Flex implementation of [`super::lstm_op`] and the batch-1 generator
//! ([`super::host`]) are built from these.

pub(crate) mod cell;
pub(crate) mod decode;
pub(crate) mod matmul;
pub(crate) mod panels;
pub(crate) mod recurrence;
pub(crate) mod simd;

pub(crate) use decode::{DecodeInputs, DecodeShape, DecodeTape, DecodeTapeRef, DecodeWeights, decode_backward, decode_forward};
pub(crate) use matmul::matmul;
pub(crate) use recurrence::{GateInput, StepWeight, Tape, projection_backward, recurrence_backward, recurrence_forward};
pub use simd::vector_isa;
