"""Converting a TFLite model into an ONNX graph in memory, for the op set of BlazePose's landmark model.

The landmark model bundled in the mediapipe wheel is a TFLite flatbuffer with float16 weights and these ops:
DEQUANTIZE (of weights: folded here into float32 constants), CONV_2D, DEPTHWISE_CONV_2D, ADD, PAD, MAX_POOL_2D,
RESIZE_BILINEAR, RESHAPE, LOGISTIC. :func:`tflite_to_onnx` reads it (the flatbuffer schema bindings of
``ai-edge-litert``) and writes the same computation as ONNX, keeping only the ops the requested outputs depend on
(BlazePose's segmentation mask and world landmarks cost compute the skeleton does not need), with a free batch
dimension so that all crops of a frame go through ONNX Runtime in one call.

Layouts: TFLite activations are NHWC; the ONNX graph works in NCHW, takes the model's NHWC input (N, H, W, C) and
transposes it once; 4-D outputs come out NCHW (N, C, H, W), 2-D ones as in TFLite (N, K). Any op, activation or
padding outside this set raises :class:`DettaError` naming it, so a changed model cannot be converted wrongly.
"""

from __future__ import annotations

import numpy as np

from detta_studio.errors import DettaError

ONNX_OPSET = 13
NHWC_TO_NCHW = (0, 3, 1, 2)
NCHW_TO_NHWC = (0, 2, 3, 1)


def _numpy_dtype(schema, tensor_type: int) -> np.dtype:
    dtypes = {schema.TensorType.FLOAT32: np.float32, schema.TensorType.FLOAT16: np.float16,
              schema.TensorType.INT32: np.int32, schema.TensorType.INT64: np.int64}
    if tensor_type not in dtypes:
        raise DettaError(f"tflite tensor type {tensor_type} is not supported by the converter")
    return np.dtype(dtypes[tensor_type])


def _same_padding(size: int, kernel: int, stride: int, dilation: int) -> tuple[int, int]:
    """TensorFlow's SAME padding along one axis: (before, after) so that the output is ceil(size / stride)."""
    output = -(-size // stride)
    total = max((output - 1) * stride + (kernel - 1) * dilation + 1 - size, 0)
    return total // 2, total - total // 2


class _Converter:
    def __init__(self, path: str) -> None:
        from ai_edge_litert import schema_py_generated as schema

        self.schema = schema
        with open(path, "rb") as f:
            buffer = f.read()
        self.model = schema.ModelT.InitFromObj(schema.Model.GetRootAsModel(buffer, 0))
        if len(self.model.subgraphs) != 1:
            raise DettaError(f"{path}: {len(self.model.subgraphs)} subgraphs, the converter takes one")
        self.path = path
        self.graph = self.model.subgraphs[0]
        self.op_names = {value: name for name, value in vars(schema.BuiltinOperator).items() if not name.startswith("_")}
        self.constants: dict[int, np.ndarray] = {}  # tensor index → value (TFLite layout), incl. folded DEQUANTIZE
        for index, tensor in enumerate(self.graph.tensors):
            data = self.model.buffers[tensor.buffer].data if tensor.buffer < len(self.model.buffers) else None
            if data is not None and len(data):
                value = np.frombuffer(bytes(np.asarray(data, np.uint8)), _numpy_dtype(schema, tensor.type))
                self.constants[index] = value.reshape([int(d) for d in tensor.shape])
        self.producer = {int(out): op for op in self.graph.operators for out in op.outputs}
        self.nodes: list = []
        self.initializers: list = []
        self.done: set[int] = set()

    def op_name(self, op) -> str:
        code = self.model.operatorCodes[op.opcodeIndex]
        return self.op_names.get(max(code.builtinCode, code.deprecatedBuiltinCode), str(code.builtinCode))

    def shape(self, tensor: int) -> list[int]:
        return [int(d) for d in self.graph.tensors[tensor].shape]

    def name(self, tensor: int) -> str:
        return f"t{tensor}"

    def constant(self, tensor: int) -> np.ndarray:
        """The value of a weight tensor, following DEQUANTIZE (float16 → float32)."""
        if tensor in self.constants:
            return self.constants[tensor]
        op = self.producer.get(tensor)
        if op is not None and self.op_name(op) == "DEQUANTIZE" and int(op.inputs[0]) in self.constants:
            value = self.constants[int(op.inputs[0])].astype(np.float32)
            self.constants[tensor] = value
            return value
        raise DettaError(f"{self.path}: tensor {self.graph.tensors[tensor].name!r} is expected to be constant")

    def add_initializer(self, name: str, value: np.ndarray) -> str:
        from onnx import numpy_helper

        self.initializers.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    def node(self, op_type: str, inputs: list[str], outputs: list[str], **attributes) -> None:
        from onnx import helper

        self.nodes.append(helper.make_node(op_type, inputs, outputs, name=f"{op_type}_{len(self.nodes)}", **attributes))

    def activation(self, fused: int, raw: str, out: str) -> None:
        kinds = self.schema.ActivationFunctionType
        if fused == kinds.NONE:
            self.node("Identity", [raw], [out])
        elif fused == kinds.RELU:
            self.node("Relu", [raw], [out])
        elif fused == kinds.RELU6:
            low = self.add_initializer(f"{out}_min", np.array(0.0, np.float32))
            high = self.add_initializer(f"{out}_max", np.array(6.0, np.float32))
            self.node("Clip", [raw, low, high], [out])
        else:
            raise DettaError(f"{self.path}: fused activation {fused} is not supported by the converter")

    def emit(self, tensor: int) -> None:
        """Adds the nodes computing ``tensor`` (and, first, everything it depends on)."""
        if tensor in self.done or tensor == int(self.graph.inputs[0]):
            return
        op = self.producer[tensor]
        kind = self.op_name(op)
        inputs = [int(i) for i in op.inputs]
        activations = [i for i in inputs if i >= 0 and i not in self.constants and
                       not (i in self.producer and self.op_name(self.producer[i]) == "DEQUANTIZE")]
        for i in activations:
            self.emit(i)
        handler = getattr(self, f"_{kind.lower()}", None)
        if handler is None:
            raise DettaError(f"{self.path}: op {kind} is not supported by the converter")
        handler(op, inputs, int(op.outputs[0]))
        self.done.add(tensor)

    def _conv_2d(self, op, inputs, out, depthwise: bool = False) -> None:
        options = op.builtinOptions
        weights = self.constant(inputs[1])  # conv: (O, kh, kw, I); depthwise: (1, kh, kw, C·m)
        in_shape, kernel = self.shape(inputs[0]), weights.shape[1:3]
        if depthwise:
            weights_onnx = weights.transpose(3, 0, 1, 2)  # (C·m, 1, kh, kw)
            group = in_shape[3]
        else:
            weights_onnx = weights.transpose(0, 3, 1, 2)  # (O, I, kh, kw)
            group = 1
        strides = [options.strideH, options.strideW]
        dilations = [options.dilationHFactor, options.dilationWFactor]
        if options.padding == self.schema.Padding.SAME:
            (top, bottom), (left, right) = (_same_padding(in_shape[1 + axis], kernel[axis], strides[axis], dilations[axis])
                                            for axis in (0, 1))
            pads = [top, left, bottom, right]
        elif options.padding == self.schema.Padding.VALID:
            pads = [0, 0, 0, 0]
        else:
            raise DettaError(f"{self.path}: padding {options.padding} is not supported by the converter")
        names = [self.name(inputs[0]), self.add_initializer(f"w{out}", weights_onnx.astype(np.float32))]
        if len(inputs) > 2 and inputs[2] >= 0:
            names.append(self.add_initializer(f"b{out}", self.constant(inputs[2]).astype(np.float32)))
        raw = f"{self.name(out)}_raw"
        self.node("Conv", names, [raw], kernel_shape=list(kernel), strides=strides, dilations=dilations, pads=pads, group=group)
        self.activation(options.fusedActivationFunction, raw, self.name(out))

    def _depthwise_conv_2d(self, op, inputs, out) -> None:
        if op.builtinOptions.depthMultiplier != 1:
            raise DettaError(f"{self.path}: depthwise convolution with depth multiplier != 1 is not supported")
        self._conv_2d(op, inputs, out, depthwise=True)

    def _add(self, op, inputs, out) -> None:
        if any(i in self.constants for i in inputs):
            raise DettaError(f"{self.path}: ADD of a constant is not supported by the converter")
        raw = f"{self.name(out)}_raw"
        self.node("Add", [self.name(i) for i in inputs], [raw])
        fused = op.builtinOptions.fusedActivationFunction if op.builtinOptions is not None else 0
        self.activation(fused, raw, self.name(out))

    def _pad(self, op, inputs, out) -> None:
        paddings = self.constant(inputs[1]).astype(np.int64)  # (4, 2) NHWC (before, after)
        nchw = paddings[list(NHWC_TO_NCHW)]
        pads = self.add_initializer(f"p{out}", np.concatenate([nchw[:, 0], nchw[:, 1]]))
        self.node("Pad", [self.name(inputs[0]), pads], [self.name(out)], mode="constant")

    def _max_pool_2d(self, op, inputs, out) -> None:
        options = op.builtinOptions
        if options.padding != self.schema.Padding.VALID or options.fusedActivationFunction != 0:
            raise DettaError(f"{self.path}: MAX_POOL_2D with SAME padding or an activation is not supported")
        self.node("MaxPool", [self.name(inputs[0])], [self.name(out)], kernel_shape=[options.filterHeight, options.filterWidth],
                  strides=[options.strideH, options.strideW])

    def _resize_bilinear(self, op, inputs, out) -> None:
        options = op.builtinOptions
        if options.alignCorners or not options.halfPixelCenters:
            raise DettaError(f"{self.path}: RESIZE_BILINEAR without half-pixel centres is not supported")
        in_shape, out_shape = self.shape(inputs[0]), self.shape(out)
        scales = np.array([1.0, 1.0, out_shape[1] / in_shape[1], out_shape[2] / in_shape[2]], np.float32)
        self.node("Resize", [self.name(inputs[0]), "", self.add_initializer(f"s{out}", scales)], [self.name(out)],
                  mode="linear", coordinate_transformation_mode="half_pixel")

    def _reshape(self, op, inputs, out) -> None:
        source = self.name(inputs[0])
        if len(self.shape(inputs[0])) == 4:  # back to TFLite's element order first
            self.node("Transpose", [source], [f"{source}_nhwc"], perm=list(NCHW_TO_NHWC))
            source = f"{source}_nhwc"
        target = np.array([-1] + self.shape(out)[1:], np.int64)
        if len(target) == 4:
            raise DettaError(f"{self.path}: RESHAPE to 4-D is not supported by the converter")
        self.node("Reshape", [source, self.add_initializer(f"r{out}", target)], [self.name(out)])

    def _logistic(self, op, inputs, out) -> None:
        self.node("Sigmoid", [self.name(inputs[0])], [self.name(out)])

    def convert(self, outputs: dict[str, str]) -> bytes:
        from onnx import TensorProto, helper

        by_name = {self.graph.tensors[int(i)].name.decode(): int(i) for i in self.graph.outputs}
        missing = sorted(set(outputs) - set(by_name))
        if missing:
            raise DettaError(f"{self.path}: no output named {', '.join(missing)} (has {', '.join(sorted(by_name))})")
        source = int(self.graph.inputs[0])
        input_shape = self.shape(source)
        self.node("Transpose", ["input"], [self.name(source)], perm=list(NHWC_TO_NCHW))
        graph_outputs = []
        for tflite_name, onnx_name in outputs.items():
            tensor = by_name[tflite_name]
            self.emit(tensor)
            self.node("Identity", [self.name(tensor)], [onnx_name])
            shape = self.shape(tensor)
            shape = ["batch"] + ([shape[3], shape[1], shape[2]] if len(shape) == 4 else shape[1:])
            graph_outputs.append(helper.make_tensor_value_info(onnx_name, TensorProto.FLOAT, shape))
        graph = helper.make_graph(self.nodes, "tflite", [helper.make_tensor_value_info(
            "input", TensorProto.FLOAT, ["batch"] + input_shape[1:])], graph_outputs, self.initializers)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)], producer_name="detta_studio")
        return model.SerializeToString()


def tflite_to_onnx(path: str, outputs: dict[str, str]) -> bytes:
    """The TFLite model at ``path`` as a serialised ONNX model computing only ``outputs`` (TFLite output tensor name →
    ONNX output name). Input ``input``: (batch, H, W, C) float32 as the TFLite model's; 4-D outputs NCHW."""
    return _Converter(path).convert(outputs)
