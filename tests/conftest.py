"""Test-session settings.

One torch thread: the tests run tiny models, and on a small machine shared with other
work two intra-op threads made them up to a hundred times slower (each small op waits for
a second core).
"""

import torch

torch.set_num_threads(1)
