"""`python -m bipose_torch.train`: trains the bipose network with DistributedDataParallel, on
safetensors shards (:mod:`.data`), writing bipose checkpoints that `bipose eval` / `bipose infer`
load.

Like bipose's trainer (`crates/app/src/train.rs`): one optimiser step per `accumulate` samples
(the model config's effective batch), the samples' losses and gradients **summed**; Adam with
bipose's exact update (:mod:`.optim`); the step schedule `lr(e) = lr · f_k` over the milestones
(default bipose's / the paper's `0:1, 10:0.3, 20:0.1, 30:0.03, 40:0.01`), an optional linear
warm-up over the first steps and an optional global gradient-norm clip. The sample order of an
epoch is a seeded permutation of the shards' samples. After every epoch `OUT/last/` is replaced
atomically (config, weights, Adam state, objects, state.json); `--resume` continues from it.

With W processes each step's `accumulate` samples are split into W equal parts (`accumulate`
must be divisible by W); DDP averages gradients, which are scaled back by W to the sum, so W
processes compute the same steps as one.

Launch: `torchrun --nproc_per_node W -m bipose_torch.train ...` (reads RANK / WORLD_SIZE /
LOCAL_RANK), or `--spawn W` (torch.multiprocessing, e.g. where torchrun is unavailable), or a
single process.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import List, Optional

import numpy as np
import torch
import torch.distributed as dist

from . import config as C
from .checkpoint import load_checkpoint, save_checkpoint
from .data import ShardSet
from .losses import LOSS_NAMES, batch_loss
from .network import BiPoseNet
from .optim import Adam

DEFAULT_MILESTONES = "0:1,10:0.3,20:0.1,30:0.03,40:0.01"


def lr_at(args, epoch: int, global_step: int) -> float:
    f = 1.0
    for e, v in sorted(args.milestones):
        if e <= epoch:
            f = v
    base = float(np.float32(args.lr) * np.float32(f))
    w = args.warmup_steps
    if w and global_step < w:
        return float(np.float32(base) * np.float32(global_step + 1) / np.float32(w))
    return base


def parse_milestones(s: str):
    out = []
    for part in s.split(","):
        if part.strip():
            e, f = part.split(":")
            out.append((int(e), float(f)))
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bipose_torch.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--shards", required=True, help="a folder of *.safetensors shards, or a glob")
    ap.add_argument("--objects", help="objects.json (default: the shards' folder's, or the --init checkpoint's)")
    ap.add_argument("--out", required=True, help="the run folder; checkpoints go to OUT/last/")
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--config", help="a model config JSON, or a preset name (tiny, small, cpu, paper)")
    src.add_argument("--init", help="start from this checkpoint's config and weights (fresh optimiser)")
    ap.add_argument("--resume", action="store_true", help="continue from OUT/last/ (weights, Adam state, counters)")
    ap.add_argument("--epochs", type=int, default=50)
    ap.add_argument("--max-steps", type=int, default=0, help="stop after this many optimiser steps (0: no limit)")
    ap.add_argument("--samples-per-epoch", type=int, default=0, help="0: every shard sample once")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--milestones", type=parse_milestones, default=parse_milestones(DEFAULT_MILESTONES), help="epoch:factor,...")
    ap.add_argument("--warmup-steps", type=int, default=0)
    ap.add_argument("--grad-clip", type=float, default=0.0, help="global gradient-norm clip (0: off)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--spawn", type=int, default=0, help="start this many processes with torch.multiprocessing")
    ap.add_argument("--port", type=int, default=29511, help="rendezvous port for --spawn")
    ap.add_argument("--quiet", action="store_true")
    return ap


def _objects(args, init_ck) -> List[dict]:
    path = args.objects
    if path is None:
        cand = os.path.join(args.shards if os.path.isdir(args.shards) else os.path.dirname(args.shards), "objects.json")
        if os.path.exists(cand):
            path = cand
    if path is not None:
        with open(path) as f:
            return json.load(f)
    if init_ck is not None:
        return init_ck.objects
    raise SystemExit("no objects: pass --objects objects.json")


def run(rank: int, world: int, args) -> Optional[dict]:
    """The training loop of one process. Returns the final state (rank 0)."""
    device = torch.device(args.device if args.device == "cpu" else f"cuda:{int(os.environ.get('LOCAL_RANK', rank))}")
    if args.device == "cuda":
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if args.device == "cuda" else "gloo", rank=rank, world_size=world)
    last = os.path.join(args.out, "last")
    init_ck = None
    config_text = None
    if args.resume:
        init_ck = load_checkpoint(last)
    elif args.init:
        init_ck = load_checkpoint(args.init)
    if init_ck is not None:
        cfg, net, config_text = init_ck.cfg, init_ck.net, init_ck.config_text
    else:
        if args.config is None:
            raise SystemExit("one of --config, --init or --resume is needed")
        cfg = C.load_config(args.config) if os.path.exists(args.config) else C.preset(args.config)
        torch.manual_seed(args.seed)
        net = BiPoseNet(cfg)
    net.to(device).train()
    objects = _objects(args, init_ck)
    by_id = {int(o["obj_id"]): o for o in objects}
    class_of = {int(o): i for i, o in enumerate(cfg["object_ids"])}
    data = ShardSet(args.shards)
    per_epoch = args.samples_per_epoch or len(data)
    acc = max(1, int(cfg["accumulate"]))
    if acc % world != 0:
        raise SystemExit(f"accumulate = {acc} is not divisible by {world} processes")
    local = acc // world
    adam = Adam(net.named_parameters(), lr=args.lr)
    state = {"epochs_done": 0, "global_step": 0, "best_val_ad_pct": None, "best_epoch": None, "seed": args.seed}
    if args.resume:
        adam.load_bipose_state(os.path.join(last, "optimizer.safetensors"))
        state.update({k: v for k, v in (init_ck.state or {}).items() if k != "partial_epoch"})
    model = net
    if world > 1:
        model = torch.nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if args.device == "cuda" else None, broadcast_buffers=False)
    steps_done = 0
    for epoch in range(state["epochs_done"], args.epochs):
        g = np.random.default_rng([args.seed, epoch])
        order = g.permutation(len(data))
        order = np.resize(order, per_epoch) if per_epoch > len(data) else order[:per_epoch]
        sums = {k: 0.0 for k in LOSS_NAMES}
        seen, t0 = 0, time.time()
        for start in range(0, per_epoch - acc + 1, acc):
            if args.max_steps and steps_done >= args.max_steps:
                break
            idx = order[start + rank * local : start + (rank + 1) * local]
            inp, samples = data.batch(idx, by_id, class_of, device)
            adam.zero_grad(set_to_none=True)
            out = model(**inp)
            loss, parts = batch_loss(cfg, out, samples, epoch)
            loss.backward()
            if world > 1:
                for p in net.parameters():
                    if p.grad is not None:
                        p.grad.mul_(world)
            if args.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(net.parameters(), args.grad_clip)
            adam.step(lr=lr_at(args, epoch, state["global_step"]))
            state["global_step"] += 1
            steps_done += 1
            for p in parts:
                for k in LOSS_NAMES:
                    sums[k] += p[k]
            seen += len(parts)
        if args.max_steps and steps_done >= args.max_steps and seen == 0:
            break
        state["epochs_done"] = epoch + 1
        if rank == 0:
            save_checkpoint(last, net, cfg, objects, state, adam, config_text=config_text)
            if not args.quiet:
                mean = {k: round(v / max(seen, 1), 6) for k, v in sums.items()}
                print(json.dumps({"epoch": epoch, "steps": state["global_step"], "lr": lr_at(args, epoch, state["global_step"]),
                                  "seconds": round(time.time() - t0, 2), "rank0_loss": mean}), flush=True)
        if world > 1:
            dist.barrier()
        if args.max_steps and steps_done >= args.max_steps:
            break
    if world > 1:
        dist.destroy_process_group()
    return state if rank == 0 else None


def _spawned(rank: int, world: int, args) -> None:
    os.environ.setdefault("MASTER_ADDR", "127.0.0.1")
    os.environ.setdefault("MASTER_PORT", str(args.port))
    torch.set_num_threads(max(1, torch.get_num_threads() // world))
    run(rank, world, args)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.spawn and args.spawn > 1:
        import torch.multiprocessing as mp

        mp.spawn(_spawned, args=(args.spawn, args), nprocs=args.spawn, join=True)
        return 0
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if args.device == "cuda" else "gloo", init_method="env://")
    run(rank, world, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
