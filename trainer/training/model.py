"""The E2E parking model (docs/original-pipeline.md, "Model"), built only from a
:class:`ModelConfig`.

    images (B,4,3,S,S) -> EfficientNet trunk (stride 8 + 16) -> ASPP + upsample-concat
      -> per camera: D depth logits + C features at F x F
    lift-splat: softmax(depth) x features at frustum points K^-1 [u v 1] d, through
      T_ego_from_camera, summed into an n x n ego-centred BEV grid          (B,C,n,n)
    + target square channel                                                 (B,C+1,n,n)
    -> resize to bev_input_size -> ResNet-18 stem + layer1..3               (B,Cb,s,s)
    -> s*s tokens, + ego-motion MLP (one value per token, twice)            (B,T,Cb+2)
    -> learned position embedding -> Transformer encoder = fused tokens
    fused tokens -> segmentation head -> (B,3,n,n)
    fused tokens -> Transformer decoder over [BOS, 12 control tokens]       (B,13,204)

Conventions: camera frame OpenCV optical (x right, y down, z forward), depth is planar
(along z); ego frame x forward, y left, z up; BEV row 0 = +extent ahead, column 0 =
+extent to the left.
"""

from __future__ import annotations


import torch
import torch.nn as nn
import torch.nn.functional as F
from efficientnet_pytorch import EfficientNet

from trainer.training import tokens as tk
from trainer.training.config import ModelConfig


# --------------------------------------------------------------------------------------
# geometry (pure torch, tested)
# --------------------------------------------------------------------------------------
def pixel_to_ego(uvd: torch.Tensor, k: torch.Tensor, t_ego_cam: torch.Tensor) -> torch.Tensor:
    """Pixels with planar depth (..., P, 3) [u, v, d] -> ego points (..., P, 3).

    ``k`` (..., 3, 3), ``t_ego_cam`` (..., 4, 4) broadcast over the point axis."""
    uv1 = torch.cat([uvd[..., :2], torch.ones_like(uvd[..., :1])], dim=-1)
    rays = uv1 @ torch.linalg.inv(k).transpose(-1, -2)
    cam = rays * uvd[..., 2:3]
    return cam @ t_ego_cam[..., :3, :3].transpose(-1, -2) + t_ego_cam[..., None, :3, 3]


def ego_to_pixel(points: torch.Tensor, k: torch.Tensor, t_ego_cam: torch.Tensor) -> torch.Tensor:
    """Ego points (..., P, 3) -> (..., P, 3) [u, v, planar depth] through T^-1 and K."""
    t_cam_ego = torch.linalg.inv(t_ego_cam)
    cam = points @ t_cam_ego[..., :3, :3].transpose(-1, -2) + t_cam_ego[..., None, :3, 3]
    pix = cam @ k.transpose(-1, -2)
    return torch.cat([pix[..., :2] / pix[..., 2:3], cam[..., 2:3]], dim=-1)


def frustum(cfg: ModelConfig) -> torch.Tensor:
    """(D, F, F, 3) [u, v, d]: feature-cell centres in image_size pixels, bin-centre depths."""
    f, s = cfg.feature_size, cfg.feature_stride
    centres = (torch.arange(f, dtype=torch.float32) + 0.5) * s - 0.5
    d = cfg.depth_min + (torch.arange(cfg.n_depth, dtype=torch.float32) + 0.5) * cfg.depth_step
    dd, vv, uu = torch.meshgrid(d, centres, centres, indexing="ij")
    return torch.stack([uu, vv, dd], dim=-1)


def ego_to_cell(xyz: torch.Tensor, cfg: ModelConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Ego points (..., 3) -> flat cell index row * n + col and a validity mask."""
    e, r, n = cfg.bev_extent, cfg.bev_res, cfg.bev_size
    row = torch.floor((e - xyz[..., 0]) / r).long()
    col = torch.floor((e - xyz[..., 1]) / r).long()
    z = xyz[..., 2]
    ok = (row >= 0) & (row < n) & (col >= 0) & (col < n) & (z >= cfg.bev_z_min) & (
        z < cfg.bev_z_max)
    return row * n + col, ok


def target_channel(target: torch.Tensor, cfg: ModelConfig) -> torch.Tensor:
    """(B, 3) target (x, y, yaw) in the ego frame -> (B, 1, n, n) square of ones."""
    n, r, e = cfg.bev_size, cfg.bev_res, cfg.bev_extent
    centres = e - (torch.arange(n, device=target.device, dtype=target.dtype) + 0.5) * r
    half = cfg.target_square * r / 2
    in_x = (centres[None, :] - target[:, 0:1]).abs() <= half  # rows
    in_y = (centres[None, :] - target[:, 1:2]).abs() <= half  # columns
    return (in_x[:, :, None] & in_y[:, None, :]).to(target.dtype)[:, None]


# --------------------------------------------------------------------------------------
# camera encoder
# --------------------------------------------------------------------------------------
def _conv_bn(cin: int, cout: int, k: int = 3, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, padding=dilation * (k // 2), dilation=dilation,
                                   bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class EfficientTrunk(nn.Module):
    """An efficientnet-pytorch network cut after its last stride-16 block; returns the
    last stride-8 and stride-16 features."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        over = {"image_size": cfg.image_size, "include_top": False}
        if cfg.trunk_width is not None:
            over["width_coefficient"] = cfg.trunk_width
        if cfg.trunk_depth is not None:
            over["depth_coefficient"] = cfg.trunk_depth
        net = EfficientNet.from_name(cfg.trunk, **over)
        stride, self.idx8, self.idx16 = 2, -1, -1
        for i, b in enumerate(net._blocks):
            s = b._block_args.stride
            stride *= s[0] if isinstance(s, (list, tuple)) else s
            if stride == 8:
                self.idx8, self.ch8 = i, b._project_conv.out_channels
            if stride == 16:
                self.idx16, self.ch16 = i, b._project_conv.out_channels
        if self.idx8 < 0 or self.idx16 < 0:
            raise ValueError(f"{cfg.trunk}: no stride-8/16 blocks found")
        self.n_blocks_full = len(net._blocks)
        self.drop_connect = net._global_params.drop_connect_rate or 0.0
        self.conv_stem, self.bn0 = net._conv_stem, net._bn0
        self.blocks = net._blocks[: self.idx16 + 1]
        # x * sigmoid(x) as torch's fused SiLU: the same function (no parameters) as
        # efficientnet-pytorch's custom-autograd swish, about 20 % faster on the CPU
        self.swish = nn.SiLU()
        for b in self.blocks:
            b._swish = nn.SiLU()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.swish(self.bn0(self.conv_stem(x)))
        f8 = None
        for i, block in enumerate(self.blocks):
            x = block(x, drop_connect_rate=self.drop_connect * i / self.n_blocks_full)
            if i == self.idx8:
                f8 = x
        return f8, x

    def load_pretrained(self, path: str) -> list[str]:
        """Load an efficientnet-pytorch state dict file; returns the keys it did not fill."""
        state = torch.load(path, map_location="cpu", weights_only=True)
        rename = {"_conv_stem": "conv_stem", "_bn0": "bn0", "_blocks": "blocks"}
        mine = self.state_dict()
        new = {}
        for k, v in state.items():
            head, _, rest = k.partition(".")
            k2 = f"{rename.get(head, head)}.{rest}"
            if k2 in mine and mine[k2].shape == v.shape:
                new[k2] = v
        if not new:
            raise ValueError(f"{path}: no tensor matches this trunk ({len(state)} in file)")
        self.load_state_dict(new, strict=False)
        return sorted(set(mine) - set(new))


class ASPP(nn.Module):
    def __init__(self, cin: int, cout: int, rates: tuple[int, ...]):
        super().__init__()
        self.branches = nn.ModuleList([_conv_bn(cin, cout, 1)] +
                                      [_conv_bn(cin, cout, 3, r) for r in rates])
        self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(cin, cout, 1, bias=False),
                                  nn.ReLU(inplace=True))
        self.project = _conv_bn(cout * (len(rates) + 2), cout, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        outs = [b(x) for b in self.branches]
        outs.append(self.pool(x).expand(-1, -1, x.shape[2], x.shape[3]))
        return self.project(torch.cat(outs, dim=1))


class CameraEncoder(nn.Module):
    """Per image: D depth logits and C features at stride 8."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.trunk = EfficientTrunk(cfg)
        self.aspp = ASPP(self.trunk.ch16, cfg.aspp_channels, cfg.aspp_rates)
        self.fuse = nn.Sequential(_conv_bn(cfg.aspp_channels + self.trunk.ch8, cfg.aspp_channels),
                                  nn.Conv2d(cfg.aspp_channels, cfg.n_depth + cfg.feat_channels, 1))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # channels-last: depthwise convolutions (and their backward) run about twice as
        # fast in that layout on the CPU; build_model stores the weights the same way
        x = x.contiguous(memory_format=torch.channels_last)
        f8, f16 = self.trunk(x)
        y = F.interpolate(self.aspp(f16), size=f8.shape[-2:], mode="bilinear",
                          align_corners=False)
        y = self.fuse(torch.cat([y, f8], dim=1)).contiguous()
        return y[:, : self.cfg.n_depth], y[:, self.cfg.n_depth:]


class LiftSplat(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("frustum", frustum(cfg), persistent=False)

    def geometry(self, k: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B,N,3,3), (B,N,4,4) -> ego points of the frustum (B, N, D*F*F, 3)."""
        pts = self.frustum.reshape(1, 1, -1, 3).expand(*k.shape[:2], -1, -1)
        return pixel_to_ego(pts, k, t)

    def forward(self, depth_logits, feats, k, t) -> tuple[torch.Tensor, torch.Tensor]:
        """depth_logits (B,N,D,F,F), feats (B,N,C,F,F) -> BEV (B,C,n,n), depth probs."""
        b, ncam, c = feats.shape[:3]
        n = self.cfg.bev_size
        prob = depth_logits.softmax(dim=2)
        vol = prob.unsqueeze(3) * feats.unsqueeze(2)  # (B,N,D,C,F,F)
        vol = vol.permute(0, 1, 2, 4, 5, 3).reshape(b, -1, c)  # (B, N*D*F*F, C)
        cell, ok = ego_to_cell(self.geometry(k, t).reshape(b, -1, 3), self.cfg)
        flat = cell + torch.arange(b, device=cell.device)[:, None] * (n * n)
        flat = torch.where(ok, flat, torch.full_like(flat, b * n * n))  # spill cell
        bev = vol.new_zeros(b * n * n + 1, c)
        bev.index_add_(0, flat.reshape(-1), vol.reshape(-1, c))
        bev = bev[:-1].view(b, n, n, c).permute(0, 3, 1, 2)
        return bev.contiguous(), prob


# --------------------------------------------------------------------------------------
# BEV encoder (ResNet-18 stem + layer1..3, written here) and heads
# --------------------------------------------------------------------------------------
class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False),
                                      nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)), inplace=True)
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)), inplace=True)


class BevEncoder(nn.Module):
    """ResNet-18 stem + layer1..3: stride 16, widths[-1] channels."""

    def __init__(self, cin: int, widths: tuple[int, int, int]):
        super().__init__()
        w1, w2, w3 = widths
        self.stem = nn.Sequential(nn.Conv2d(cin, w1, 7, 2, 3, bias=False), nn.BatchNorm2d(w1),
                                  nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1))
        self.layer1 = nn.Sequential(BasicBlock(w1, w1), BasicBlock(w1, w1))
        self.layer2 = nn.Sequential(BasicBlock(w1, w2, 2), BasicBlock(w2, w2))
        self.layer3 = nn.Sequential(BasicBlock(w2, w3, 2), BasicBlock(w3, w3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layer3(self.layer2(self.layer1(self.stem(x))))


class SegmentationHead(nn.Module):
    def __init__(self, cin: int, side: int, out_size: int, n_classes: int):
        super().__init__()
        stages, c, s = [], cin, side
        while s * 2 <= out_size * 1.3:  # upsample x2 until near the BEV size
            cout = max(16, c // 2)
            stages.append(nn.Sequential(nn.Upsample(scale_factor=2, mode="bilinear",
                                                    align_corners=False), _conv_bn(c, cout)))
            c, s = cout, s * 2
        self.up = nn.Sequential(*stages)
        self.out_size = out_size
        self.classify = nn.Conv2d(c, n_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.up(x)
        x = F.interpolate(x, size=(self.out_size, self.out_size), mode="bilinear",
                          align_corners=False)
        return self.classify(x)


class ParkingModel(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.camera = CameraEncoder(cfg)
        self.lift = LiftSplat(cfg)
        self.bev = BevEncoder(cfg.feat_channels + 1, cfg.resnet_widths)
        h1, h2 = cfg.motion_hidden
        self.motion = nn.Sequential(nn.Linear(cfg.n_motion, h1), nn.ReLU(inplace=True),
                                    nn.Linear(h1, h2),
                                    nn.ReLU(inplace=True), nn.Linear(h2, cfg.n_tokens))
        self.enc_pos = nn.Parameter(torch.randn(1, cfg.n_tokens, d) * 0.02)
        self.encoder = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(d, cfg.heads, cfg.ffn_dim, cfg.dropout, batch_first=True),
            cfg.encoder_layers, enable_nested_tensor=False)
        self.seg = SegmentationHead(cfg.resnet_widths[-1], cfg.token_side, cfg.bev_size,
                                    cfg.seg_classes)
        self.embed = nn.Embedding(tk.VOCAB, d)
        self.dec_pos = nn.Parameter(torch.randn(1, tk.SEQ_LEN - 1, d) * 0.02)
        self.decoder = nn.TransformerDecoder(
            nn.TransformerDecoderLayer(d, cfg.heads, cfg.ffn_dim, cfg.dropout, batch_first=True),
            cfg.decoder_layers)
        self.out = nn.Linear(d, tk.VOCAB)
        self.register_buffer("causal", nn.Transformer.generate_square_subsequent_mask(
            tk.SEQ_LEN - 1), persistent=False)

    def encode(self, batch: dict) -> dict:
        """Everything up to the fused tokens; returns memory, seg logits, depth logits."""
        cfg = self.cfg
        img = batch["images"]
        b, ncam = img.shape[:2]
        depth_logits, feats = self.camera(img.flatten(0, 1))
        fs = cfg.feature_size
        depth_logits = depth_logits.view(b, ncam, cfg.n_depth, fs, fs)
        feats = feats.view(b, ncam, cfg.feat_channels, fs, fs)
        bev, _ = self.lift(depth_logits, feats, batch["intrinsics"], batch["extrinsics"])
        bev = torch.cat([bev, target_channel(batch["target"], cfg)], dim=1)
        if cfg.bev_size != cfg.bev_input_size:
            bev = F.interpolate(bev, size=(cfg.bev_input_size,) * 2, mode="bilinear",
                                align_corners=False)
        grid = self.bev(bev.contiguous(memory_format=torch.channels_last))  # (B, Cb, s, s)
        tokens = grid.flatten(2).transpose(1, 2)  # (B, T, Cb)
        motion = self.motion(batch["ego_motion"]).unsqueeze(-1).expand(-1, -1, 2)
        fused = self.encoder(torch.cat([tokens, motion], dim=-1) + self.enc_pos)
        side = cfg.token_side
        seg_in = fused[..., : cfg.resnet_widths[-1]].transpose(1, 2).reshape(b, -1, side, side)
        return {"memory": fused, "seg_logits": self.seg(seg_in), "depth_logits": depth_logits}

    def decode(self, memory: torch.Tensor, seq_in: torch.Tensor) -> torch.Tensor:
        L = seq_in.shape[1]
        x = self.embed(seq_in) + self.dec_pos[:, :L]
        y = self.decoder(x, memory, tgt_mask=self.causal[:L, :L], tgt_is_causal=True)
        return self.out(y)

    def forward(self, batch: dict) -> dict:
        out = self.encode(batch)
        out["control_logits"] = self.decode(out["memory"], batch["control_seq"][:, :-1])
        return out

    @torch.no_grad()
    def generate(self, memory: torch.Tensor, kv_cache: bool = True) -> torch.Tensor:
        """Greedy decoding of the 12 value tokens (restricted to values 0..200).

        With ``kv_cache`` each step runs the decoder on the newest token only, reusing the
        keys and values of the earlier ones (and the memory's cross-attention keys and
        values, computed once): the same tokens as re-running the whole prefix (tested)."""
        if not kv_cache:
            return self.generate_uncached(memory)
        b, n_out = memory.shape[0], tk.N_STEPS * tk.TOKENS_PER_STEP
        layers = self.decoder.layers
        h = self.cfg.heads
        dh = self.cfg.d_model // h

        def split(x):  # (B, L, d) -> (B, h, L, dh)
            return x.view(b, -1, h, dh).transpose(1, 2)

        d = self.cfg.d_model
        scale = dh ** -0.5
        plan = []  # per layer, computed once: weights with the 1/sqrt(dh) folded into q
        for layer in layers:
            if layer.norm_first:
                raise NotImplementedError("kv-cache decoding assumes post-norm layers")
            sa, ca = layer.self_attn, layer.multihead_attn
            w, bias = sa.in_proj_weight, sa.in_proj_bias
            s_qkv = torch.cat([w[:d] * scale, w[d:]]), torch.cat([bias[:d] * scale, bias[d:]])
            w, bias = ca.in_proj_weight, ca.in_proj_bias
            mem_k = split(F.linear(memory, w[d:2 * d], bias[d:2 * d])).transpose(-1, -2)
            mem_v = split(F.linear(memory, w[2 * d:], bias[2 * d:]))
            plan.append((s_qkv, (w[:d] * scale, bias[:d] * scale), mem_k, mem_v))
        cache_k = memory.new_zeros(len(layers), b, h, dh, n_out)  # keys stored transposed
        cache_v = memory.new_zeros(len(layers), b, h, n_out, dh)
        tok = torch.full((b,), tk.BOS, dtype=torch.long, device=memory.device)
        out = torch.empty(b, n_out, dtype=torch.long, device=memory.device)
        for t in range(n_out):
            x = self.embed(tok)[:, None] + self.dec_pos[:, t:t + 1]  # (B, 1, d)
            for li, layer in enumerate(layers):
                s_qkv, c_q, mem_k, mem_v = plan[li]
                q, k, v = F.linear(x, *s_qkv).view(b, 3, h, dh).unbind(1)
                cache_k[li, :, :, :, t] = k
                cache_v[li, :, :, t] = v
                # one query: plain matmuls beat the fused attention kernel's overhead
                a = torch.softmax(q[:, :, None] @ cache_k[li, :, :, :, :t + 1], -1) \
                    @ cache_v[li, :, :, :t + 1]
                x = layer.norm1(x + layer.self_attn.out_proj(a.view(b, 1, d)))
                q = F.linear(x, *c_q).view(b, h, 1, dh)
                a = torch.softmax(q @ mem_k, -1) @ mem_v
                x = layer.norm2(x + layer.multihead_attn.out_proj(a.view(b, 1, d)))
                x = layer.norm3(x + layer.linear2(layer.activation(layer.linear1(x))))
            tok = self.out(x[:, 0])[:, : tk.N_VALUES].argmax(-1)
            out[:, t] = tok
        return out

    @torch.no_grad()
    def generate_uncached(self, memory: torch.Tensor) -> torch.Tensor:
        """Greedy decoding that re-runs the decoder over the whole prefix at every step."""
        seq = torch.full((memory.shape[0], 1), tk.BOS, dtype=torch.long, device=memory.device)
        for _ in range(tk.N_STEPS * tk.TOKENS_PER_STEP):
            logits = self.decode(memory, seq)[:, -1, : tk.N_VALUES]
            seq = torch.cat([seq, logits.argmax(-1, keepdim=True)], dim=1)
        return seq[:, 1:]


def compute_loss(out: dict, batch: dict, cfg: ModelConfig) -> dict[str, torch.Tensor]:
    """control CE (PAD ignored) + segmentation CE (class weights) + depth BCE over bins."""
    logits = out["control_logits"]
    control = F.cross_entropy(logits.reshape(-1, logits.shape[-1]),
                              batch["control_seq"][:, 1:].reshape(-1), ignore_index=tk.PAD)
    w = torch.tensor(cfg.seg_weights, device=logits.device, dtype=out["seg_logits"].dtype)
    seg = F.cross_entropy(out["seg_logits"], batch["seg"], weight=w)
    dl = out["depth_logits"]  # (B,N,D,F,F)
    target = batch["depth"]  # (B,N,F,F), -1 = no label
    valid = target >= 0
    if valid.any():
        logp = dl.log_softmax(dim=2)
        log1m = torch.log1p(-logp.exp().clamp(max=1 - 1e-6))
        onehot = F.one_hot(target.clamp(min=0), cfg.n_depth).permute(0, 1, 4, 2, 3).to(dl.dtype)
        bce = -(onehot * logp + (1 - onehot) * log1m).mean(dim=2)  # (B,N,F,F)
        depth = bce[valid].mean()
    else:
        depth = dl.sum() * 0.0
    return {"loss": control + seg + depth, "control": control, "seg": seg, "depth": depth}


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def build_model(cfg: ModelConfig, weights: str | None = None) -> ParkingModel:
    model = ParkingModel(cfg)
    if weights:
        model.camera.trunk.load_pretrained(weights)
    model.camera.to(memory_format=torch.channels_last)
    model.bev.to(memory_format=torch.channels_last)
    return model


__all__ = ["ParkingModel", "build_model", "compute_loss", "pixel_to_ego", "ego_to_pixel",
           "frustum", "target_channel", "ego_to_cell", "count_parameters"]
