import os

import torch

# Small networks train faster on one thread than on two on this class of machine; the suite's
# results do not depend on it (each test fixes its own seeds).
torch.set_num_threads(1)
# The suite runs one worker per core (pytest-xdist): a CNN that took every core would fight the
# other worker for it (1.8x slower), so the learners' automatic thread count is capped at one.
os.environ.setdefault("APPRENTICE_THREADS", "1")
