"""`--device` names are checked up front: a clear DEVICE_UNAVAILABLE instead of a deep traceback."""

from __future__ import annotations

import weakref

import pytest
import torch
from torch.overrides import TorchFunctionMode

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.prior import load_prior
from fruitmap.torch_device import checked_device

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def test_cpu_is_accepted() -> None:
    assert checked_device("cpu") == "cpu"


@pytest.mark.parametrize("name", ["tpu", "not a device", "mps"])
def test_unknown_or_unsupported_devices_are_rejected(name: str) -> None:
    with pytest.raises(InvalidArgumentError) as caught:
        checked_device(name)
    assert caught.value.reason == "DEVICE_UNAVAILABLE"


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_cuda_without_a_gpu_says_what_to_do() -> None:
    with pytest.raises(InvalidArgumentError) as caught:
        load_prior("strawberry", device="cuda")
    assert caught.value.reason == "DEVICE_UNAVAILABLE"
    assert "--device cpu" in str(caught.value)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_a_cuda_prior_decodes_like_the_cpu_one() -> None:
    import numpy as np

    cpu = load_prior("strawberry")
    gpu = load_prior("strawberry", device="cuda")
    points = torch.zeros(8, 3)
    latent = torch.as_tensor(np.asarray(cpu.latent_mean), dtype=torch.float32)
    expected = cpu.decoder.sdf(points, latent)
    actual = gpu.decoder.sdf(points.cuda(), latent.cuda()).cpu()
    torch.testing.assert_close(actual, expected, atol=1e-5, rtol=1e-4)


# Torch calls that create a tensor on the default device (the CPU) unless told where.
_FACTORIES = {
    torch.as_tensor,
    torch.tensor,
    torch.zeros,
    torch.ones,
    torch.empty,
    torch.full,
    torch.arange,
    torch.linspace,
    torch.eye,
    torch.from_numpy,
    torch.rand,
    torch.randn,
}
_TO_HOST = {torch.Tensor.cpu}
_MOVES = {torch.Tensor.to, torch.Tensor.cuda}
_TO_PYTHON = {torch.Tensor.numpy, torch.Tensor.tolist, torch.Tensor.item}
# Copies between devices are allowed on a GPU too.
_COPIES = {torch.Tensor.copy_, torch.Tensor.__setitem__}


class DeviceRecorder(TorchFunctionMode):
    """Plays a second device on a CPU-only machine. A tensor made by a factory without
    `device=`, or copied to the host by `.cpu()`, is a HOST tensor; every other tensor (the
    decoder's weights, and what is computed from them or moved with `.to(device=...)`) is on
    the DECODER's device. What would fail on a GPU is recorded: an operation mixing the two
    (except with a 0-d host scalar) and a decoder tensor read into numpy or Python."""

    def __init__(self) -> None:
        super().__init__()
        self._host: dict[int, weakref.ref] = {}  # id -> the tensor (ids are reused)
        self.factories = 0
        self.mixed: list[str] = []
        self.unmoved_reads: list[str] = []

    def on_host(self, tensor: torch.Tensor) -> bool:
        ref = self._host.get(id(tensor))
        return ref is not None and ref() is tensor

    def mark_host(self, tensor: torch.Tensor) -> None:
        self._host[id(tensor)] = weakref.ref(tensor)

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        result = func(*args, **kwargs)
        tensors = [t for t in _tensors(args, kwargs) if isinstance(t, torch.Tensor)]
        if func in _FACTORIES:
            self.factories += 1
            if "device" not in kwargs and isinstance(result, torch.Tensor):
                self.mark_host(result)
        elif func in _TO_HOST:
            self.mark_host(result)
        elif func in _MOVES:
            moved = (
                "device" in kwargs
                or func is torch.Tensor.cuda
                or any(isinstance(a, (str, torch.device)) for a in args[1:])
            )
            if moved:  # on the decoder's device now (on a CPU `.to` may return the same tensor)
                self._host.pop(id(result), None)
            elif tensors and self.on_host(tensors[0]):
                self.mark_host(result)  # a dtype change keeps the tensor where it was
        elif func in _TO_PYTHON:
            if tensors and not self.on_host(tensors[0]):
                self.unmoved_reads.append(_caller())
        elif func not in _COPIES:
            host = [self.on_host(t) for t in tensors if t.dim() > 0 or not self.on_host(t)]
            if any(host) and not all(host):
                self.mixed.append(f"{getattr(func, '__name__', func)} at {_caller()}")
            if tensors and all(self.on_host(t) for t in tensors):
                for output in _tensors((result,), {}):
                    if isinstance(output, torch.Tensor):
                        self.mark_host(output)
        return result


def _tensors(args, kwargs):
    for value in (*args, *kwargs.values()):
        if isinstance(value, (list, tuple)):
            yield from _tensors(value, {})
        else:
            yield value


def _caller() -> str:
    """file:line of the repository code that made the call."""
    import traceback
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    ours = [f for f in traceback.extract_stack()[:-2] if f.filename.startswith(root)]
    ours = [f for f in ours if "/tests/" not in f.filename and "/.venv/" not in f.filename]
    return f"{ours[-1].filename}:{ours[-1].lineno}" if ours else "?"


def _record_completions() -> DeviceRecorder:
    """One completion per shipped species, recorded."""
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import wire_cases

    recorder = DeviceRecorder()
    for species in ("sweet_pepper", "strawberry"):
        prior = load_prior(species)
        inp = wire_cases(species, 1)[0].inp
        with recorder:
            complete(inp, prior)
    return recorder


def test_a_completion_keeps_its_tensors_on_the_decoders_device() -> None:
    """The CPU-side proxy for a GPU run: every tensor a completion creates is put on the
    decoder's device before it meets the decoder's tensors, and every tensor read into numpy
    or Python is copied to the host first. A `torch.zeros(n)` added without `device=` fails this
    test here, where it would fail only on a GPU otherwise."""
    recorder = _record_completions()
    assert recorder.factories, "the recorder saw no tensor factory call: the check is broken"
    assert not recorder.mixed, f"host and decoder tensors mixed: {sorted(set(recorder.mixed))}"
    assert not recorder.unmoved_reads, f"read without .cpu(): {sorted(set(recorder.unmoved_reads))}"


def test_the_recorder_catches_a_tensor_left_on_the_host() -> None:
    weight = torch.ones(3)  # made outside the recorder: the decoder's
    with DeviceRecorder() as recorder:
        moved = torch.zeros(3).to(device=weight.device)
        _ = moved + weight
        assert not recorder.mixed
        _ = torch.zeros(3) + weight
        (weight * 2).numpy()
    assert len(recorder.mixed) == 1 and len(recorder.unmoved_reads) == 1


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_a_cuda_completion_matches_the_cpu_one() -> None:
    import numpy as np

    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import wire_cases

    inp = wire_cases("sweet_pepper", 1)[0].inp
    on_cpu = complete(inp, load_prior("sweet_pepper"))
    on_gpu = complete(inp, load_prior("sweet_pepper", device="cuda"), device="cuda")
    # float32 sums in another order: the same fit to well under a millimetre and a degree.
    np.testing.assert_allclose(
        on_gpu.T_world_object[:3, 3], on_cpu.T_world_object[:3, 3], atol=5e-4
    )
    assert abs(on_gpu.scale - on_cpu.scale) < 0.01
    assert on_gpu.status == on_cpu.status
