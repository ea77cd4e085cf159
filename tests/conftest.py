import torch

# Small networks train faster on one thread than on two on this class of machine; the suite's
# results do not depend on it (each test fixes its own seeds).
torch.set_num_threads(1)
