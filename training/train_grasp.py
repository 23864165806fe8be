"""Train jpp's grasp networks on a jpp-sim data set and export them to ONNX.

    python training/train_grasp.py --train DATA_TRAIN --test DATA_TEST --out models

Networks (paper Sec. IV-B, after Lu et al. 2020):
- encoder: voxels [1, 1, 32, 32, 32] -> features [1, 128]
  (Conv3d 1->8->16->32->64, each 3x3x3 + ReLU + 2x max-pool, then FC);
- head: features [B, 128] + grasp configurations [B, 10] -> logit [B, 1]
  and d logit / d configuration [B, 10] (the backward pass of the MLP is
  written out as its own ops, so one tract call gives value and gradient);
- prior: features [B, 128] + object box size [B, 3] -> a K-component
  full-covariance Gaussian mixture over normalised configurations,
  packed as [B, K * (1 + 10 + 55)]: mixture logits, means, and the 55
  lower-triangular entries of each Cholesky factor (diagonal as log).

Configurations are the `jpp_core::grasp::GraspConfig` vectors (position
in metres, approach axis, pinch axis, preshape). The head scales positions
by 10 inside the graph; the prior works in a normalised space whose mean
and standard deviation are written to grasp_prior.json.
"""

import argparse
import json
import math
import os
import time
import zlib

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

FEAT = 128
DIM = 10
K = 3
TRIL = DIM * (DIM + 1) // 2


def load(d):
    summary_path = os.path.join(d, "summary.json")
    summary = json.load(open(summary_path)) if os.path.exists(summary_path) else None
    vox = np.load(os.path.join(d, "voxels.npy"))
    ext = np.load(os.path.join(d, "extents.npy")).astype(np.float32)
    g = np.load(os.path.join(d, "grasps.npy")).astype(np.float32)
    y = np.load(os.path.join(d, "labels.npy")).astype(np.float32)
    gv = np.load(os.path.join(d, "grasp_view.npy")).astype(np.int64)
    fam = np.load(os.path.join(d, "family.npy"))
    views = json.load(open(os.path.join(d, "views.json")))
    return dict(vox=vox, ext=ext, g=g, y=y, gv=gv, fam=fam, views=views, summary=summary, path=d)


def onnx_crc32(d, names):
    """The files' CRC-32s as jpp checks them at load (zlib's, 8 hex digits)."""
    return {n: format(zlib.crc32(open(os.path.join(d, n), "rb").read()), "08x") for n in names}


def check_splits(tr, te):
    """Refuses a training set with held-out objects in it, a test set with
    training objects, or an object in both (each view's split is in
    views.json): `jpp-sim dataset` makes the training split unless told
    `--split test`, and the held-out metrics would be in-sample.

    Returns the voxel grid both were made on (`summary.json`'s `grid`),
    or None for data sets made before the summary recorded it."""
    for data, want in ((tr, "train"), (te, "test")):
        wrong = sorted({v["object"] for v in data["views"] if v.get("split") != want})
        if wrong:
            raise SystemExit(f"{data['path']}: views of {len(wrong)} objects not in the {want} split "
                             f"(e.g. {wrong[0]}); make it with `jpp-sim dataset --split {want}`")
    both = sorted({v["object"] for v in tr["views"]} & {v["object"] for v in te["views"]})
    if both:
        raise SystemExit(f"{len(both)} objects are in both data sets (e.g. {both[0]})")
    grids = [d["summary"].get("grid") for d in (tr, te) if d["summary"]]
    if len(grids) == 2 and grids[0] != grids[1]:
        raise SystemExit(f"the data sets were voxelised differently: {grids[0]} and {grids[1]}")
    return grids[0] if grids else None


class Encoder(nn.Module):
    def __init__(self):
        super().__init__()
        ch = [1, 8, 16, 32, 64]
        self.convs = nn.ModuleList([nn.Conv3d(a, b, 3, padding=1) for a, b in zip(ch, ch[1:])])
        self.fc = nn.Linear(64 * 2 * 2 * 2, FEAT)

    def forward(self, v):
        x = v
        for c in self.convs:
            x = F.max_pool3d(F.relu(c(x)), 2)
        return F.relu(self.fc(x.flatten(1)))


class Head(nn.Module):
    """MLP on [features, scaled config]; forward also returns d logit / d config."""

    def __init__(self):
        super().__init__()
        self.l1 = nn.Linear(FEAT + DIM, 128)
        self.l2 = nn.Linear(128, 64)
        self.l3 = nn.Linear(64, 1)
        scale = torch.ones(DIM)
        scale[:3] = 10.0
        self.register_buffer("scale", scale)

    def logit(self, f, g):
        x = torch.cat([f, g * self.scale], dim=1)
        return self.l3(F.relu(self.l2(F.relu(self.l1(x)))))

    def forward(self, f, g):
        x = torch.cat([f, g * self.scale], dim=1)
        a1 = self.l1(x)
        h1 = F.relu(a1)
        a2 = self.l2(h1)
        h2 = F.relu(a2)
        out = self.l3(h2)
        # Backward pass written out: d out / d x = W1^T (m1 * (W2^T (m2 * w3))).
        m1 = (a1 > 0).to(x.dtype)
        m2 = (a2 > 0).to(x.dtype)
        d2 = m2 * self.l3.weight  # [B, 64]
        d1 = m1 * (d2 @ self.l2.weight)  # [B, 128]
        dx = d1 @ self.l1.weight  # [B, FEAT + DIM]
        dg = dx[:, FEAT:] * self.scale
        return out, dg


class Prior(nn.Module):
    def __init__(self):
        super().__init__()
        self.l1 = nn.Linear(FEAT + 3, 128)
        self.l2 = nn.Linear(128, 128)
        self.out = nn.Linear(128, K * (1 + DIM + TRIL))

    def forward(self, f, ext):
        h = F.relu(self.l2(F.relu(self.l1(torch.cat([f, ext * 10.0], dim=1)))))
        return self.out(h)


TRIL_IDX = torch.tril_indices(DIM, DIM)


def unpack(raw):
    b = raw.shape[0]
    raw = raw.view(b, K, 1 + DIM + TRIL)
    logits, mu, t = raw[..., 0], raw[..., 1 : 1 + DIM], raw[..., 1 + DIM :]
    L = torch.zeros(b, K, DIM, DIM, dtype=raw.dtype)
    L[:, :, TRIL_IDX[0], TRIL_IDX[1]] = t
    diag = torch.diagonal(L, dim1=-2, dim2=-1)
    L = L - torch.diag_embed(diag) + torch.diag_embed(torch.exp(diag.clamp(-7, 5)))
    return logits, mu, L


def mixture_nll(raw, z):
    logits, mu, L = unpack(raw)
    dist = torch.distributions.MultivariateNormal(mu, scale_tril=L)
    lp = dist.log_prob(z.unsqueeze(1))  # [B, K]
    return -(torch.logsumexp(F.log_softmax(logits, -1) + lp, -1)).mean()


def density_reference(ref, meta, n=8):
    """The prior's log-density in configuration space at the first `n`
    reference grasps, from the raw mixture output (float64)."""
    raw = torch.tensor(ref["mixture"], dtype=torch.float64).view(1, -1)
    logits, mu, L = unpack(raw)
    mix = torch.distributions.MixtureSameFamily(
        torch.distributions.Categorical(logits=logits[0]),
        torch.distributions.MultivariateNormal(mu[0], scale_tril=L[0]))
    mean = torch.tensor(meta["mean"], dtype=torch.float64)
    std = torch.tensor(meta["std"], dtype=torch.float64)
    g = torch.tensor(ref["grasps"][:n], dtype=torch.float64)
    # z = (g - mean) / std, so the density in g loses sum(log std).
    return (mix.log_prob((g - mean) / std) - torch.log(std).sum()).tolist()


def auc(scores, labels):
    order = np.argsort(scores)
    ranks = np.empty(len(scores))
    ranks[order] = np.arange(1, len(scores) + 1)
    pos = labels > 0.5
    n1, n0 = pos.sum(), (~pos).sum()
    if n1 == 0 or n0 == 0:
        return float("nan")
    return float((ranks[pos].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def evaluate(enc, head, data):
    enc.eval()
    head.eval()
    with torch.no_grad():
        feats = enc(torch.from_numpy(data["vox"]).float().unsqueeze(1))
        logit, _ = head(feats[torch.from_numpy(data["gv"])], torch.from_numpy(data["g"]))
        p = torch.sigmoid(logit).squeeze(1).numpy()
    y = data["y"]
    bins = np.linspace(0, 1, 11)
    ece = 0.0
    for a, b in zip(bins, bins[1:]):
        m = (p >= a) & (p < b if b < 1 else p <= b)
        if m.any():
            ece += m.mean() * abs(p[m].mean() - y[m].mean())
    return dict(auc=auc(p, y), accuracy=float(((p > 0.5) == (y > 0.5)).mean()), ece=float(ece),
                positives=float(y.mean()), n=int(len(y)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", required=True)
    ap.add_argument("--test", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=40, help="classifier epochs (the shipped networks: 40)")
    ap.add_argument("--prior-epochs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2, help="CPU threads; the weights depend on it (reduction order)")
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    torch.set_num_threads(args.threads)
    t0 = time.time()
    tr, te = load(args.train), load(args.test)
    grid = check_splits(tr, te)
    vox = torch.from_numpy(tr["vox"]).float().unsqueeze(1)
    g, y, gv = torch.from_numpy(tr["g"]), torch.from_numpy(tr["y"]), torch.from_numpy(tr["gv"])
    enc, head = Encoder(), Head()
    opt = torch.optim.Adam(list(enc.parameters()) + list(head.parameters()), lr=1e-3, weight_decay=1e-5)
    nv = vox.shape[0]
    for epoch in range(args.epochs):
        enc.train()
        head.train()
        perm = torch.randperm(nv)
        total = 0.0
        for i in range(0, nv, 32):
            views = perm[i : i + 32]
            # Every grasp of these views; the encoder runs once per view.
            sel = torch.isin(gv, views)
            remap = torch.full((nv,), -1, dtype=torch.long)
            remap[views] = torch.arange(len(views))
            # Voxel augmentation: none (the frame is canonical already).
            f = enc(vox[views])
            logit = head.logit(f[remap[gv[sel]]], g[sel]).squeeze(1)
            # Unweighted: the planner adds ln P(success), so probabilities must be calibrated.
            loss = F.binary_cross_entropy_with_logits(logit, y[sel])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(views)
        if epoch % 5 == 4 or epoch == args.epochs - 1:
            m = evaluate(enc, head, te)
            print(f"epoch {epoch + 1}: train loss {total / nv:.4f}, held-out AUC {m['auc']:.3f} acc {m['accuracy']:.3f}", flush=True)
    train_seconds = time.time() - t0

    # Prior: successful grasps only, on frozen encoder features.
    enc.eval()
    with torch.no_grad():
        feats = enc(vox)
    ok = y > 0.5
    z_raw = g[ok]
    mean, std = z_raw.mean(0), z_raw.std(0).clamp(min=1e-3)
    z = (z_raw - mean) / std
    fz = feats[gv[ok]]
    ez = torch.from_numpy(tr["ext"])[gv[ok]]
    prior = Prior()
    popt = torch.optim.Adam(prior.parameters(), lr=1e-3)
    for epoch in range(args.prior_epochs):
        perm = torch.randperm(len(z))
        for i in range(0, len(z), 256):
            b = perm[i : i + 256]
            loss = mixture_nll(prior(fz[b], ez[b]), z[b])
            popt.zero_grad()
            loss.backward()
            popt.step()
    with torch.no_grad():
        prior_nll = mixture_nll(prior(fz, ez), z).item()
    print(f"prior: train NLL {prior_nll:.3f} (normalised space)")

    os.makedirs(args.out, exist_ok=True)
    metrics = evaluate(enc, head, te)
    metrics_train = evaluate(enc, head, tr)
    enc.eval(), head.eval(), prior.eval()
    ex_vox = torch.from_numpy(te["vox"][:1]).float().unsqueeze(1)
    with torch.no_grad():
        ex_f = enc(ex_vox)
        ex_g = torch.from_numpy(te["g"][:64])
        ex_fb = ex_f.expand(ex_g.shape[0], FEAT).contiguous()
        ex_logit, ex_grad = head(ex_fb, ex_g)
        ex_ext = torch.from_numpy(te["ext"][:1])
        ex_prior = prior(ex_f, ex_ext)
    kw = dict(opset_version=17, dynamo=False)
    torch.onnx.export(enc, (ex_vox,), os.path.join(args.out, "grasp_encoder.onnx"),
                      input_names=["voxels"], output_names=["features"], **kw)
    torch.onnx.export(head, (ex_fb, ex_g), os.path.join(args.out, "grasp_head.onnx"),
                      input_names=["features", "grasps"], output_names=["logit", "grad"],
                      dynamic_axes={"features": {0: "batch"}, "grasps": {0: "batch"}, "logit": {0: "batch"}, "grad": {0: "batch"}},
                      **kw)
    torch.onnx.export(prior, (ex_f, ex_ext), os.path.join(args.out, "grasp_prior.onnx"),
                      input_names=["features", "extent"], output_names=["mixture"],
                      dynamic_axes={"features": {0: "batch"}, "extent": {0: "batch"}, "mixture": {0: "batch"}}, **kw)
    # The grid the data set was voxelised on, which jpp checks at load.
    meta = dict(components=K, dim=DIM, **({"grid": grid} if grid else {}), mean=mean.tolist(), std=std.tolist(),
                layout="per component: 1 logit, 10 means, 55 lower-triangular Cholesky entries row by row (diagonal as log), normalised space z = (config - mean) / std")
    # The networks' CRC-32s, which jpp checks at load: mean and std above
    # are this run's, so a network of another run must not load with them.
    meta["onnx_crc32"] = onnx_crc32(args.out, ["grasp_encoder.onnx", "grasp_head.onnx", "grasp_prior.onnx"])
    json.dump(meta, open(os.path.join(args.out, "grasp_prior.json"), "w"), indent=1)
    ref = dict(voxels_nonzero=np.flatnonzero(ex_vox.numpy().ravel()).tolist(), features=ex_f.numpy().ravel().tolist(),
               grasps=ex_g.numpy().tolist(), logit=ex_logit.numpy().ravel().tolist(), grad=ex_grad.numpy().tolist(),
               extent=ex_ext.numpy().ravel().tolist(), mixture=ex_prior.numpy().ravel().tolist())
    ref["mixture_log_density"] = density_reference(ref, meta)
    json.dump(ref, open(os.path.join(args.out, "grasp_reference.json"), "w"))
    # train_seconds: loading and the classifier; total_seconds: the whole
    # run, the prior and the export included.
    report = dict(held_out=metrics, train=metrics_train, prior_train_nll=prior_nll, train_seconds=train_seconds,
                  total_seconds=time.time() - t0, data=dict(train=tr["summary"], test=te["summary"]),
                  epochs=args.epochs, prior_epochs=args.prior_epochs, seed=args.seed, threads=args.threads,
                  train_views=int(nv), train_grasps=int(len(y)), test_views=int(te["vox"].shape[0]), test_grasps=int(len(te["y"])))
    json.dump(report, open(os.path.join(args.out, "training_report.json"), "w"), indent=1)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
