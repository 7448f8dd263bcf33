"""Suite-wide settings."""

import os

import torch

# One torch thread by default: the suite's numbers must not depend on what else the machine
# runs, and torch's thread pool on an oversubscribed 2-core machine was measured up to 20x
# slower. The portable run of scripts/check.sh sets 2, to take another numeric path.
torch.set_num_threads(int(os.environ.get("FRUITMAP_TEST_TORCH_THREADS", "1")))
