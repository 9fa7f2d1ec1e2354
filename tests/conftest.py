"""Test-suite settings: one torch thread (the suite runs on 2-core machines; threads only contend)."""

import torch as th

th.set_num_threads(1)
