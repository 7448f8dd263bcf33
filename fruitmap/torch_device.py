"""Check a `--device` name before any work is done on it.

A CPU-only torch build raises a bare AssertionError deep inside the first CUDA call; checked
here, `--device cuda` on a machine without CUDA is an InvalidArgumentError that says what to do.
"""

from __future__ import annotations

from fruitmap.errors import InvalidArgumentError


def checked_device(name: str) -> str:
    """`name` if torch can place tensors there; InvalidArgumentError DEVICE_UNAVAILABLE if not."""
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as error:
        raise InvalidArgumentError(
            f"device {name!r} is not a torch device name ({error}); use cpu or cuda[:N]",
            reason="DEVICE_UNAVAILABLE",
        ) from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise InvalidArgumentError(
                f"device {name!r}: this torch build ({torch.__version__}) sees no CUDA GPU; "
                "use --device cpu, or install a CUDA build of torch on a machine with a GPU",
                reason="DEVICE_UNAVAILABLE",
            )
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise InvalidArgumentError(
                f"device {name!r}: only {torch.cuda.device_count()} CUDA device(s) visible",
                reason="DEVICE_UNAVAILABLE",
            )
    elif device.type != "cpu":
        raise InvalidArgumentError(
            f"device {name!r}: fruitmap runs on cpu or cuda", reason="DEVICE_UNAVAILABLE"
        )
    return name
