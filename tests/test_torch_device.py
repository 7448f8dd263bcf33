"""`--device` names are checked up front: a clear DEVICE_UNAVAILABLE instead of a deep traceback."""

from __future__ import annotations

import pytest
import torch

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.prior import load_prior
from fruitmap.torch_device import checked_device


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
