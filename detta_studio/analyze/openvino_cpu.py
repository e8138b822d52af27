"""OpenVINO on the CPU, as the analysis modules that run on it use it (``blazepose``, and ``biternion``'s ``openvino``
backend): whether the CPU computes bfloat16 natively, which precision a module's ``precision`` option resolves to,
an ONNX graph compiled for one inference request, and one pass that scales uint8 pixels straight into that
request's own input tensor."""

from __future__ import annotations

import functools
import io

import numpy as np

from detta_studio.errors import DettaError

PRECISIONS = ("bf16", "f32")


@functools.cache
def cpu_has_bf16() -> bool:
    """Whether OpenVINO computes bfloat16 natively on this CPU (its ``BF16`` optimisation capability, e.g.
    AVX512_BF16 or AMX)."""
    import openvino

    return "BF16" in openvino.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")


def resolved_precision(module: str, precision: str | None) -> str:
    """The precision ``module`` computes in on this machine for its ``precision`` option (None: ``bf16`` where the
    CPU has it, else ``f32``); raises DettaError naming ``module`` for an unknown one or ``bf16`` on a CPU without
    it (OpenVINO would silently compute float32 there)."""
    if precision not in (None, *PRECISIONS):
        raise DettaError(f"{module}: unknown precision {precision!r} (known: {', '.join(PRECISIONS)})")
    if precision == "f32":
        return precision
    if cpu_has_bf16():
        return "bf16"
    if precision == "bf16":
        raise DettaError(f"{module}: precision bf16: this CPU does not compute bfloat16 natively; use f32")
    return "f32"


class OpenVINOPass:
    """An ONNX graph (bytes) compiled by OpenVINO for the CPU at ``precision`` (``bf16`` | ``f32``) on ``threads``
    intra-op threads (None: OpenVINO's default, every core), with one inference request for its passes;
    ``threads`` then holds the count OpenVINO uses.

    One stream and no pinning: on a few shared cores pinned threads would fight the rest of the pipeline."""

    def __init__(self, graph: bytes, precision: str, threads: int | None) -> None:
        import openvino

        core = openvino.Core()
        properties = {"PERFORMANCE_HINT": "LATENCY", "ENABLE_CPU_PINNING": False, "INFERENCE_PRECISION_HINT": precision}
        if threads:
            properties["INFERENCE_NUM_THREADS"] = threads
        compiled = core.compile_model(core.read_model(io.BytesIO(graph)), "CPU", properties)
        self.threads = int(compiled.get_property("INFERENCE_NUM_THREADS"))
        self._request, self._outputs = compiled.create_infer_request(), compiled.outputs

    def run(self, pixels: np.ndarray) -> list[np.ndarray]:
        """One pass on uint8 ``pixels`` laid out as the graph's single input (any view, e.g. a transpose), fed as
        float32 in [0, 1]: they are divided by 255 into the request's own input tensor, and its own output buffers
        are returned (no copies; valid until the next pass) — cheaper per pass than handing OpenVINO arrays of ours
        (BENCHMARKS.md, "Fixed costs per call")."""
        tensor = self._request.get_input_tensor()
        if tuple(tensor.shape) != pixels.shape:
            tensor.shape = pixels.shape
        np.divide(pixels, np.float32(255), out=tensor.data)
        result = self._request.infer(share_outputs=True)
        return [result[output] for output in self._outputs]
