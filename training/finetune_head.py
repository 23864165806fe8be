"""Fine-tune the grasp classifier's head on on-policy grasps.

The encoder stays as shipped (its features are computed once per view with
onnxruntime); the head's three layers are trained from the shipped weights
in numpy, with an L2 pull back to them, on the grasps that
`cargo run -p jpp-sim --example onpolicy_grasps` labelled: the grasps the
planner chose on training-split objects. The new weights are written into a
copy of `grasp_head.onnx` (the same graph: its forward pass and the written
-out gradient share the initializers), beside copies of the other networks,
so that `sweep ... models=OUT` plans with them.

    python training/finetune_head.py --data data/onpolicy_ut data/onpolicy_cp \
        --models models --out out/models_onpolicy

Objects are split by name into training and validation (a quarter held
out); the report gives the shipped head's and the fine-tuned head's log loss
and AUC on the held-out objects, per family (3: the chosen grasp as executed
in its scene; 4: the same grasp labelled alone; 5: its neighbours).

Needs numpy, onnx and onnxruntime (no torch).
"""

import argparse
import hashlib
import json
import os
import shutil
import zlib

import numpy as np
import onnx
import onnxruntime as ort
from onnx import numpy_helper

HEAD_WEIGHTS = ["l1.weight", "l1.bias", "l2.weight", "l2.bias", "l3.weight", "l3.bias"]


def load(d):
    names = ["voxels", "grasps", "labels", "grasp_view", "family"]
    out = {n: np.load(os.path.join(d, n + ".npy")) for n in names}
    out["views"] = json.load(open(os.path.join(d, "views.json")))
    return out


def features(models, vox):
    enc = ort.InferenceSession(os.path.join(models, "grasp_encoder.onnx"))
    return np.stack([enc.run(None, {"voxels": v[None, None].astype(np.float32)})[0][0] for v in vox])


def head_weights(models):
    m = onnx.load(os.path.join(models, "grasp_head.onnx"))
    init = {t.name: numpy_helper.to_array(t).astype(np.float64) for t in m.graph.initializer}
    return m, init["scale"], {k: init[k] for k in HEAD_WEIGHTS}


def forward(w, scale, f, g):
    x = np.concatenate([f, g * scale], axis=1)
    z1 = x @ w["l1.weight"].T + w["l1.bias"]
    h1 = np.maximum(z1, 0)
    z2 = h1 @ w["l2.weight"].T + w["l2.bias"]
    h2 = np.maximum(z2, 0)
    return (h2 @ w["l3.weight"].T + w["l3.bias"])[:, 0], (x, z1, h1, z2, h2)


def grads(w, cache, dlogit):
    x, z1, h1, z2, h2 = cache
    d = dlogit[:, None]
    g = {"l3.weight": d.T @ h2, "l3.bias": d.sum(0)}
    d2 = (d @ w["l3.weight"]) * (z2 > 0)
    g["l2.weight"], g["l2.bias"] = d2.T @ h1, d2.sum(0)
    d1 = (d2 @ w["l2.weight"]) * (z1 > 0)
    g["l1.weight"], g["l1.bias"] = d1.T @ x, d1.sum(0)
    return g


def check_grads(w, scale, f, g, y, eps=1e-6):
    """The backward pass against central differences of the loss, a few
    entries of every weight (float64; a ReLU kink inside eps would show as
    a mismatch, and is unlikely at these sizes)."""
    loss = lambda w: logloss(forward(w, scale, f, g)[0], y)
    logit, cache = forward(w, scale, f, g)
    gr = grads(w, cache, (1 / (1 + np.exp(-logit)) - y) / len(y))
    rng = np.random.default_rng(1)
    for k, v in w.items():
        for _ in range(5):
            i = tuple(rng.integers(0, n) for n in v.shape)
            up, dn = {**w, k: v.copy()}, {**w, k: v.copy()}
            up[k][i] += eps
            dn[k][i] -= eps
            num = (loss(up) - loss(dn)) / (2 * eps)
            assert abs(num - gr[k][i]) <= 1e-6 + 1e-4 * abs(num), (k, i, num, gr[k][i])


def logloss(logit, y):
    return float(np.mean(np.logaddexp(0, logit) - y * logit))


def auc(s, y):
    pos, neg = s[y > 0.5], s[y < 0.5]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    order = np.argsort(np.concatenate([pos, neg]))
    ranks = np.empty(len(order))
    ranks[order] = np.arange(1, len(order) + 1)
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def held_out(name, frac):
    h = int(hashlib.sha256(name.encode()).hexdigest()[:8], 16)
    return (h % 1000) < frac * 1000


def report(w, scale, f, g, y, fam, label):
    rows = {}
    logit, _ = forward(w, scale, f, g)
    for k in sorted(set(fam.tolist())) + ["all"]:
        sel = fam >= 0 if k == "all" else fam == k
        p = 1 / (1 + np.exp(-logit[sel]))
        rows[str(k)] = dict(n=int(sel.sum()), held=float(y[sel].mean()), mean_p=float(p.mean()),
                            logloss=logloss(logit[sel], y[sel]), auc=auc(logit[sel], y[sel]))
    print(label, json.dumps(rows))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--models", default="models")
    ap.add_argument("--out", required=True)
    ap.add_argument("--families", default="3,4,5", help="families trained on")
    ap.add_argument("--val-frac", type=float, default=0.25)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--anchor", type=float, default=1e-3, help="L2 pull to the shipped weights, per sample")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)

    f, g, y, fam, obj = [], [], [], [], []
    for d in a.data:
        s = load(d)
        feats = features(a.models, s["voxels"])
        f.append(feats[s["grasp_view"]])
        g.append(s["grasps"].astype(np.float64))
        y.append(s["labels"].astype(np.float64))
        fam.append(s["family"].astype(np.int64))
        obj += [s["views"][v]["object"] for v in s["grasp_view"]]
    f, g, y, fam = (np.concatenate(x) for x in (f, g, y, fam))
    f = f.astype(np.float64)
    val = np.array([held_out(o, a.val_frac) for o in obj])
    train = ~val & np.isin(fam, [int(x) for x in a.families.split(",")])
    print(f"{len(y)} grasps, {len(set(obj))} objects; training on {train.sum()}, validating on {val.sum()}")

    model, scale, w0 = head_weights(a.models)
    check_grads(w0, scale, f[:64], g[:64], y[:64])
    before = report(w0, scale, f[val], g[val], y[val], fam[val], "shipped head, held-out objects:")
    w = {k: v.copy() for k, v in w0.items()}
    m = {k: np.zeros_like(v) for k, v in w.items()}
    v2 = {k: np.zeros_like(v) for k, v in w.items()}
    idx = np.flatnonzero(train)
    step = 0
    for epoch in range(a.epochs):
        rng.shuffle(idx)
        for i in range(0, len(idx), 256):
            b = idx[i : i + 256]
            logit, cache = forward(w, scale, f[b], g[b])
            dl = (1 / (1 + np.exp(-logit)) - y[b]) / len(b)
            gr = grads(w, cache, dl)
            step += 1
            for k in w:
                gk = gr[k] + 2 * a.anchor * (w[k] - w0[k])
                m[k] = 0.9 * m[k] + 0.1 * gk
                v2[k] = 0.999 * v2[k] + 0.001 * gk * gk
                w[k] -= a.lr * (m[k] / (1 - 0.9**step)) / (np.sqrt(v2[k] / (1 - 0.999**step)) + 1e-8)
        if epoch % 50 == 49 or epoch == a.epochs - 1:
            lt, _ = forward(w, scale, f[train], g[train])
            print(f"epoch {epoch + 1}: train log loss {logloss(lt, y[train]):.4f}")
    after = report(w, scale, f[val], g[val], y[val], fam[val], "fine-tuned head, held-out objects:")

    os.makedirs(a.out, exist_ok=True)
    for n in ["grasp_encoder.onnx", "grasp_prior.onnx", "grasp_prior.json"]:
        shutil.copy(os.path.join(a.models, n), os.path.join(a.out, n))
    for t in model.graph.initializer:
        if t.name in w:
            t.CopyFrom(numpy_helper.from_array(w[t.name].astype(np.float32), t.name))
    onnx.save(model, os.path.join(a.out, "grasp_head.onnx"))
    # The meta's CRC-32s name the new head, or jpp refuses it at load.
    meta_path = os.path.join(a.out, "grasp_prior.json")
    meta = json.load(open(meta_path))
    meta["onnx_crc32"] = {n: format(zlib.crc32(open(os.path.join(a.out, n), "rb").read()), "08x")
                          for n in ["grasp_encoder.onnx", "grasp_head.onnx", "grasp_prior.onnx"]}
    json.dump(meta, open(meta_path, "w"), indent=1)
    # The graph's own gradient output must still be the logit's gradient.
    sess = ort.InferenceSession(os.path.join(a.out, "grasp_head.onnx"))
    fi, gi = f[:4].astype(np.float32), g[:4].astype(np.float32)
    lo, grad = sess.run(None, {"features": fi, "grasps": gi})
    ref, _ = forward(w, scale, fi.astype(np.float64), gi.astype(np.float64))
    assert np.allclose(lo[:, 0], ref, atol=1e-4), (lo[:, 0], ref)
    # ... and its written-out gradient that of these weights (numpy's
    # backward pass, the same ReLU masks).
    _, cache = forward(w, scale, fi.astype(np.float64), gi.astype(np.float64))
    x, z1, h1, z2, h2 = cache
    d1 = ((w["l3.weight"] * (z2 > 0)) @ w["l2.weight"]) * (z1 > 0)
    want = (d1 @ w["l1.weight"])[:, 128:] * scale
    assert np.allclose(grad, want, atol=1e-3, rtol=1e-3), (grad, want)
    json.dump(dict(before=before, after=after, args=vars(a)), open(os.path.join(a.out, "finetune_report.json"), "w"),
              indent=1)


if __name__ == "__main__":
    main()
