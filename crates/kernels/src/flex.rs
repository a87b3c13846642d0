//! navrl's convolution (with its ReLU) and max-pool as a burn backend extension on Flex
//! (burn's pure-Rust CPU backend), with their own backward passes under autodiff: Flex's
//! generic kernels do not fit the network's shapes (conv1's three input channels take a
//! per-tap path, and a 3x3 pool costs as much as a convolution there).

use std::borrow::Cow;
use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::NodeId;
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ActivationOps, ConvOptions, FloatTensorOps, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Autodiff, Backend, DType, Flex, TensorMetadata};
use burn::tensor::TensorData;

use super::acting;
use super::conv::{self, Geometry};
use super::laid_out;
use super::linear;
use super::pool::{self, PoolGeometry};
use super::threads::threads;

/// Stride and zero padding, per axis (height, width), and whether a ReLU follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvParams {
    pub stride: [usize; 2],
    pub pad: [usize; 2],
    pub relu: bool,
}

impl ConvParams {
    fn options(self) -> ConvOptions<2> {
        ConvOptions::new(self.stride, self.pad, [1, 1], 1)
    }
}

#[backend_extension(Flex, Autodiff)]
pub trait FastConv: Backend {
    /// conv(x, weight) + bias over NCHW, with dilation 1 and one group, then the ReLU if
    /// `params.relu`.
    fn navrl_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        params: ConvParams,
    ) -> FloatTensor<Self>;

    /// Max over `kernel` x `kernel` windows every `stride` pixels, no padding.
    fn navrl_max_pool2d(x: FloatTensor<Self>, kernel: usize, stride: usize) -> FloatTensor<Self>;

    /// x [m, k] · weight [k, n] + bias [n].
    fn navrl_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

/// (m, k, n) of a linear layer when the kernel takes it: f32, rank 2, shapes that agree.
fn linear_dims(x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor) -> Option<[usize; 3]> {
    let f32s = [x, weight, bias].iter().all(|t| t.dtype() == DType::F32);
    let (xs, ws, bs) = (x.shape(), weight.shape(), bias.shape());
    (f32s && xs.rank() == 2 && ws.rank() == 2 && bs.rank() == 1 && xs[1] == ws[0] && bs[0] == ws[1])
        .then(|| [xs[0], xs[1], ws[1]])
}

fn dims4(t: &FlexTensor) -> [usize; 4] {
    t.shape().dims::<4>()
}

/// The f32 elements in row-major order, copied only when the layout is not already that.
/// Callers check the dtype first ([`geometry`]).
fn f32s(t: &FlexTensor) -> Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(
            t.to_contiguous()
                .into_data()
                .try_into_vec::<f32>()
                .expect("an f32 tensor (dtype checked by geometry)"),
        ),
    }
}

fn tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

/// The geometry when the kernels take this case (f32 throughout, shapes that fit).
fn geometry(x: &FlexTensor, weight: &FlexTensor, p: ConvParams) -> Option<Geometry> {
    if x.dtype() != DType::F32 || weight.dtype() != DType::F32 {
        return None;
    }
    Geometry::new(dims4(x), dims4(weight), p.stride, p.pad)
}

/// The ReLU the kernels do not fuse, for the cases they do not take.
fn flex_relu(y: FlexTensor, relu: bool) -> FlexTensor {
    if relu {
        Flex::relu(y)
    } else {
        y
    }
}

fn flex_pool(x: FlexTensor, kernel: usize, stride: usize) -> FlexTensor {
    Flex::max_pool2d(x, [kernel, kernel], [stride, stride], [0, 0], [1, 1], false)
}

fn pool_geometry(x: &FlexTensor, kernel: usize, stride: usize) -> Option<PoolGeometry> {
    (x.dtype() == DType::F32)
        .then(|| PoolGeometry::new(dims4(x), kernel, stride))
        .flatten()
        .filter(|g| g.batch * g.channels * g.h * g.w <= u32::MAX as usize)
}

impl FastConv for Flex {
    fn navrl_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        params: ConvParams,
    ) -> FlexTensor {
        let Some(g) = geometry(&x, &weight, params) else {
            let y = Flex::conv2d(x, weight, Some(bias), params.options());
            return flex_relu(y, params.relu);
        };
        let (xs, bs) = (f32s(&x), f32s(&bias));
        let y = if g.batch <= acting::FEW_IMAGES {
            let packed = match weight.as_slice::<f32>() {
                Some(w) => laid_out::weight(&weight, w, &g),
                None => Arc::new(acting::pack_once(&g, &f32s(&weight))),
            };
            acting::forward(&g, &xs, &packed, &bs, params.relu, threads())
        } else {
            conv::forward(&g, &xs, &f32s(&weight), &bs, params.relu)
        };
        tensor(y, vec![g.batch, g.c_out, g.oh, g.ow])
    }

    fn navrl_max_pool2d(x: FlexTensor, kernel: usize, stride: usize) -> FlexTensor {
        let Some(g) = pool_geometry(&x, kernel, stride) else {
            return flex_pool(x, kernel, stride);
        };
        let (y, _) = pool::forward(&g, &f32s(&x), false);
        tensor(y, vec![g.batch, g.channels, g.oh, g.ow])
    }

    fn navrl_linear(x: FlexTensor, weight: FlexTensor, bias: FlexTensor) -> FlexTensor {
        let Some([m, k, n]) = linear_dims(&x, &weight, &bias) else {
            let y = Flex::float_matmul(x, weight);
            return Flex::float_add(y, bias);
        };
        tensor(
            linear::forward(&f32s(&x), &f32s(&weight), &f32s(&bias), m, k, n),
            vec![m, n],
        )
    }
}

#[derive(Debug)]
struct NavrlConv2d;

impl Backward<Flex, 3> for NavrlConv2d {
    /// x, weight, the shape, and the output when a ReLU was fused (its mask).
    type State = (NodeId, NodeId, Geometry, Option<FlexTensor>);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_w, node_b] = ops.parents;
        let mut grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        let (x_state, w_state, g, y) = ops.state;
        if let Some(y) = y {
            grad = Flex::relu_backward(y, grad);
        }
        let dy = f32s(&grad);
        if let Some(node) = node_x {
            let weight: FlexTensor = checkpointer.retrieve_node_output(w_state);
            let dx = conv::backward_x(&g, &f32s(&weight), &dy);
            grads.register::<Flex>(node.id, tensor(dx, vec![g.batch, g.c_in, g.h, g.w]));
        }
        if node_w.is_some() || node_b.is_some() {
            let x: FlexTensor = checkpointer.retrieve_node_output(x_state);
            let (dw, db) = conv::backward_weight(&g, &f32s(&x), &dy);
            if let Some(node) = node_w {
                grads.register::<Flex>(node.id, tensor(dw, vec![g.c_out, g.c_in, g.kh, g.kw]));
            }
            if let Some(node) = node_b {
                grads.register::<Flex>(node.id, tensor(db, vec![g.c_out]));
            }
        }
    }
}

#[derive(Debug)]
struct NavrlMaxPool2d;

/// Where each maximum came from: flat input indices, one per output.
#[derive(Clone, Debug)]
struct PoolState {
    geometry: PoolGeometry,
    indices: Arc<[u32]>,
}

impl Backward<Flex, 1> for NavrlMaxPool2d {
    type State = PoolState;

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x] = ops.parents;
        let grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        if let Some(node) = node_x {
            let g = ops.state.geometry;
            let dx = pool::backward(&g, &ops.state.indices, &f32s(&grad));
            grads.register::<Flex>(node.id, tensor(dx, vec![g.batch, g.channels, g.h, g.w]));
        }
    }
}

#[derive(Debug)]
struct NavrlLinear;

impl Backward<Flex, 3> for NavrlLinear {
    /// x, weight, and (m, k, n).
    type State = (NodeId, NodeId, [usize; 3]);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_w, node_b] = ops.parents;
        let grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        let (x_state, w_state, [m, k, n]) = ops.state;
        let dy = f32s(&grad);
        if let Some(node) = node_x {
            let weight: FlexTensor = checkpointer.retrieve_node_output(w_state);
            let dx = linear::backward_x(&f32s(&weight), &dy, m, k, n);
            grads.register::<Flex>(node.id, tensor(dx, vec![m, k]));
        }
        if node_w.is_some() || node_b.is_some() {
            let x: FlexTensor = checkpointer.retrieve_node_output(x_state);
            let (dw, db) = linear::backward_weight(&f32s(&x), &dy, m, k, n);
            if let Some(node) = node_w {
                grads.register::<Flex>(node.id, tensor(dw, vec![k, n]));
            }
            if let Some(node) = node_b {
                grads.register::<Flex>(node.id, tensor(db, vec![n]));
            }
        }
    }
}

/// An op on (x, weight, bias) under autodiff whose backward reads x and the weight: both
/// checkpointed when the op is tracked, `forward` run once on the inner tensors either way,
/// the backward's state made from the checkpoints and the output.
fn with_weight<C: CheckpointStrategy, O: Backward<Flex, 3>>(
    op: O,
    [x, weight, bias]: [FloatTensor<Autodiff<Flex, C>>; 3],
    forward: impl FnOnce(FlexTensor, FlexTensor, FlexTensor) -> FlexTensor,
    state: impl FnOnce(NodeId, NodeId, &FlexTensor) -> O::State,
) -> FloatTensor<Autodiff<Flex, C>> {
    let prep = op.prepare::<C>([x.node(), weight.node(), bias.node()]);
    match prep.compute_bound().stateful() {
        OpsKind::Tracked(mut prep) => {
            let (x_state, w_state) = (prep.checkpoint(&x), prep.checkpoint(&weight));
            let y = forward(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
            );
            let state = state(x_state, w_state, &y);
            prep.finish(state, y)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(
            x.into_primitive(),
            weight.into_primitive(),
            bias.into_primitive(),
        )),
    }
}

impl<C: CheckpointStrategy> FastConv for Autodiff<Flex, C> {
    fn navrl_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        params: ConvParams,
    ) -> FloatTensor<Self> {
        let Some(g) = geometry(x.primitive(), weight.primitive(), params) else {
            // Burn's convolution, with its own backward, for what the kernels do not take.
            let y = Self::conv2d(x, weight, Some(bias), params.options());
            return if params.relu { Self::relu(y) } else { y };
        };
        with_weight::<C, _>(
            NavrlConv2d,
            [x, weight, bias],
            |x, w, b| Flex::navrl_conv2d(x, w, b, params),
            |x, w, y| (x, w, g, params.relu.then(|| y.clone())),
        )
    }

    fn navrl_max_pool2d(x: FloatTensor<Self>, kernel: usize, stride: usize) -> FloatTensor<Self> {
        let Some(g) = pool_geometry(x.primitive(), kernel, stride) else {
            return Self::max_pool2d(x, [kernel, kernel], [stride, stride], [0, 0], [1, 1], false);
        };
        match NavrlMaxPool2d
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (y, indices) = pool::forward(&g, &f32s(&x.into_primitive()), true);
                let state = PoolState {
                    geometry: g,
                    indices: indices.unwrap_or_default().into(),
                };
                prep.finish(state, tensor(y, vec![g.batch, g.channels, g.oh, g.ow]))
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(Flex::navrl_max_pool2d(x.into_primitive(), kernel, stride))
            }
        }
    }

    fn navrl_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let Some(dims) = linear_dims(x.primitive(), weight.primitive(), bias.primitive()) else {
            let y = Self::float_matmul(x, weight);
            return Self::float_add(y, bias);
        };
        with_weight::<C, _>(
            NavrlLinear,
            [x, weight, bias],
            Flex::navrl_linear,
            |x, w, _| (x, w, dims),
        )
    }
}
