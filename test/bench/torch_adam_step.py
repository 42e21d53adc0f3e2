#!/usr/bin/env python3
"""One Adam step of the same MLP as propeml's (8 inputs -> 16 ReLU -> 1, L2
loss) in PyTorch on the CPU, one thread, at batch 32, 256 and 2048: the
reference for propeml_bench's BM_MlpAdamStep. Prints microseconds per step.

    python3 test/bench/torch_adam_step.py      (Debian's python3-torch)
"""
import time

import torch

torch.set_num_threads(1)
torch.manual_seed(1)


def bench(batch, min_time=1.0):
    net = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.ReLU(), torch.nn.Linear(16, 1))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    x = torch.randn(batch, 8)
    y = (x[:, 0] - 0.5 * x[:, 1] ** 2).unsqueeze(1)
    loss_fn = torch.nn.MSELoss()

    def step():
        opt.zero_grad()
        loss = loss_fn(net(x), y)
        loss.backward()
        opt.step()

    for _ in range(50):
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_time:
        for _ in range(100):
            step()
        n += 100
    return (time.perf_counter() - t0) / n * 1e6


if __name__ == "__main__":
    print("torch %s, 1 thread" % torch.__version__)
    for b in (32, 256, 2048):
        print("torch_adam_step/%d  %.2f us" % (b, bench(b)))
