"""PyTorch CPU reference of KITE's latent networks, for `kite bench plugin --python` and `kite bench latent --python`.

The same networks as kite-core/src/latent/model.rs (the set encoder psi,
`SharedDecoder::forward` and the per-body projectors), written the way a
PyTorch user would write them (nn.Linear, nn.TransformerEncoderLayer and
nn.TransformerDecoderLayer with norm_first, torch.bmm), on burn's weights.
kite writes a directory with the weights (model.safetensors, burn's names and
layouts), the inputs (inputs.safetensors) and the architecture (config.json).

- decode (default): the decoder inputs of N configurations of one body and
  burn's residuals for them. Checks the residuals against burn's, then times
  one (z, q) at a time on one thread (best of --repeats passes).
- --train STEPS: one fixed training batch per body. Reports the loss of Eq. 5
  (the sum over bodies of the mean squared residual error) before any step,
  then times STEPS steps of forward, backward and Adam on all the machine's
  cores, after WARMUP_STEPS untimed ones.

Prints one JSON line.

Usage: python scripts/torch_latent_reference.py DIR [--repeats 3] [--train STEPS]
"""

import argparse
import json
import math
import os
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file


# Untimed first training steps (as many as kite-core/src/bench.rs's TORCH_WARMUP_STEPS).
WARMUP_STEPS = 2


def linear(w, prefix):
    """burn stores a linear layer's weight as [in, out]; PyTorch as [out, in]."""
    weight = w[prefix + ".weight"]
    m = torch.nn.Linear(weight.shape[0], weight.shape[1], bias=prefix + ".bias" in w)
    with torch.no_grad():
        m.weight.copy_(weight.t())
        if m.bias is not None:
            m.bias.copy_(w[prefix + ".bias"])
    return m


def attention_into(mha, w, prefix):
    q, k, v, o = (w[f"{prefix}.{n}.weight"] for n in ("query", "key", "value", "output"))
    with torch.no_grad():
        mha.in_proj_weight.copy_(torch.cat([q.t(), k.t(), v.t()], 0))
        mha.in_proj_bias.copy_(torch.cat([w[f"{prefix}.{n}.bias"] for n in ("query", "key", "value")]))
        mha.out_proj.weight.copy_(o.t())
        mha.out_proj.bias.copy_(w[f"{prefix}.output.bias"])


def feed_forward_into(layer, w, prefix):
    """burn's position-wise feed-forward block into a PyTorch Transformer layer's linear1, linear2."""
    with torch.no_grad():
        for dst, src in ((layer.linear1, "linear_inner"), (layer.linear2, "linear_outer")):
            dst.weight.copy_(w[f"{prefix}.{src}.weight"].t())
            dst.bias.copy_(w[f"{prefix}.{src}.bias"])


def pre_norm_layer(kind, cfg):
    """A PyTorch pre-norm Transformer layer of the recipe's width (dropout off, exact GELU)."""
    return kind(cfg["d_model"], cfg["heads"], cfg["d_ff"], dropout=0.0, activation="gelu", layer_norm_eps=1e-5, batch_first=True, norm_first=True)


def norm_into(ln, w, prefix):
    with torch.no_grad():
        ln.weight.copy_(w[prefix + ".gamma"])
        ln.bias.copy_(w[prefix + ".beta"])


class Decoder(torch.nn.Module):
    def __init__(self, w, cfg):
        super().__init__()
        self.cfg = cfg
        self.unpack = linear(w, "decoder.unpack")
        self.geo_in = linear(w, "decoder.geo_in")
        self.geo_hidden = linear(w, "decoder.geo_hidden")
        self.step_refine = linear(w, "decoder.step_refine")
        self.token_embed = linear(w, "decoder.token_embed")
        self.mlp_in = linear(w, "decoder.mlp_in")
        self.mlp_hidden = linear(w, "decoder.mlp_hidden")
        # The learnt term of the per-anchor assignment (model.assignment_scorer_hidden).
        self.scorer = None
        if cfg.get("assignment_scorer_hidden", 0) > 0:
            self.scorer = torch.nn.Sequential(linear(w, "decoder.scorer.hidden"), torch.nn.ReLU(), linear(w, "decoder.scorer.out"))
        for name in ("log_sigma", "log_damping", "step_gain", "normal_gain", "null_logit"):
            self.register_buffer(name, w["decoder." + name].clone())
        self.layers = torch.nn.ModuleList()
        for i in range(cfg["decoder_layers"]):
            layer = pre_norm_layer(torch.nn.TransformerDecoderLayer, cfg)
            p = f"decoder.cross.layers.{i}"
            attention_into(layer.self_attn, w, p + ".self_attn")
            attention_into(layer.multihead_attn, w, p + ".cross_attn")
            # burn's pre-norm order: norm_3 before self-attention, norm_1 before
            # cross-attention, norm_2 before the feed-forward block.
            norm_into(layer.norm1, w, p + ".norm_3")
            norm_into(layer.norm2, w, p + ".norm_1")
            norm_into(layer.norm3, w, p + ".norm_2")
            feed_forward_into(layer, w, p + ".pwff")
            self.layers.append(layer)
        octaves = cfg["octaves"]
        self.register_buffer("freqs", torch.tensor([math.pi * (1 << k) for k in range(octaves)], dtype=torch.float32))

    def fourier(self, x):
        b, n, _ = x.shape
        arg = (x.reshape(b, n, 3, 1) * self.freqs).reshape(b, n, -1)
        return torch.cat([x, arg.sin(), arg.cos()], 2)

    def score(self, x, normals, body, ap, an, rot):
        """AssignmentScorer::forward: [B, T, A] from the (token, anchor) pairs' features in the base frame."""
        b, t, _ = x.shape
        a = ap.shape[1]
        to_units = self.cfg["position_scale_m"] / self.cfg["sd_translation_m"]
        xb, apb, anb, nb = torch.bmm(x, rot), torch.bmm(ap, rot), torch.bmm(an, rot), torch.bmm(normals, rot)
        centred = apb - apb.mean(1, keepdim=True)
        offset = (apb.reshape(b, 1, a, 3) - xb.reshape(b, t, 1, 3)) * to_units
        per_anchor = lambda v: v.reshape(b, 1, a, 3).expand(b, t, a, 3)
        per_token = lambda v: v.reshape(b, t, 1, 3).expand(b, t, a, 3)
        f = torch.cat([offset, per_anchor(centred), per_anchor(anb), per_token(nb), per_token(body)], 3)
        return self.scorer(f).reshape(b, t, a)

    def forward(self, head, z, tokens, normals, tokens_body, rot, q_norm, jac):
        cfg = self.cfg
        b = z.shape[0]
        d, nq = cfg["d_model"], cfg["queries"]
        na = nq * cfg["anchors_per_query"]
        queries = self.unpack(z).reshape(b, nq, d)
        anchors = z[:, : na * 6].reshape(b, na, 6)
        ap, an = anchors[..., :3], anchors[..., 3:]
        t = tokens.shape[1]
        x = tokens[..., :3]
        d2 = ((x * x).sum(2, keepdim=True) + (ap * ap).sum(2).reshape(b, 1, na) - 2.0 * torch.bmm(x, ap.transpose(1, 2))).clamp_min(0.0)
        inv_two_s2 = 0.5 * torch.exp(-2.0 * self.log_sigma)
        agreement = torch.bmm(normals, an.transpose(1, 2)) * self.normal_gain
        logits = -d2 * inv_two_s2 + agreement
        assign = None
        if cfg["assignment_weight"] > 0:
            ai = cfg["assignment_inv_two_s2"]
            l = -d2 * ai + agreement if ai > 0 else logits
            if cfg.get("assignment_facing_logit", 0.0) > 0:
                cos = torch.bmm(normals, an.transpose(1, 2))
                l = l + (cos - 1.0) * (0.5 * cfg["assignment_facing_logit"])
            if self.scorer is not None:
                l = l + self.score(x, normals, tokens_body[..., :3], ap, an, rot)
            assign = torch.softmax(l, 1) * cfg["assignment_weight"]
        null = self.null_logit.reshape(1, 1, 1).expand(b, t, 1)
        wts = torch.softmax(torch.cat([logits, null], 2), 2)[..., :na]
        mass = wts.sum(2, keepdim=True)
        to_units = cfg["position_scale_m"] / cfg["sd_translation_m"]
        disp_b = torch.bmm(torch.bmm(wts, ap) - x * mass, rot) * to_units
        dir_b = torch.bmm(torch.bmm(wts, an), rot)
        geo = torch.cat([disp_b, dir_b, mass, tokens_body], 2)
        geo = self.geo_hidden(F.gelu(self.geo_in(geo)))
        refine = self.step_refine(geo)
        disp_step = disp_b + refine[..., :3]
        mass_step = mass * refine[..., 3:4].exp()
        ta = min(cfg["attention_tokens"], t)
        memory = self.token_embed(torch.cat([self.fourier(x[:, :ta]), tokens[:, :ta, 3:]], 2)) + geo[:, :ta]
        h = queries
        for layer in self.layers:
            h = layer(h, memory)
        h = F.gelu(self.mlp_in(torch.cat([h.reshape(b, nq * d), head.q_in(q_norm)], 1)))
        out = head.q_out(F.gelu(self.mlp_hidden(h)))
        if cfg["cg_iterations"] == 0:
            return out
        rhs_disp = disp_step * mass_step
        mass_total = mass_step
        if assign is not None:
            mass_v = assign.sum(2, keepdim=True)
            disp_v = torch.bmm(torch.bmm(assign, ap) - x * mass_v, rot) * to_units
            rhs_disp = rhs_disp + disp_v
            mass_total = mass_total + mass_v
        od = jac.shape[2]
        m3 = mass_total.expand(b, t, 3).reshape(b, 3 * t, 1)
        jt = jac.transpose(1, 2)
        normal = torch.bmm(jt, jac * m3)
        lam = self.log_damping.exp()
        rhs = torch.bmm(jt, rhs_disp.reshape(b, 3 * t, 1)).reshape(b, od)
        eps = 1e-6
        dx = torch.zeros_like(rhs)
        r, p = rhs.clone(), rhs.clone()
        rr = (r * r).sum(1, keepdim=True)
        for _ in range(cfg["cg_iterations"]):
            a_p = torch.bmm(normal, p.reshape(b, od, 1)).reshape(b, od) + p * lam
            alpha = rr / ((p * a_p).sum(1, keepdim=True) + eps)
            dx = dx + p * alpha
            r = r - a_p * alpha
            rr_new = (r * r).sum(1, keepdim=True)
            p = r + p * (rr_new / (rr + eps))
            rr = rr_new
        return out + dx * self.step_gain


class Head(torch.nn.Module):
    """One body's projectors."""

    def __init__(self, w, i):
        super().__init__()
        self.q_in = linear(w, f"heads.{i}.q_in")
        self.q_out = linear(w, f"heads.{i}.q_out")


class Encoder(torch.nn.Module):
    """psi: contacts -> z (sorted-contact anchors, then the read-out features)."""

    def __init__(self, w, cfg):
        super().__init__()
        self.cfg = cfg
        d = cfg["d_model"]
        self.embed = linear(w, "encoder.embed")
        self.readout = torch.nn.Parameter(w["encoder.readout"].clone())
        self.layers = torch.nn.ModuleList()
        for i in range(cfg["encoder_layers"]):
            layer = pre_norm_layer(torch.nn.TransformerEncoderLayer, cfg)
            p = f"encoder.layers.layers.{i}"
            attention_into(layer.self_attn, w, p + ".mha")
            # burn's pre-norm encoder: norm_2 before attention, norm_1 before the feed-forward block.
            norm_into(layer.norm1, w, p + ".norm_2")
            norm_into(layer.norm2, w, p + ".norm_1")
            feed_forward_into(layer, w, p + ".pwff")
            self.layers.append(layer)
        self.norm = torch.nn.LayerNorm(d, eps=1e-5)
        norm_into(self.norm, w, "encoder.norm")
        self.out = linear(w, "encoder.out")
        self.register_buffer("freqs", torch.tensor([math.pi * (1 << k) for k in range(cfg["octaves"])], dtype=torch.float32))

    def forward(self, contacts, pad):
        cfg = self.cfg
        b, k, _ = contacts.shape
        nr = cfg["readout_tokens"]
        pos = contacts[..., :3]
        arg = (pos.reshape(b, k, 3, 1) * self.freqs).reshape(b, k, -1)
        x = self.embed(torch.cat([pos, arg.sin(), arg.cos(), contacts[..., 3:]], 2))
        x = torch.cat([self.readout.expand(b, nr, -1), x], 1)
        mask = torch.cat([torch.zeros(b, nr, dtype=torch.bool), pad > 0.5], 1)
        for layer in self.layers:
            x = layer(x, src_key_padding_mask=mask)
        feats = self.out(self.norm(x[:, :nr]))
        # Sorted-contact anchors: the real contacts in ascending world x, repeated cyclically.
        na = cfg["queries"] * cfg["anchors_per_query"]
        order = (contacts[..., 0] + pad * 1e6).argsort(1)
        count = (1.0 - pad).sum(1).long().clamp_min(1)
        pick = torch.arange(na).reshape(1, na) % count.reshape(b, 1)
        index = order.gather(1, pick)
        anchors = contacts.gather(1, index.unsqueeze(2).expand(b, na, contacts.shape[2]))
        return torch.cat([anchors.reshape(b, -1), feats.reshape(b, -1)], 1)


def train(a, cfg, w, inp):
    torch.set_num_threads(os.cpu_count() or 1)
    encoder, decoder = Encoder(w, cfg), Decoder(w, cfg)
    heads = torch.nn.ModuleList([Head(w, i) for i in range(cfg["bodies"])])
    params = list(encoder.parameters()) + [p for p in decoder.parameters()] + list(heads.parameters())
    opt = torch.optim.Adam(params, lr=cfg["lr"], weight_decay=cfg["weight_decay"])
    names = ("tokens", "normals", "tokens_body", "base_rotation", "q_norm", "jacobian")
    batches = [([inp[f"b{e}.contacts"], inp[f"b{e}.pad"]], [inp[f"b{e}.{n}"] for n in names], inp[f"b{e}.target"]) for e in range(cfg["bodies"])]

    def loss_of():
        total = 0.0
        for e, (enc_in, dec_in, target) in enumerate(batches):
            z = encoder(*enc_in)
            total = total + ((decoder(heads[e], z, *dec_in) - target) ** 2).mean()
        return total

    with torch.no_grad():
        initial = loss_of().item()
    t0 = time.perf_counter()
    for step in range(WARMUP_STEPS + a.train):
        if step == WARMUP_STEPS:
            t0 = time.perf_counter()
        opt.zero_grad()
        loss_of().backward()
        opt.step()
    secs = time.perf_counter() - t0
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(), "steps": a.train, "steps_per_s": a.train / secs, "initial_loss": initial}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--train", type=int, default=0, metavar="STEPS")
    a = ap.parse_args()
    cfg = json.load(open(os.path.join(a.dir, "config.json")))
    w = load_file(os.path.join(a.dir, "model.safetensors"))
    inp = load_file(os.path.join(a.dir, "inputs.safetensors"))
    if a.train > 0:
        return train(a, cfg, w, inp)
    torch.set_num_threads(1)
    decoder, head = Decoder(w, cfg).eval(), Head(w, 0).eval()
    names = ("z", "tokens", "normals", "tokens_body", "base_rotation", "q_norm", "jacobian")
    args = [inp[n] for n in names]
    n = args[0].shape[0]
    with torch.inference_mode():
        out = decoder(head, *args)
        max_abs_diff = (out - inp["burn_residual"]).abs().max().item()
        best = math.inf
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            for i in range(n):
                decoder(head, *(x[i : i + 1] for x in args))
            best = min(best, (time.perf_counter() - t0) / n)
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(), "calls": n, "us_per_call": best * 1e6, "max_abs_diff": max_abs_diff}))


if __name__ == "__main__":
    main()
