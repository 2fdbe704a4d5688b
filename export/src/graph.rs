//! A small builder over the ONNX protobuf messages: graph inputs and outputs, initializers and
//! nodes with fresh value names, so the layers of the policy read as a sequence of operators.
use onnx_protobuf::{
    attribute_proto::AttributeType, tensor_proto::DataType, tensor_shape_proto, type_proto, AttributeProto, GraphProto,
    ModelProto, NodeProto, OperatorSetIdProto, StringStringEntryProto, TensorProto, TensorShapeProto, TypeProto,
    ValueInfoProto,
};
use protobuf::Message;

/// The ONNX IR version written (onnxruntime ≥ 1.14 reads it).
const IR_VERSION: i64 = 8;
/// The operator set of the default domain the graph uses.
pub const OPSET: i64 = 17;
/// The symbolic batch dimension of every input and output.
pub const BATCH: &str = "batch";

/// One dimension of an input or output: the batch, or a fixed size.
#[derive(Clone, Copy, Debug)]
pub enum Dim {
    /// The symbolic batch size.
    Batch,
    /// A fixed size.
    Fixed(usize),
}

/// An element type of an input or output.
#[derive(Clone, Copy, Debug)]
pub enum Elem {
    /// float32.
    F32,
    /// int64 (discrete actions).
    I64,
    /// bool (episode starts).
    Bool,
}

impl Elem {
    fn data_type(self) -> DataType {
        match self {
            Elem::F32 => DataType::FLOAT,
            Elem::I64 => DataType::INT64,
            Elem::Bool => DataType::BOOL,
        }
    }
}

/// An attribute value of a node.
pub enum Attr {
    /// One integer.
    Int(i64),
    /// A list of integers.
    Ints(Vec<i64>),
    /// One float.
    Float(f32),
}

/// A graph under construction; values are named `v{k}` in creation order.
#[derive(Default)]
pub struct Graph {
    graph: GraphProto,
    next: usize,
}

impl Graph {
    /// Declares a graph input.
    pub fn input(&mut self, name: &str, elem: Elem, dims: &[Dim], doc: &str) -> String {
        self.graph.input.push(value_info(name, elem, dims, doc));
        name.to_owned()
    }

    /// Declares `value` as the graph output `name` (through an Identity, so any value can be
    /// exported under a stable name).
    pub fn output(&mut self, value: &str, name: &str, elem: Elem, dims: &[Dim], doc: &str) {
        self.node_named("Identity", &[value], vec![], name);
        self.graph.output.push(value_info(name, elem, dims, doc));
    }

    /// A float32 constant of shape `dims`.
    pub fn f32s(&mut self, dims: &[usize], data: Vec<f32>) -> String {
        debug_assert_eq!(dims.iter().product::<usize>(), data.len());
        self.constant(dims, DataType::FLOAT, |t| t.float_data = data)
    }

    /// A float64 constant of shape `dims`.
    pub fn f64s(&mut self, dims: &[usize], data: Vec<f64>) -> String {
        self.constant(dims, DataType::DOUBLE, |t| t.double_data = data)
    }

    /// An int64 constant of shape `dims` (shapes, axes, indices).
    pub fn i64s(&mut self, dims: &[usize], data: Vec<i64>) -> String {
        self.constant(dims, DataType::INT64, |t| t.int64_data = data)
    }

    /// An initializer of type `ty` and shape `dims` whose values `fill` sets.
    fn constant(&mut self, dims: &[usize], ty: DataType, fill: impl FnOnce(&mut TensorProto)) -> String {
        let name = self.fresh();
        let mut t = tensor(&name, dims, ty);
        fill(&mut t);
        self.graph.initializer.push(t);
        name
    }

    /// A float32 scalar constant.
    pub fn scalar(&mut self, v: f32) -> String {
        self.f32s(&[], vec![v])
    }

    /// A 1-d int64 constant (a shape or a list of axes).
    pub fn ints(&mut self, v: &[i64]) -> String {
        self.i64s(&[v.len()], v.to_vec())
    }

    /// Adds a node with one output and returns that output's name.
    pub fn op(&mut self, op: &str, inputs: &[&str], attrs: Vec<(&str, Attr)>) -> String {
        let out = self.fresh();
        self.node_named(op, inputs, attrs, &out);
        out
    }

    /// Adds a node with `outputs` outputs and returns their names.
    pub fn op_n(&mut self, op: &str, inputs: &[&str], attrs: Vec<(&str, Attr)>, outputs: usize) -> Vec<String> {
        let names: Vec<String> = (0..outputs).map(|_| self.fresh()).collect();
        self.push(op, inputs, attrs, names.clone());
        names
    }

    /// The finished model, with the default-domain operator set and `metadata` as its
    /// metadata properties.
    pub fn model(self, doc: &str, metadata: &[(&str, String)]) -> ModelProto {
        let mut model = ModelProto::new();
        model.ir_version = IR_VERSION;
        model.producer_name = "soap-rl".into();
        model.producer_version = env!("CARGO_PKG_VERSION").into();
        model.doc_string = doc.into();
        let mut opset = OperatorSetIdProto::new();
        opset.version = OPSET;
        model.opset_import.push(opset);
        for (key, value) in metadata {
            let mut entry = StringStringEntryProto::new();
            entry.key = (*key).into();
            entry.value = value.clone();
            model.metadata_props.push(entry);
        }
        let mut graph = self.graph;
        graph.name = "soap_rl_policy".into();
        model.graph = protobuf::MessageField::some(graph);
        model
    }

    fn node_named(&mut self, op: &str, inputs: &[&str], attrs: Vec<(&str, Attr)>, out: &str) {
        self.push(op, inputs, attrs, vec![out.to_owned()]);
    }

    fn push(&mut self, op: &str, inputs: &[&str], attrs: Vec<(&str, Attr)>, outputs: Vec<String>) {
        let mut node = NodeProto::new();
        node.op_type = op.into();
        node.name = format!("{op}_{}", self.graph.node.len());
        node.input = inputs.iter().map(|s| (*s).to_owned()).collect();
        node.output = outputs;
        node.attribute = attrs.into_iter().map(|(name, v)| attribute(name, v)).collect();
        self.graph.node.push(node);
    }

    fn fresh(&mut self) -> String {
        self.next += 1;
        format!("v{}", self.next)
    }
}

/// The serialised model.
pub fn to_bytes(model: &ModelProto) -> Result<Vec<u8>, protobuf::Error> {
    model.write_to_bytes()
}

fn tensor(name: &str, dims: &[usize], ty: DataType) -> TensorProto {
    let mut t = TensorProto::new();
    t.name = name.into();
    t.dims = dims.iter().map(|&d| d as i64).collect();
    t.data_type = ty as i32;
    t
}

fn attribute(name: &str, value: Attr) -> AttributeProto {
    let mut a = AttributeProto::new();
    a.name = name.into();
    let ty = match value {
        Attr::Int(i) => {
            a.i = i;
            AttributeType::INT
        }
        Attr::Ints(v) => {
            a.ints = v;
            AttributeType::INTS
        }
        Attr::Float(f) => {
            a.f = f;
            AttributeType::FLOAT
        }
    };
    a.type_ = ty.into();
    a
}

fn value_info(name: &str, elem: Elem, dims: &[Dim], doc: &str) -> ValueInfoProto {
    let mut shape = TensorShapeProto::new();
    for d in dims {
        let mut dim = tensor_shape_proto::Dimension::new();
        dim.value = Some(match d {
            Dim::Batch => tensor_shape_proto::dimension::Value::DimParam(BATCH.into()),
            Dim::Fixed(n) => tensor_shape_proto::dimension::Value::DimValue(*n as i64),
        });
        shape.dim.push(dim);
    }
    let mut tensor_type = type_proto::Tensor::new();
    tensor_type.elem_type = elem.data_type() as i32;
    tensor_type.shape = protobuf::MessageField::some(shape);
    let mut ty = TypeProto::new();
    ty.value = Some(type_proto::Value::TensorType(tensor_type));
    let mut info = ValueInfoProto::new();
    info.name = name.into();
    info.doc_string = doc.into();
    info.type_ = protobuf::MessageField::some(ty);
    info
}

/// Shorthands for the operators the policy graph uses most.
impl Graph {
    /// `x` reshaped to `shape` (one −1 allowed, 0 copies the input's dimension).
    pub fn reshape(&mut self, x: &str, shape: &[i64]) -> String {
        let s = self.ints(shape);
        self.op("Reshape", &[x, &s], vec![])
    }

    /// `x` with size-1 axes inserted at `axes`.
    pub fn unsqueeze(&mut self, x: &str, axes: &[i64]) -> String {
        let a = self.ints(axes);
        self.op("Unsqueeze", &[x, &a], vec![])
    }

    /// Σ over `axes`, keeping them as size 1 when `keep`.
    pub fn sum(&mut self, x: &str, axes: &[i64], keep: bool) -> String {
        let a = self.ints(axes);
        self.op("ReduceSum", &[x, &a], vec![("keepdims", Attr::Int(keep as i64))])
    }

    /// The index of the largest value along `axis` (the first of equals), axis removed.
    pub fn argmax(&mut self, x: &str, axis: i64) -> String {
        self.op(
            "ArgMax",
            &[x],
            vec![("axis", Attr::Int(axis)), ("keepdims", Attr::Int(0))],
        )
    }

    /// A binary element-wise operator with broadcasting (`Add`, `Mul`, ...).
    pub fn bin(&mut self, op: &str, a: &str, b: &str) -> String {
        self.op(op, &[a, b], vec![])
    }

    /// Columns `start..end` of axis `axis`.
    pub fn slice(&mut self, x: &str, axis: i64, start: usize, end: usize) -> String {
        let (s, e, a) = (self.ints(&[start as i64]), self.ints(&[end as i64]), self.ints(&[axis]));
        self.op("Slice", &[x, &s, &e, &a], vec![])
    }
}
