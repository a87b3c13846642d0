//! The whole AlexNetDuel forward as an ONNX graph (opset 17), written by navrl (burn exports
//! none): camera frames in as `frames`, uint8 [batch, height, width, 3] with a dynamic batch;
//! per-image standardisation as [`super::standardize_into`] does it; the convolutions with
//! ReLU and max-pools; both fully connected streams; Q = V + A - mean(A) out as `q_values`,
//! float [batch, actions]. The checkpoint's header (preset, actions, train type, step) and
//! navrl's version are in the model's metadata. Weights are float32 initialisers.

use burn::prelude::*;

use super::checkpoint::CheckpointHeader;
use super::net::AlexNetDuel;
use super::train_type::FC_LEVELS;
use crate::wire::Message;

const OPSET: i64 = 17;
/// ONNX's IR version for opset 17 (onnx 1.12).
const IR_VERSION: i64 = 8;
const FLOAT: i64 = 1;
const UINT8: i64 = 2;

// AttributeProto's types.
const ATTR_INT: i64 = 2;
const ATTR_INTS: i64 = 7;

enum Attr<'a> {
    Int(&'a str, i64),
    Ints(&'a str, &'a [i64]),
}

fn attribute(a: &Attr) -> Message {
    match a {
        Attr::Int(name, v) => Message::new().string(1, name).int(3, *v).int(20, ATTR_INT),
        Attr::Ints(name, vs) => vs
            .iter()
            .fold(Message::new().string(1, name), |m, v| m.int(8, *v))
            .int(20, ATTR_INTS),
    }
}

/// The graph as it is built: nodes and initialisers, each name unique.
struct Graph {
    nodes: Vec<Message>,
    inits: Vec<Message>,
    count: usize,
}

impl Graph {
    /// A node of `op` on `inputs`; returns its output's name.
    fn node(&mut self, op: &str, inputs: &[&str], attrs: &[Attr]) -> String {
        self.count += 1;
        let out = format!("{}_{}", op.to_lowercase(), self.count);
        self.node_to(op, inputs, attrs, &out)
    }

    /// A node of `op` on `inputs` whose output is named `out`.
    fn node_to(&mut self, op: &str, inputs: &[&str], attrs: &[Attr], out: &str) -> String {
        let mut n = Message::new();
        for i in inputs {
            n = n.string(1, i);
        }
        n = n.string(2, out).string(3, out).string(4, op);
        for a in attrs {
            n = n.message(5, &attribute(a));
        }
        self.nodes.push(n);
        out.to_string()
    }

    /// A float32 initialiser `name` of `dims` holding `values`.
    fn init(&mut self, name: &str, dims: &[usize], values: &[f32]) -> String {
        let mut t = Message::new();
        for d in dims {
            t = t.int(1, *d as i64);
        }
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.inits
            .push(t.int(2, FLOAT).string(8, name).bytes(9, &raw));
        name.to_string()
    }

    /// A linear layer: x W + b (burn keeps W as [inputs, outputs]).
    fn linear(&mut self, x: &str, name: &str, l: &burn::nn::Linear) -> String {
        let w = l.weight.val();
        let dims = w.dims();
        let w = self.init(&format!("{name}.weight"), &dims, &values(w));
        let inputs = match &l.bias {
            Some(b) => {
                let b = b.val();
                let bn = self.init(&format!("{name}.bias"), &b.dims(), &values(b));
                vec![x.to_string(), w, bn]
            }
            None => vec![x.to_string(), w],
        };
        let refs: Vec<&str> = inputs.iter().map(String::as_str).collect();
        self.node("Gemm", &refs, &[])
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

/// A tensor's type for an input or output: `elem` over `dims` (None: the dynamic batch).
fn value_info(name: &str, elem: i64, dims: &[Option<usize>]) -> Message {
    let mut shape = Message::new();
    for d in dims {
        let dim = match d {
            Some(n) => Message::new().int(1, *n as i64),
            None => Message::new().string(2, "batch"),
        };
        shape = shape.message(1, &dim);
    }
    let tensor = Message::new().int(1, elem).message(2, &shape);
    let ty = Message::new().message(1, &tensor);
    Message::new().string(1, name).message(2, &ty)
}

/// The ONNX model of `model` (a ModelProto's bytes).
pub fn export(model: &AlexNetDuel, header: &CheckpointHeader) -> Vec<u8> {
    let spec = &header.net;
    let [h, w] = spec.input;
    let mut g = Graph {
        nodes: vec![],
        inits: vec![],
        count: 0,
    };
    // Standardisation: (x / 255 - mean) / max(std, 1 / sqrt(n)) over each image.
    let n = (3 * h * w) as f32;
    let scale = g.init("inv_255", &[], &[1.0 / 255.0]);
    let floor = g.init("std_floor", &[], &[1.0 / n.sqrt()]);
    let x = g.node("Cast", &["frames"], &[Attr::Int("to", FLOAT)]);
    let x = g.node("Mul", &[&x, &scale], &[]);
    let axes = [1, 2, 3];
    let mean = g.node(
        "ReduceMean",
        &[&x],
        &[Attr::Ints("axes", &axes), Attr::Int("keepdims", 1)],
    );
    let d = g.node("Sub", &[&x, &mean], &[]);
    let sq = g.node("Mul", &[&d, &d], &[]);
    let var = g.node(
        "ReduceMean",
        &[&sq],
        &[Attr::Ints("axes", &axes), Attr::Int("keepdims", 1)],
    );
    let std = g.node("Sqrt", &[&var], &[]);
    let std = g.node("Max", &[&std, &floor], &[]);
    let x = g.node("Div", &[&d, &std], &[]);
    let mut x = g.node("Transpose", &[&x], &[Attr::Ints("perm", &[0, 3, 1, 2])]);
    for (i, (conv, c)) in model.convs.iter().zip(&spec.convs).enumerate() {
        let wt = conv.weight.val();
        let wn = g.init(&format!("convs.{i}.weight"), &wt.dims(), &values(wt));
        let mut inputs = vec![x.clone(), wn];
        if let Some(b) = &conv.bias {
            let b = b.val();
            inputs.push(g.init(&format!("convs.{i}.bias"), &b.dims(), &values(b)));
        }
        let refs: Vec<&str> = inputs.iter().map(String::as_str).collect();
        let (k, s, p) = (c.kernel as i64, c.stride as i64, c.pad as i64);
        let y = g.node(
            "Conv",
            &refs,
            &[
                Attr::Ints("kernel_shape", &[k, k]),
                Attr::Ints("strides", &[s, s]),
                Attr::Ints("pads", &[p, p, p, p]),
            ],
        );
        x = g.node("Relu", &[&y], &[]);
        if c.pool {
            x = g.node(
                "MaxPool",
                &[&x],
                &[
                    Attr::Ints("kernel_shape", &[3, 3]),
                    Attr::Ints("strides", &[2, 2]),
                ],
            );
        }
    }
    let flat = g.node("Flatten", &[&x], &[Attr::Int("axis", 1)]);
    let (mut a, mut v) = (flat.clone(), flat);
    for l in 0..FC_LEVELS {
        a = g.linear(&a, &format!("adv.{l}"), &model.adv[l]);
        v = g.linear(&v, &format!("val.{l}"), &model.val[l]);
        if l + 1 < FC_LEVELS {
            a = g.node("Relu", &[&a], &[]);
            v = g.node("Relu", &[&v], &[]);
        }
    }
    let mean_a = g.node(
        "ReduceMean",
        &[&a],
        &[Attr::Ints("axes", &[1]), Attr::Int("keepdims", 1)],
    );
    let centred = g.node("Sub", &[&a, &mean_a], &[]);
    g.node_to("Add", &[&v, &centred], &[], "q_values");
    let mut graph = Message::new();
    for n in &g.nodes {
        graph = graph.message(1, n);
    }
    graph = graph.string(2, "alexnet_duel");
    for t in &g.inits {
        graph = graph.message(5, t);
    }
    graph = graph
        .message(
            11,
            &value_info("frames", UINT8, &[None, Some(h), Some(w), Some(3)]),
        )
        .message(
            12,
            &value_info("q_values", FLOAT, &[None, Some(spec.actions)]),
        );
    let meta = [
        ("navrl_version", env!("CARGO_PKG_VERSION").to_string()),
        ("preset", header.preset.clone()),
        ("actions", header.actions.to_string()),
        ("train_type", header.train_type.to_string()),
        ("step", header.step.to_string()),
        (
            "input",
            "uint8 RGB frames [batch, height, width, 3], row 0 at the top".into(),
        ),
    ];
    let mut m = Message::new()
        .int(1, IR_VERSION)
        .string(2, "navrl")
        .string(3, env!("CARGO_PKG_VERSION"))
        .message(7, &graph)
        .message(8, &Message::new().string(1, "").int(2, OPSET));
    for (k, v) in meta {
        m = m.message(14, &Message::new().string(1, k).string(2, &v));
    }
    m.into_bytes()
}
