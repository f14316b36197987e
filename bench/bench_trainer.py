"""Trainer speed: loaders (route files, training cache), cache build rate, image resize
(torch / cv2 / PIL), where a train step's time goes, train step time and inference (AIT).

    python bench/bench_trainer.py [--threads 1] [--skip-paper] [--device cpu|cuda]
                                  [--routes DIR]   # also: cache build rate on real routes

Data: synthetic complete routes at the world's camera size (4 x 300x400, lzf chunks,
written through collector.dataset.routefile). Baselines measured in the same run: the route-file
loader for the cache loader; PIL for cv2 and torch resizing; issue 7's `cpu` config
(`cpu-v1`, kept here) for today's `cpu` step and AIT; the uncached decoder for the
KV-cache one. Targets from issue 14: cache loader >= 2000 samples/s with 0 workers, `cpu`
train step <= 15 ms per sample, `cpu` AIT <= 20 ms (with --threads 1 on the 2-core box).
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from synthroutes import extrinsics, intrinsics, make_route  # noqa: E402
from collector.dataset.routefile import list_routes  # noqa: E402
from trainer.training.cache import CachedDataset, ensure_cache  # noqa: E402
from trainer.training.config import CPU, PAPER, ModelConfig  # noqa: E402
from trainer.training.data import EpochSampler, RouteDataset  # noqa: E402
from trainer.training.model import build_model, compute_loss, count_parameters  # noqa: E402
from trainer.training.predict import Policy  # noqa: E402

# issue 7's `cpu` preset: the baseline the new one is measured against
CPU_V1 = ModelConfig(
    trunk="efficientnet-b0", trunk_width=0.5, trunk_depth=0.5,
    image_crop=256, image_size=112, aspp_channels=64, aspp_rates=(2, 4, 6), feat_channels=16,
    depth_step=0.5, bev_size=100, bev_res=0.2, target_square=4, target_jitter=2,
    bev_input_size=96, resnet_widths=(32, 64, 126), motion_hidden=(32, 64),
    heads=4, encoder_layers=2, decoder_layers=2, ffn_dim=256)


def loader_rate(ds, workers: int, batch: int = 16, seconds: float = 4.0) -> float:
    sampler = EpochSampler(len(ds), True, 0)
    dl = DataLoader(ds, batch_size=batch, sampler=sampler, num_workers=workers,
                    persistent_workers=workers > 0)
    it = iter(dl)
    next(it)  # warm-up: worker start, file open
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        try:
            b = next(it)
        except StopIteration:
            sampler.set_epoch(sampler.epoch + 1)
            it = iter(dl)
            continue
        n += b["images"].shape[0]
    return n / (time.perf_counter() - t0)


def _timeit(fn, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def resize_rates(size: int, reps: int = 40) -> dict[str, float]:
    """ms for the 4 camera crops 256 -> size, per library (antialiased downsizing)."""
    import cv2
    import torch.nn.functional as F
    from PIL import Image

    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    crop = np.ascontiguousarray(rng.integers(0, 255, (4, 300, 400, 3), np.uint8)[
        :, 22:278, 72:328])

    def pil():
        return [np.asarray(Image.fromarray(c).resize((size, size), Image.BILINEAR))
                for c in crop]

    def cv():
        return [cv2.resize(c, (size, size), interpolation=cv2.INTER_AREA) for c in crop]

    def tch():
        x = torch.from_numpy(crop).permute(0, 3, 1, 2)
        return F.interpolate(x, size=(size, size), mode="bilinear", antialias=True).contiguous()

    return {k: _timeit(f, reps) * 1000 for k, f in (("PIL", pil), ("cv2", cv), ("torch", tch))}


def codec_rates(reps: int = 10) -> dict[str, float]:
    """ms to PNG-encode and -decode one 300x400 camera image, PIL vs cv2."""
    import cv2
    from PIL import Image

    rng = np.random.default_rng(0)
    img = (rng.integers(0, 40, (300, 400, 3)) + np.arange(400)[None, :, None] // 3).astype(
        np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, "png", compress_level=1)
    png = buf.getvalue()
    arr = np.frombuffer(png, np.uint8)
    return {
        "PIL encode": _timeit(lambda: Image.fromarray(img).save(io.BytesIO(), "png",
                                                                compress_level=1), reps),
        "cv2 encode": _timeit(lambda: cv2.imencode(".png", img,
                                                   [cv2.IMWRITE_PNG_COMPRESSION, 1]), reps),
        "PIL decode": _timeit(lambda: np.asarray(Image.open(io.BytesIO(png)).convert("RGB")),
                              reps),
        "cv2 decode": _timeit(lambda: cv2.imdecode(arr, cv2.IMREAD_COLOR), reps),
    }


def batch_of(ds, n: int, device) -> dict:
    samples = [ds[(i % len(ds), 0)] for i in range(n)]
    return {k: torch.stack([s[k] for s in samples]).to(device) for k in samples[0]}


def step_time(cfg, ds, batch: int, device, reps: int) -> tuple[float, float]:
    """(wall s, this thread's CPU s) of one optimiser step, the least disturbed of reps.

    On the shared 2-core machine the wall time includes waiting for a core; with one
    thread the CPU time is what the step itself costs."""
    torch.manual_seed(0)
    model = build_model(cfg).to(device).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    b = batch_of(ds, batch, device)
    times, cpu = [], []
    for i in range(reps + 1):
        t0, c0 = time.perf_counter(), time.thread_time()
        loss = compute_loss(model(b), b, cfg)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i:
            times.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
    return float(np.min(times)), float(np.min(cpu))


def step_profile(cfg, ds, batch: int, device) -> tuple[dict[str, float], float, float]:
    """Forward ms per sample by part (module wall time), and forward / backward totals."""
    torch.manual_seed(0)
    model = build_model(cfg).to(device).train()
    b = batch_of(ds, batch, device)
    parts = {"trunk": model.camera.trunk, "aspp+fuse": None, "lift-splat": model.lift,
             "bev encoder": model.bev, "transformer encoder": model.encoder,
             "seg head": model.seg, "decoder": model.decoder}
    spent: dict[str, float] = {}

    def wrap(name, mod):
        fwd = mod.forward

        def timed(*a, **k):
            if device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            r = fwd(*a, **k)
            if device.type == "cuda":
                torch.cuda.synchronize()
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - t0
            return r
        mod.forward = timed

    for name, mod in parts.items():
        if mod is not None:
            wrap(name, mod)
    wrap("camera", model.camera)
    best = None
    for _ in range(3):
        spent.clear()
        t0 = time.perf_counter()
        loss = compute_loss(model(b), b, cfg)["loss"]
        t1 = time.perf_counter()
        loss.backward()
        if device.type == "cuda":
            torch.cuda.synchronize()
        t2 = time.perf_counter()
        if best is None or t2 - t0 < best[1] + best[2]:
            out = dict(spent)
            best = (out, t1 - t0, t2 - t1)
    out, fw, bw = best
    out["aspp+fuse"] = out.pop("camera") - out["trunk"]
    return {k: v / batch * 1000 for k, v in out.items()}, fw / batch * 1000, bw / batch * 1000


def make_policy(cfg, tmp: Path, device: str) -> Policy:
    torch.manual_seed(0)
    model = build_model(cfg)
    ck = tmp / f"{cfg.trunk}-{cfg.image_size}-{cfg.bev_size}.pt"
    torch.save({"model": model.state_dict(), "model_config": cfg.to_dict(), "step": 0}, ck)
    return Policy(ck, device=device)


def ait(pol: Policy, reps: int) -> tuple[float, float]:
    """(median wall s, median thread CPU s) of Policy.predict."""
    rng = np.random.default_rng(0)
    obs = {"images": rng.integers(0, 255, (4, 300, 400, 3), dtype=np.uint8),
           "intrinsics": intrinsics(300, 400), "extrinsics": extrinsics(),
           "target_ego": np.array([4.0, -2.0, 1.57]), "ego_motion": np.array([3.0, 0.1, 0.0])}
    for _ in range(3):
        pol.predict(obs)
    pol.ait_s.clear()
    cpu = []
    for _ in range(reps):
        c0 = time.thread_time()
        pol.predict(obs)
        cpu.append(time.thread_time() - c0)
    return float(np.median(pol.ait_s)), float(np.median(cpu))


def decode_ms(pol: Policy, kv: bool, reps: int = 20) -> float:
    mem = torch.randn(1, pol.cfg.n_tokens, pol.cfg.d_model, device=pol.device)
    with torch.inference_mode():
        return _timeit(lambda: pol.model.generate(mem, kv_cache=kv), reps) * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--routes", help="a folder of real route files: cache build rate on them")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    print(f"torch {torch.__version__}, {args.threads} threads, device {device}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        paths = [make_route(tmp / f"r{i}.h5", n_frames=40, seed=i, h=300, w=400)
                 for i in range(2)]
        # ---- loaders ------------------------------------------------------------------
        ds = RouteDataset(paths, CPU, train=True)
        cds = CachedDataset(paths, CPU, train=True, cache_dir=tmp / "cache", log=None)
        st = cds.build_stats
        print(f"cache build (synthetic 4 x 300x400 routes): {st['frames']} frames in "
              f"{st['seconds']:.2f} s, {st['frames_per_s']:.0f} frames/s")
        if args.routes:
            real = list_routes(args.routes)
            _, st = ensure_cache(real, CPU, tmp / "cache-real", log=None)
            print(f"cache build ({len(real)} route files under {args.routes}): {st['frames']} "
                  f"frames in {st['seconds']:.2f} s, {st['frames_per_s']:.0f} frames/s")
        r0, c0 = loader_rate(ds, 0), loader_rate(cds, 0)
        r2, c2 = loader_rate(ds, 2), loader_rate(cds, 2)
        print(f"loader cpu config, route files: 0 workers {r0:.0f} samples/s, 2 workers "
              f"{r2:.0f} samples/s")
        print(f"loader cpu config, cache: 0 workers {c0:.0f} samples/s (x{c0 / r0:.1f} of route "
              f"files; target 2000), 2 workers {c2:.0f} samples/s")
        # ---- images ---------------------------------------------------------------------
        for size in sorted({CPU.image_size, CPU_V1.image_size}):
            rz = resize_rates(size)
            print(f"resize 4 crops 256 -> {size} px: PIL {rz['PIL']:.2f} ms, cv2 INTER_AREA "
                  f"{rz['cv2']:.2f} ms (x{rz['PIL'] / rz['cv2']:.1f} of PIL), torch antialias "
                  f"{rz['torch']:.2f} ms (x{rz['PIL'] / rz['torch']:.1f} of PIL; the one used)")
        cr = codec_rates()
        print(f"PNG 300x400 (level 1): encode PIL {cr['PIL encode'] * 1000:.2f} ms, cv2 "
              f"{cr['cv2 encode'] * 1000:.2f} ms (x{cr['PIL encode'] / cr['cv2 encode']:.1f}); "
              f"decode PIL {cr['PIL decode'] * 1000:.2f} ms, cv2 {cr['cv2 decode'] * 1000:.2f} "
              f"ms (x{cr['PIL decode'] / cr['cv2 decode']:.1f})")
        # ---- where a cpu step's time goes -----------------------------------------------
        parts, fw, bw = step_profile(CPU, cds, 16, device)
        print(f"cpu step profile, ms/sample at batch 16: forward {fw:.1f} ("
              + ", ".join(f"{k} {v:.1f}" for k, v in parts.items())
              + f"), backward + loss {bw:.1f}")
        # ---- train step and AIT ---------------------------------------------------------
        configs = [("cpu-v1", CPU_V1, 16), ("cpu", CPU, 16)]
        if not args.skip_paper:
            configs.append(("paper", PAPER, 2))
        base = None
        for name, cfg, batch in configs:
            dsc = cds if cfg is CPU else CachedDataset(paths[:1], cfg, train=True,
                                                       cache_dir=tmp / "cache", log=None)
            reps = 1 if name == "paper" and device.type == "cpu" else (8 if name == "cpu" else 3)
            wall, cpu = step_time(cfg, dsc, batch, device, reps)
            pol = make_policy(cfg, tmp, args.device)
            a, a_cpu = ait(pol, 30 if name != "paper" else 5)
            per, per_cpu = wall / batch, cpu / batch
            base = base or (per, a)
            target = {"cpu": "; target 15", "cpu-v1": "; baseline"}.get(name, "")
            aim = "; target 20" if name == "cpu" else ""
            print(f"{name:6s}: {count_parameters(pol.model) / 1e6:.2f} M params, train step "
                  f"{wall * 1000:.0f} ms at batch {batch} = {per * 1000:.1f} ms/sample, CPU "
                  f"time {per_cpu * 1000:.1f} ms/sample (x{base[0] / per:.1f} faster than "
                  f"cpu-v1{target}); AIT {a * 1000:.1f} ms, CPU time {a_cpu * 1000:.1f} ms "
                  f"(x{base[1] / a:.1f} faster than cpu-v1{aim})")
            if name == "cpu":
                kv, full = decode_ms(pol, True), decode_ms(pol, False)
                print(f"cpu decoder, 12 tokens: KV cache {kv:.1f} ms, uncached {full:.1f} ms "
                      f"(x{full / kv:.1f})")


if __name__ == "__main__":
    main()
