//! The Q-network: AlexNetDuel and its scaled presets, train types that really freeze,
//! parameter and MAC accounting, input standardisation, checkpoints, backend devices.
//! Knows nothing of the simulator.

mod checkpoint;
mod config;
mod device;
#[cfg(feature = "flex")]
pub mod head_slices;
mod input;
mod net;
pub mod onnx;
mod q_values;
mod spec;
mod train_type;

/// The device a model's tensors live on (the backend picked at run time).
pub use burn::prelude::Device;
pub use checkpoint::{
    header_of_bytes, load, load_bytes, load_conv_weights, read_header, save, to_bytes,
    CheckpointHeader,
};
pub use config::{Backend, ModelConfig};
pub use device::{device_for, device_of, tensor_values};
pub use input::{frames_to_tensor, standardize_into};
#[cfg(feature = "flex")]
pub use navrl_kernels::HostValues;
pub use navrl_kernels::{
    conv2d_relu, in_parallel, keep_large_blocks, kernels_inline, linear, linear_backward_weight,
    linear_backward_x, linear_forward, max_pool2d, on_flex, par_for_each,
    set_threads as set_kernel_threads, threads as kernel_threads, Board,
};
pub use net::{seeded_linear, AlexNetDuel};
pub use q_values::q_values;
pub use spec::{ConvSpec, LayerRow, NetSpec};
pub use train_type::{TrainType, FC_LEVELS};
