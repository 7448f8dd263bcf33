"""Suite-wide settings."""

import torch

# One torch thread: the suite's numbers must not depend on what else the machine runs, and
# torch's thread pool on an oversubscribed 2-core machine was measured up to 20x slower.
torch.set_num_threads(1)
