"""`--device` names are checked up front: a clear DEVICE_UNAVAILABLE instead of a deep traceback."""

from __future__ import annotations

import pytest
import torch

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


# Torch calls that create a tensor on the default device (the CPU) unless told otherwise, and
# the calls that need a CPU tensor.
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
_TO_NUMPY = {torch.Tensor.numpy, torch.Tensor.tolist, torch.Tensor.item}


def _completion_call_sites() -> dict[str, set[str]]:
    """Source lines (in this repository) of every tensor factory call without `device=` and
    every tensor -> Python conversion during one completion per shipped species."""
    import traceback
    from pathlib import Path

    from torch.overrides import TorchFunctionMode

    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.request_codec import input_from_request, request_from_input
    from fruitmap.evaluation.partial_fruit_cases import partial_fruit_cases

    root = str(Path(__file__).resolve().parents[1])
    sites: dict[str, set[str]] = {"factory": set(), "to_python": set()}

    def caller() -> str:
        ours = [f for f in traceback.extract_stack()[:-2] if f.filename.startswith(root)]
        ours = [f for f in ours if "/tests/" not in f.filename]
        return ours[-1].line if ours else ""

    class Recorder(TorchFunctionMode):
        def __torch_function__(self, func, types, args=(), kwargs=None):
            kwargs = kwargs or {}
            if func in _FACTORIES and "device" not in kwargs:
                sites["factory"].add(caller())
            elif func in _TO_NUMPY:
                sites["to_python"].add(caller())
            return func(*args, **kwargs)

    for species in ("sweet_pepper", "strawberry"):
        prior = load_prior(species)
        case = partial_fruit_cases(species, 1)[0]
        with Recorder():
            complete(input_from_request(request_from_input(case.inp)), prior)
    return sites


def test_a_completion_keeps_its_tensors_on_the_decoders_device() -> None:
    """The CPU-side proxy for a GPU run: every tensor a completion creates names the decoder's
    device or is moved there on the same line, and every tensor read into numpy or Python is
    copied to the CPU first. A `torch.zeros(n)` added without `device=` fails this test here,
    where it would fail only on a GPU otherwise."""
    sites = _completion_call_sites()
    assert sites["factory"], "the recorder saw no tensor factory call: the check is broken"
    for line in sites["factory"]:
        assert ".to(device=" in line, f"tensor created on the default device: {line}"
    for line in sites["to_python"]:
        assert ".cpu()" in line, f"tensor read without .cpu(): {line}"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_a_cuda_completion_matches_the_cpu_one() -> None:
    import numpy as np

    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.request_codec import input_from_request, request_from_input
    from fruitmap.evaluation.partial_fruit_cases import partial_fruit_cases

    case = partial_fruit_cases("sweet_pepper", 1)[0]
    inp = input_from_request(request_from_input(case.inp))
    on_cpu = complete(inp, load_prior("sweet_pepper"))
    on_gpu = complete(inp, load_prior("sweet_pepper", device="cuda"), device="cuda")
    # float32 sums in another order: the same fit to well under a millimetre and a degree.
    np.testing.assert_allclose(
        on_gpu.T_world_object[:3, 3], on_cpu.T_world_object[:3, 3], atol=5e-4
    )
    assert abs(on_gpu.scale - on_cpu.scale) < 0.01
    assert on_gpu.status == on_cpu.status
