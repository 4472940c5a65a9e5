"""A small Trainer: AdamW, EMA, gradient clipping, LR warm-up, bfloat16 autocast, DDP, exact resume.

Data are keyed by the global sample number: sample g of the run draws its shape and its fresh
reference points from an RNG seeded with (data seed, g). Every rank and every DataLoader worker
therefore draws what it would have drawn in an uninterrupted run, which is what makes `--resume`
exact without replaying data.

Checkpoints are written every train.save_minutes of wall time (and every train.save_every steps) as
well as at the end, each by an atomic rename, so a run killed at any moment (kill -9 mid-save too)
resumes with `--resume` from its last save and ends with the weights of an uninterrupted run.
"""
from __future__ import annotations

import copy
import json
import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from pdt.checkpoint import load_checkpoint, load_weights, non_finite, save_checkpoint, split_prefix
from pdt.config import Config
from pdt.data.dataset import ShapeDataset
from pdt.data.sources import load_shapes
from pdt.diffusion.precond import eps_model
from pdt.errors import PdtError
from pdt.geometry.io import remove_stale_temporaries
from pdt.models import fused_attention
from pdt.pipeline import build_diffusion, build_model

__all__ = ["CHECKPOINT_NAME", "Trainer", "build_diffusion", "build_model", "build_shapes", "load_shapes"]

CHECKPOINT_NAME = "checkpoint.safetensors"


class KeyedSamples(Dataset):
    """Global sample number g -> one training example, drawn with numpy RNG seeded by (seed, g)."""

    def __init__(self, shapes: ShapeDataset, seed: int):
        self.shapes, self.seed = shapes, seed

    def __len__(self) -> int:
        return 2**62

    def __getitem__(self, g: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng([self.seed, int(g)])
        return self.shapes.draw(int(rng.integers(len(self.shapes.shapes))), rng)


class _Range(torch.utils.data.Sampler):
    """Global sample numbers of this rank, from step `start` on: step k, slot j -> (k * world + rank) * B + j."""

    def __init__(self, start: int, stop: int, batch: int, rank: int, world: int):
        self.start, self.stop, self.batch, self.rank, self.world = start, stop, batch, rank, world

    def __iter__(self):
        for k in range(self.start, self.stop):
            base = (k * self.world + self.rank) * self.batch
            yield from range(base, base + self.batch)

    def __len__(self) -> int:
        return (self.stop - self.start) * self.batch


def build_shapes(cfg: Config, progress: bool = False) -> ShapeDataset:
    d = cfg.data
    shapes = load_shapes(cfg, progress)
    scale = (d.scale_min, d.scale_max) if (d.scale_min, d.scale_max) != (1.0, 1.0) else None
    return ShapeDataset(shapes, d.num_points, seed=d.seed, rotate_up=d.rotate_up, scale_range=scale,
                        reference=d.reference, stretch=d.stretch, mirror=d.mirror)


def _prepare_fused_attention(report: bool) -> None:
    """Build pdt's fused bfloat16 attention backward before the first step (once per machine)."""
    if report and fused_attention.native_bfloat16() is False:
        print("note: this CPU has no bfloat16 hardware (AMX or AVX512-BF16): torch emulates it, and bfloat16 "
              "training runs slower than float32 here (train.precision=float32)", file=sys.stderr)
    start = time.perf_counter()
    used = fused_attention.prepare()
    took = time.perf_counter() - start
    if report and used and took > 2:
        print(f"built pdt's fused bfloat16 attention backward in {took:.0f} s (cached for later runs)",
              file=sys.stderr)


class Trainer:
    def __init__(self, cfg: Config, out_dir: str | Path, device: str = "cpu", resume: bool = False,
                 progress: bool = True, shapes: ShapeDataset | None = None):
        self.cfg, self.out_dir, self.progress = cfg, Path(out_dir), progress
        self.rank, self.world, self.device = _init_distributed(device)
        torch.manual_seed(cfg.train.seed)  # identical initial weights on every rank
        self.model = build_model(cfg).to(self.device)
        self.ema = copy.deepcopy(self.model).requires_grad_(False)
        self.net = self.model
        if self.world > 1:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, device_ids=ids)
        self.opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
        self.diffusion = build_diffusion(cfg)
        self.shapes = shapes if shapes is not None else build_shapes(cfg, progress and self.rank == 0)
        self.step = 0
        if self.rank == 0:  # what a run killed mid-save left here (temporary files of dead processes)
            remove_stale_temporaries(self.out_dir)
        if cfg.train.precision == "bfloat16" and self.device.type == "cpu":
            _prepare_fused_attention(progress and self.rank == 0)
        if cfg.train.init and not resume:
            _, tensors, _ = load_checkpoint(cfg.train.init)
            weights = split_prefix(tensors, "ema.")
            load_weights(self.model, weights, cfg.train.init, cfg.preset)
            load_weights(self.ema, weights, cfg.train.init, cfg.preset)
        if resume:
            path = self.out_dir / CHECKPOINT_NAME
            if not path.exists():
                raise PdtError(f"--resume: no checkpoint at {path}")
            self.load_state(path)

    # --- one optimisation step -------------------------------------------------------------
    def lr_at(self, step: int) -> float:
        tc = self.cfg.train
        w, d = tc.warmup_steps, tc.decay_steps
        factor = min(1.0, (step + 1) / w) if w > 0 else 1.0
        if d > 0:  # 1 until steps - d, then linearly down to 1/d at the last step
            factor *= min(1.0, max(0.0, (tc.steps - step) / d))
        return tc.lr * factor

    def train_step(self, batch: dict[str, torch.Tensor]) -> float:
        tc = self.cfg.train
        ref = batch["ref"].to(self.device)
        normals = batch["normals"].to(self.device)
        x0 = batch["x0"].to(self.device) * self.cfg.diffusion.scale  # diffusion frame
        g = torch.Generator().manual_seed(_mix(tc.seed, self.step, self.rank))
        t = torch.randint(0, self.diffusion.T, (x0.shape[0],), generator=g).to(self.device)
        noise = torch.randn(x0.shape, generator=g).to(self.device)
        for group in self.opt.param_groups:
            group["lr"] = self.lr_at(self.step)
        autocast = (torch.autocast(self.device.type, dtype=torch.bfloat16)
                    if tc.precision == "bfloat16" else nullcontext())
        with autocast:
            if self.cfg.model.kind == "regression":  # the feed-forward baseline: F(p) directly, same MSE
                loss = torch.nn.functional.mse_loss(self.net(ref, normals).float(), x0)
            else:
                eps = eps_model(self.net, self.diffusion, self.cfg)  # the head as eps (model.output)
                loss = self.diffusion.loss(lambda x_t, tt: eps(x_t, tt, ref=ref, normals=normals), x0, t, noise,
                                           weighting=tc.loss_weighting, snr_gamma=tc.snr_gamma,
                                           sigma_data=self.cfg.model.sigma_data)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if tc.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), tc.grad_clip)
        self.opt.step()
        self._update_ema()
        self.step += 1
        return float(loss.detach())

    @torch.no_grad()
    def _update_ema(self) -> None:
        decay = min(self.cfg.train.ema_decay, (1 + self.step) / (10 + self.step))
        for e, p in zip(self.ema.parameters(), self.model.parameters()):
            e.mul_(decay).add_(p.detach(), alpha=1 - decay)

    # --- the loop ---------------------------------------------------------------------------
    def fit(self) -> Path:
        tc = self.cfg.train
        loader = DataLoader(KeyedSamples(self.shapes, self.cfg.data.seed), batch_size=tc.batch_size,
                            sampler=_Range(self.step, tc.steps, tc.batch_size, self.rank, self.world),
                            num_workers=self.cfg.data.workers, persistent_workers=False)
        main = self.rank == 0
        if main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.out_dir / "log.jsonl", "a") if main else None
        tb = _tensorboard(self.out_dir) if main and tc.tensorboard else None
        bar = tqdm(total=tc.steps, initial=self.step, desc="train", disable=not (main and self.progress),
                   dynamic_ncols=True)
        start, last_t, last_step, losses = time.time(), time.time(), self.step, []
        last_save = time.monotonic()
        for batch in loader:
            losses.append(self.train_step(batch))
            bar.update(1)
            stop_early = tc.max_minutes > 0 and (time.time() - start) > 60 * tc.max_minutes
            if self.step % tc.log_every == 0 or self.step == tc.steps or stop_early:
                now = time.time()
                rate = (self.step - last_step) * tc.batch_size * self.world / max(now - last_t, 1e-9)
                rec = {"step": self.step, "loss": float(np.mean(losses)), "lr": self.lr_at(self.step - 1),
                       "shapes_per_s": rate, "points_per_s": rate * self.cfg.data.num_points,
                       "elapsed_s": now - start}
                if main:
                    log.write(json.dumps(rec) + "\n")
                    log.flush()
                    bar.set_postfix(loss=f"{rec['loss']:.4f}")
                    if tb is not None:
                        for k in ("loss", "lr", "shapes_per_s"):
                            tb.add_scalar(k, rec[k], self.step)
                last_t, last_step, losses = now, self.step, []
            on_step = bool(tc.save_every) and self.step % tc.save_every == 0
            on_time = tc.save_minutes > 0 and time.monotonic() - last_save >= 60 * tc.save_minutes
            last = stop_early or self.step >= tc.steps  # saved after the loop anyway
            if main and (on_step or on_time) and not last:
                self.save()
                last_save = time.monotonic()  # the next save_minutes count from the end of this save
            if main and on_step and tc.snapshots:
                self.save(self.out_dir / f"checkpoint-step{self.step}.safetensors")
            if stop_early:
                break
        bar.close()
        path = self.out_dir / CHECKPOINT_NAME
        if main:
            self.save(path)
            log.close()
            if tb is not None:
                tb.close()
        if self.world > 1:
            dist.barrier()
        return path

    # --- checkpoints ------------------------------------------------------------------------
    def save(self, path: Path | None = None) -> Path:
        path = path or self.out_dir / CHECKPOINT_NAME
        tensors = {f"model.{k}": v for k, v in self.model.state_dict().items()}
        tensors.update({f"ema.{k}": v for k, v in self.ema.state_dict().items()})
        params = list(self.model.parameters())
        index = {id(p): i for i, p in enumerate(params)}
        opt_state = self.opt.state_dict()
        for i, s in opt_state["state"].items():
            for name, v in s.items():
                tensors[f"optim.{i}.{name}"] = v if torch.is_tensor(v) else torch.tensor(v)
        tensors["rng.torch"] = torch.get_rng_state()
        bad = non_finite(tensors)
        if bad:  # keep the last good checkpoint rather than overwrite it with weights no one can load
            raise PdtError(f"training diverged by step {self.step}: tensor {bad[0]} holds NaN or infinite values; "
                           f"{path} was not written (an existing one is the last good save)")
        groups = [{k: v for k, v in g.items() if k != "params"} for g in opt_state["param_groups"]]
        state = {"step": self.step, "optim_groups": groups, "num_params": len(index)}
        return save_checkpoint(path, self.cfg, tensors, state)

    def load_state(self, path: Path) -> None:
        cfg, tensors, state = load_checkpoint(path)
        if state.get("inference_only"):
            raise PdtError(f"--resume: checkpoint {path} holds inference weights only (pdt export); resume from "
                           "the training checkpoint it was exported from")
        if cfg.model != self.cfg.model or cfg.diffusion != self.cfg.diffusion:
            raise PdtError(f"--resume: checkpoint {path} was trained with another model or diffusion config "
                           f"(preset {cfg.preset!r}); use the same config to resume")
        load_weights(self.model, split_prefix(tensors, "model."), path, cfg.preset)
        load_weights(self.ema, split_prefix(tensors, "ema."), path, cfg.preset)
        opt_state = {"state": {}, "param_groups": []}
        for key, v in split_prefix(tensors, "optim.").items():
            i, name = key.split(".", 1)
            opt_state["state"].setdefault(int(i), {})[name] = v
        groups = state["optim_groups"]
        ids = list(range(len(list(self.model.parameters()))))
        opt_state["param_groups"] = [dict(g, params=ids) for g in groups]
        self.opt.load_state_dict(opt_state)
        torch.set_rng_state(tensors["rng.torch"])
        self.step = int(state["step"])


def _mix(*ints: int) -> int:
    return int(np.random.SeedSequence(list(ints)).generate_state(1, dtype=np.uint64)[0] & ((1 << 63) - 1))


def _init_distributed(device: str) -> tuple[int, int, torch.device]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if device == "cuda" and not torch.cuda.is_available():
        raise PdtError("--device cuda: no CUDA device is available (install a CUDA build of torch)")
    if world <= 1:
        return 0, 1, torch.device(device)
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device == "cuda" else "gloo")
    rank = dist.get_rank()
    if device == "cuda":
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        return rank, world, torch.device("cuda", local)
    return rank, world, torch.device("cpu")


def _tensorboard(out_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise PdtError("train.tensorboard=true needs the tensorboard extra: pip install 'pdt[tensorboard]'") from None
    return SummaryWriter(str(out_dir / "tensorboard"))
