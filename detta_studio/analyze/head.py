"""The BiternionNet head-orientation module: crops of all tracks → one batched forward pass → head yaw + κ.

Weights files (``.pt``, written by ``detta train head``) hold the architecture name, the net's state dict and what
the net was trained on (recordings, persons, split, accuracy). The shipped ones are in ``analyze/weights/`` with a
model card (``analyze/weights/MODEL_CARD.md``). Three backends run the same weights:

* ``torch``: eager PyTorch on the CPU;
* ``onnx``: ONNX Runtime in float32, from the ``.onnx`` file beside the weights (``detta train head`` writes it) or,
  when there is none, from an export made in memory when the module is built (a single-file graph, no external
  data);
* ``openvino``: the ``onnx`` backend's graph on OpenVINO, at ``precision`` ``bf16`` (convolutions in bfloat16; where
  the CPU computes it natively, e.g. AVX512_BF16 or AMX) or ``f32``.

The default is ``openvino`` in ``bf16`` where the CPU computes bfloat16 natively (here 1.4× ``onnx``'s crops/s for one
crop, about 2× for batches; yaw 0.2–0.5° from it on average, PCO within noise; BENCHMARKS.md, "The head module on
OpenVINO in bfloat16"), else ``onnx`` (faster than OpenVINO's float32). A crop's outputs do not depend on the other crops of its call nor on the
thread count (``tests/analyze/test_head.py``), except ``openvino`` ``f32`` with the ``gcpr15`` net, whose last bits
vary with the number of crops in a call.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from detta_studio.analyze import AnalysisCost, Timer
from detta_studio.analyze.biternion import ARCHITECTURES, biternion_to_angle
from detta_studio.analyze.checkpoint import load_checkpoint
from detta_studio.analyze.crops import CropBatch, extract_crops, head_and_shoulders, head_square
from detta_studio.analyze.openvino_cpu import OpenVINOPass, cpu_has_bf16, resolved_precision
from detta_studio.errors import DettaError
from detta_studio.types import Frame, HeadOrientation, Tracks

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SHIPPED_WEIGHTS = {"gcpr15": WEIGHTS_DIR / "biternion-gcpr15.pt", "fcn": WEIGHTS_DIR / "biternion-fcn.pt"}
"""The weights shipped in the package, by architecture (how they were made: MODEL_CARD.md beside them)."""
WEIGHTS_FORMAT = "detta-biternion-1"
CROP_REGIONS = {"gcpr15": head_square, "fcn": head_and_shoulders}
"""Architecture → the crop region it takes from full-body person boxes (see :mod:`analyze.crops`)."""
BACKENDS = ("torch", "onnx", "openvino")


@dataclass(frozen=True)
class BiternionConfig:
    """Options of the ``biternion`` head module.

    ``weights``: a ``.pt`` file from ``detta train head``; None = the shipped weights of ``architecture``
    (``gcpr15`` or ``fcn``). ``backend``: ``torch``, ``onnx`` or ``openvino`` (see the module docstring); None =
    ``openvino`` where the CPU computes bfloat16 natively (or when ``precision`` is given), else ``onnx``.
    ``precision`` (``openvino`` only): ``bf16`` | ``f32`` | None = ``bf16`` where the CPU computes it natively, else
    ``f32``. ``threads``: intra-op threads for ONNX Runtime and OpenVINO (calls of one crop run on one thread
    whatever it is), and for torch when set (torch's setting is process-wide); None = the library default.
    ``min_crop_px``: crops whose part inside the image is smaller on a side are skipped.
    """

    weights: str | None = None
    architecture: str = "fcn"
    backend: str | None = None
    precision: str | None = None
    threads: int | None = None
    min_crop_px: float = 6.0


def resolved_backend(backend: str | None, precision: str | None) -> tuple[str, str | None]:
    """(backend, precision) the module runs on this machine for its options (see :class:`BiternionConfig`; the
    precision is None for ``torch`` and ``onnx``, which compute float32); raises DettaError for an unknown backend,
    a ``precision`` given to another backend than ``openvino``, or one the CPU cannot compute."""
    if backend not in (None, *BACKENDS):
        raise DettaError(f"biternion: unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
    if precision is not None and backend not in (None, "openvino"):
        raise DettaError(f"biternion: precision is an option of the openvino backend (backend {backend} computes float32)")
    backend = backend or ("openvino" if precision is not None or cpu_has_bf16() else "onnx")
    return (backend, resolved_precision("biternion", precision)) if backend == "openvino" else (backend, None)


def crops_to_input(crops: np.ndarray) -> np.ndarray:
    """(N, H, W, 3) uint8 RGB → (N, 3, H, W) float32 in [0, 1], the nets' input."""
    return np.ascontiguousarray(np.asarray(crops).transpose(0, 3, 1, 2), dtype=np.float32) / np.float32(255.0)


def load_weights(path: str | Path) -> dict:
    """Reads a weights file; raises DettaError naming it when it is missing or not BiternionNet weights."""
    checkpoint = load_checkpoint(path, WEIGHTS_FORMAT, "detta train head (BiternionNet)")
    if checkpoint.get("architecture") not in ARCHITECTURES:
        raise DettaError(f"{path}: unknown architecture {checkpoint.get('architecture')!r}")
    return checkpoint


def build_net(checkpoint: dict) -> torch.nn.Module:
    """The net of a weights file, in eval mode."""
    net = ARCHITECTURES[checkpoint["architecture"]]()
    net.load_state_dict(checkpoint["state_dict"])
    return net.eval()


def export_onnx(net: torch.nn.Module, out: str | Path | io.BytesIO) -> None:
    """Exports a BiternionNet to a single ONNX graph (input ``crops`` (N, 3, H, W) float32 in [0, 1], output
    ``output`` (N, 3) = cos, sin, κ; N dynamic)."""
    height, width = net.input_hw
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(net.eval(), (torch.zeros(1, 3, height, width),), out, dynamo=False, input_names=["crops"],
                          output_names=["output"], dynamic_axes={"crops": {0: "n"}, "output": {0: "n"}},
                          external_data=False)


class BiternionHead:
    """Head yaw (project convention) and von Mises κ for the given tracks; see :mod:`detta_studio.analyze`."""

    attribute = "head"

    def __init__(self, config: BiternionConfig = BiternionConfig()) -> None:
        self.backend, self.precision = resolved_backend(config.backend, config.precision)
        if config.weights is None and config.architecture not in SHIPPED_WEIGHTS:
            raise DettaError(f"biternion: no shipped weights for architecture {config.architecture!r} "
                             f"(known: {', '.join(SHIPPED_WEIGHTS)})")
        self.config = config
        self.weights_path = Path(config.weights) if config.weights else SHIPPED_WEIGHTS[config.architecture]
        checkpoint = load_weights(self.weights_path)
        self.architecture = checkpoint["architecture"]
        self.training = checkpoint.get("training", {})
        self.input_hw = ARCHITECTURES[self.architecture].input_hw
        self.region = CROP_REGIONS[self.architecture]
        self.name = f"head.{self.backend}"
        self.cost = AnalysisCost()
        self.last_skipped: dict[int, str] = {}
        net = build_net(checkpoint)
        self._net = self._session = self._openvino = None
        if self.backend == "torch":
            if config.threads:
                torch.set_num_threads(config.threads)
            self._net = net
            return
        onnx_file = self.weights_path.with_suffix(".onnx")
        if onnx_file.is_file():
            graph = onnx_file.read_bytes()
        else:
            buffer = io.BytesIO()
            export_onnx(net, buffer)
            graph = buffer.getvalue()
        # One crop is too little work to share: waking the other threads costs more than they save (free-flight at
        # stride 5 analyses about one crop per call; BENCHMARKS.md, "Fixed costs per call"), so one-crop calls run
        # on a single-threaded session of the same graph (the same outputs: thread counts do not change them).
        if self.backend == "openvino":
            self._openvino = OpenVINOPass(graph, self.precision, config.threads)
            self._one_crop_openvino = self._openvino if config.threads == 1 else OpenVINOPass(graph, self.precision, 1)
            return
        import onnxruntime

        def session(threads: int | None):
            options = onnxruntime.SessionOptions()
            # No busy-waiting between runs: on a few shared cores it would starve torch and the rest of the pipeline.
            options.add_session_config_entry("session.intra_op.allow_spinning", "0")
            if threads:
                options.intra_op_num_threads = threads
            return onnxruntime.InferenceSession(graph, options, providers=["CPUExecutionProvider"])

        self._session = session(config.threads)
        self._one_crop_session = self._session if config.threads == 1 else session(1)

    def predict_crops(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, H, W, 3) uint8 crops of ``input_hw`` → (yaw (N,) rad, κ (N,)), one forward pass."""
        if len(crops) == 0:
            return np.zeros(0), np.zeros(0)
        if self._openvino is not None:
            runtime = self._one_crop_openvino if len(crops) == 1 else self._openvino
            output = runtime.run(np.asarray(crops).transpose(0, 3, 1, 2))[0]
        elif self._session is not None:
            session = self._one_crop_session if len(crops) == 1 else self._session
            output = session.run(None, {"crops": crops_to_input(crops)})[0]
        else:
            with torch.inference_mode():
                output = self._net(torch.from_numpy(crops_to_input(crops))).numpy()
        return biternion_to_angle(output[:, :2]), output[:, 2].astype(np.float64)

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops this module cuts for ``tracks`` (one batched call)."""
        return extract_crops(frame.rgb, self.region(tracks.boxes), self.input_hw, self.config.min_crop_px)

    def analyze(self, frame: Frame, tracks: Tracks) -> HeadOrientation:
        """Head yaw of the given tracks; rows = tracks with a usable crop (reasons for the rest in last_skipped)."""
        with Timer() as timer:
            batch = self.crops(frame, tracks)
            yaw, kappa = self.predict_crops(batch.crops)
            self.last_skipped = {int(tracks.ids[row]): reason for row, reason in batch.skipped.items()}
            result = HeadOrientation(tracks.ids[batch.rows], yaw, kappa) if len(batch) else HeadOrientation.empty()
        self.cost.add(timer.seconds, len(batch))
        return result
