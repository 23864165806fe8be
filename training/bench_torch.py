"""PyTorch on the same machine and the same shapes as `cargo bench -p
jpp-core --bench grasp`, for the comparison in docs/benchmarks.md.
Timings do not depend on the weights, so the networks are built fresh
from train_grasp.py's definitions.

    python training/bench_torch.py
"""

import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(__file__))
from train_grasp import DIM, FEAT, Encoder, Head, Prior, unpack  # noqa: E402


def median_ms(f, n=200, warm=20):
    for _ in range(warm):
        f()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def main():
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(0)
    enc, head, prior = Encoder().eval(), Head().eval(), Prior().eval()
    vox = (torch.rand(1, 1, 32, 32, 32) < 0.02).float()
    f1 = enc(vox).detach()
    f = f1.expand(64, FEAT).contiguous()
    g = torch.randn(64, DIM)
    ext = torch.tensor([[0.07, 0.07, 0.1]])

    def autograd_grad():
        x = g.clone().requires_grad_(True)
        head.logit(f, x).sum().backward()
        return x.grad

    def prior_samples():
        logits, mu, L = unpack(prior(f1, ext))
        mix = torch.distributions.MixtureSameFamily(
            torch.distributions.Categorical(logits=logits[0]),
            torch.distributions.MultivariateNormal(mu[0], scale_tril=L[0]))
        return mix.sample((100,))

    with torch.no_grad():
        out = {
            "threads": torch.get_num_threads(),
            "encoder_ms": median_ms(lambda: enc(vox)),
            "head_with_gradient_graph_64_ms": median_ms(lambda: head(f, g)),
        }
    out["head_autograd_64_ms"] = median_ms(autograd_grad)
    with torch.no_grad():
        out["prior_100_samples_ms"] = median_ms(prior_samples)
    out["torch"] = torch.__version__
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
