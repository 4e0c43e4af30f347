"""Training (supplementary B.2, scaled to our budget): short autoregressive rollouts with scheduled sampling.

Each sample starts at a dataset row and runs `--steps` transitions. At every step the intention is recomputed
from the current state and the sample's pseudo-goals, the encoder sees the ground-truth δ, the decoder predicts
δ̂, and the update of FORMAT.md (in torch, differentiable) gives the next state. The next input is the
prediction with probability p_ar (0 while teacher forcing, ramped, then 1 = free running) and the ground truth
otherwise. Losses: MSE on standardised δ, β·KL with free bits, and world joint-position MSE after the update
(all joints, plus the controlled joints again).
"""

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from . import features as F
from .data import FEET, SPLITS, STATS_KEYS, Dataset, sample_goals
from .distributed import Ranks, autocast_networks, uses_bf16
from .foot_skate import one_step_foot_skate, walking_rows
from .model import DEFAULT_CONFIG, Comet, parameter_count
from .rollout import Feedback


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="Train the COMET conditional VAE on a `comet prep` dataset.")
    p.add_argument("--data", required=True, help="dataset folder written by `comet prep`")
    p.add_argument("--out", required=True, help="checkpoint folder (last.pt, args.json, log.jsonl)")
    p.add_argument("--epochs", type=float, default=10.0, help="planned epochs (one epoch = as many transitions as training rows)")
    p.add_argument("--max-minutes", type=float, default=0.0, help="stop (and checkpoint) after this many minutes; 0 = no limit")
    p.add_argument(
        "--stop-minutes",
        type=float,
        default=0.0,
        help="stop (and checkpoint) at this many training minutes without changing the schedules, which "
        "--max-minutes sets; 0 = at --max-minutes",
    )
    p.add_argument(
        "--batch",
        type=int,
        default=512,
        help="rollouts per iteration over all processes (the global batch): under torchrun each of N processes "
        "runs batch / N of them, so the recipe and its iterations per epoch do not depend on N",
    )
    p.add_argument(
        "--lr",
        type=float,
        default=1e-4,
        help="Adam learning rate at --batch, used as given for any number of processes (the global batch is "
        "the same); when raising --batch, scale it by hand (models/README.md)",
    )
    p.add_argument("--steps", type=int, default=10, help="transitions per rollout (scheduled-sampling horizon)")
    p.add_argument(
        "--steps-from",
        type=int,
        help="rollouts this long while teacher-forced, growing linearly to --steps over the ramp (teacher-forced "
        "steps are one-step samples of consecutive frames: short windows make more updates of the same work)",
    )
    p.add_argument("--tf-until", type=float, default=0.2, help="fraction of the epochs trained with teacher forcing")
    p.add_argument(
        "--p-ar-final",
        type=float,
        default=1.0,
        help="share of steps that feed back the model's own state once the ramp is over (1 = free running; "
        "below 1 the rest stay teacher-forced, which keeps each step accurate on the data's poses)",
    )
    p.add_argument("--ramp-until", type=float, default=0.6, help="fraction at which free running is reached")
    p.add_argument("--decay-from", type=float, default=0.8, help="fraction after which lr decays linearly to 10 %%")
    p.add_argument("--beta", type=float, default=1e-2)
    p.add_argument(
        "--prior-z-frac",
        type=float,
        default=0.0,
        help="share of samples whose decoder gets z ~ N(0, I) instead of the posterior sample, so the intention, "
        "not z, must carry where the motion goes (as at run time)",
    )
    p.add_argument(
        "--drift-pool",
        type=int,
        default=0,
        help="free-running rollouts (z ~ N(0, I); goal-free unless --drift-goal-frac) kept across iterations, so "
        "they drift as long runs do; their frames get the ground loss. 0 = off",
    )
    p.add_argument(
        "--drift-from",
        type=float,
        default=0.0,
        help="fraction of the run after which the drift pool trains: an untrained decoder's long runs leave the "
        "data's heights by metres, and their ground loss would drown the rollouts' reconstruction",
    )
    p.add_argument("--drift-steps", type=int, default=10, help="frames the drift pool advances (with gradients) per iteration")
    p.add_argument("--drift-life-s", type=float, default=20.0, help="mean life of a drift rollout before it restarts from data, seconds")
    p.add_argument(
        "--drift-long-frac",
        type=float,
        default=0.0,
        help="share of the drift pool that lives --drift-long-life-s instead: with lives of seconds no rollout sees "
        "the states of a minute-long run, where an unguided body drifts off the floor",
    )
    p.add_argument("--drift-long-life-s", type=float, default=120.0, help="mean life of the long-lived share, seconds")
    p.add_argument(
        "--drift-lost-m",
        type=float,
        default=0.0,
        help="a drift rollout whose lowest foot joint is farther than this from the floor (m) restarts from data: its "
        "ground loss would drown the rest (0: never)",
    )
    p.add_argument(
        "--drift-pose-frac",
        type=float,
        default=0.0,
        help="share of the drift walkers' goals that are a whole pose: the six controllable joints of a training "
        "row, set down with the pelvis 0-2 m away facing a random way (in-betweening and the multi-joint protocol "
        "ask for these); the walker goes onto the pelvis goal and the reach loss charges the other five joints",
    )
    p.add_argument(
        "--drift-pose-reach-frac",
        type=float,
        default=0.0,
        help="share of the whole-pose goals taken from the reach windows' goal frames (a hand at the top or bottom "
        "of a reach, see --reach-frac) instead of any training row, most of which hold the hands down; from the "
        "page's start, whose clip waves the right hand, a left-hand-up keyframe raised the right hand",
    )
    p.add_argument(
        "--hands-when-asked",
        action="store_true",
        help="a sample whose wrist rises 0.3 m or more within its window has that wrist's goal (at the goal frame): "
        "a hand never rises without one, so a pelvis goal alone does not raise the hands",
    )
    p.add_argument(
        "--drift-reach-start-frac",
        type=float,
        default=0.0,
        help="share of the drift pool's restarts from a reach (--reach-frac's windows: a hand about to rise, or at "
        "its top), a walker among them with a pelvis goal: from the raise-hands clips' starts the plain step raised "
        "the hands and stood, whatever the pelvis goal",
    )
    p.add_argument(
        "--drift-perturb-m",
        type=float,
        default=0.0,
        help="a restarted drift rollout starts this far (uniform, up or down) off its data height, so the pool "
        "always holds states on both sides of the floor",
    )
    p.add_argument(
        "--drift-goal-frac",
        type=float,
        default=0.0,
        help="share of the drift pool that walks toward pelvis goals (1-3 m away, a new one every "
        "--drift-goal-every-s), as the long runs and the app do",
    )
    p.add_argument("--drift-goal-every-s", type=float, default=4.0, help="a drift goal is replaced this often, seconds")
    p.add_argument(
        "--drift-wrist-frac",
        type=float,
        default=0.0,
        help="share of the drift walkers' goals that are a wrist goal (0.5-3 m away at 0.5-1.8 m height, as the "
        "single-joint protocol asks) instead of a pelvis goal: the walker must walk until the hand can reach",
    )
    p.add_argument(
        "--drift-rest-frac",
        type=float,
        default=0.0,
        help="share of drift restarts from a clip's first frame (most clips start at rest, as the app and the "
        "evaluation do), so the first steps out of a standing pose get the ground loss too",
    )
    p.add_argument("--w-ground", type=float, default=100.0, help="weight of the ground loss on the drift pool (m²)")
    p.add_argument(
        "--drift-skip",
        type=int,
        default=0,
        help="frames the drift pool advances without gradients before its --drift-steps, so with a long "
        "--drift-life-s the pool reaches the states of minute-long runs at little cost",
    )
    p.add_argument(
        "--drift-rgf",
        default=None,
        metavar="GMM_JSON",
        help="run a share (--drift-rgf-frac) of the drift pool with Reference-Guided Feedback toward this GMM "
        "(--drift-rgf-alpha, off within 1 m of the goal and without goals, as the runtime), so the losses see the "
        "states the runtime reaches",
    )
    p.add_argument("--drift-rgf-frac", type=float, default=0.5, help="share of the drift pool run with --drift-rgf")
    p.add_argument(
        "--drift-rgf-alpha",
        type=float,
        default=0.01,
        help="--drift-rgf's alpha (the paper's 0.01; the page runs 0.1)",
    )
    p.add_argument(
        "--w-nearest",
        type=float,
        default=0.0,
        help="weight of the nearest-frame loss on the drift pool: per frame, how far the RMS distance of its joint "
        "positions (heading frame) to the nearest of --nearest-bank training frames lies above the held-out frames' "
        "--nearest-quantile of it (m², squared); tighter than a 50-component GMM, whose wide components admit a leg "
        "raised above the pelvis",
    )
    p.add_argument("--nearest-bank", type=int, default=60_000, help="training frames --w-nearest compares against")
    p.add_argument(
        "--nearest-velocity-s",
        type=float,
        default=0.0,
        help="--w-nearest also compares the joint velocities (m/s) times this many seconds: without them a body "
        "gliding over the floor, its feet moving with it, is as near the data as one standing; 0 = positions only",
    )
    p.add_argument(
        "--nearest-quantile",
        type=float,
        default=0.99,
        help="--w-nearest's threshold: this quantile of the validation frames' distance to the nearest bank frame",
    )
    p.add_argument(
        "--w-walking",
        type=float,
        default=0.0,
        help="weight of the walking loss on the drift pool: a walker still more than --walking-from-m beyond where "
        "its pace ends pays, per frame, for how far the last third of a second of its pelvis, feet and wrists "
        "(`walking_features`) lies from the nearest of --nearest-bank such windows of the data's walks (pelvis at "
        "--walking-mps) above the held-out walks' --nearest-quantile of it (m², squared): a glide moves its feet "
        "with the pelvis, a creep is too slow, and only a step looks like a walk",
    )
    p.add_argument(
        "--walking-mps",
        type=float,
        nargs=2,
        default=(0.8, 1.6),
        metavar=("LO", "HI"),
        help="--w-walking's windows: those ending with the pelvis this fast (horizontally, m/s)",
    )
    p.add_argument(
        "--walking-from-m",
        type=float,
        default=1.0,
        help="--w-walking charges walkers this far (m) or more beyond where their pace loss ends",
    )
    p.add_argument(
        "--w-progress",
        type=float,
        default=0.0,
        help="weight of the progress loss on the drift pool's goal-carrying rollouts: the pelvis speed toward the "
        "goal short of --progress-mps, asked beyond 1 m of a pelvis goal (see --progress-arrive) or 0.5 m of a "
        "wrist goal ((m/s)², mean over those frames)",
    )
    p.add_argument("--progress-mps", type=float, default=0.6, help="pace the progress loss asks for, m/s")
    p.add_argument(
        "--w-turn",
        type=float,
        default=0.0,
        help="weight of the turn loss on the drift pool's walkers that pay the progress loss ((rad/s)²): with the "
        "goal more than 30° off their heading, their turn rate toward it short of --turn-rps (all of it from 90° "
        "off; beyond 150° either way counts). The progress loss alone gives a walker facing away no gradient "
        "toward turning round, and it stood",
    )
    p.add_argument("--turn-rps", type=float, default=1.5, help="turn rate the turn loss asks for, rad/s")
    p.add_argument(
        "--turn-from-m",
        type=float,
        default=0.5,
        help="the turn loss charges walkers this far (m) or more beyond where their pace ends: nearer, a goal is "
        "a step away, and a whole pose's facing is its own",
    )
    p.add_argument(
        "--w-walking-hands",
        type=float,
        default=0.0,
        help="weight of the walking-hands loss (m²): the walkers --w-walking charges (far from their goals) pay their "
        "wrists' height above the data's walks (the 99th percentile of the wrists' height in the walking windows), "
        "squared. A walker whose hands had risen (a raise-hands clip's start) held them up and stood: no walk of "
        "the data has them there, and the pace it is asked for comes only after they are down",
    )
    p.add_argument(
        "--progress-arrive",
        action="store_true",
        help="the progress loss walks a pelvis walker onto its goal: pace until 0.1 m (the success radius), "
        "tapering over the last 0.3 m, and the stand loss from there; without it, pace beyond 1 m and stand "
        "within 0.3 m (walkers then stop 0.2-0.3 m short of their goals)",
    )
    p.add_argument(
        "--w-stand",
        type=float,
        default=0.0,
        help="weight of the stand loss on the drift pool ((m/s)²): the goal-free rollouts, and the walkers whose goal "
        "joint is within 0.3 m of its goal (a pelvis 0.1 m with --progress-arrive), pay their pelvis speed over the "
        "floor beyond --stand-mps, squared (no goal, or arrived, means stand: the data's standing clips drift 3 cm "
        "in 10 s)",
    )
    p.add_argument(
        "--wrist-reach-m",
        type=float,
        default=0.5,
        help="a wrist goal this close to the pelvis (horizontally) is the posture's to reach: the progress loss "
        "walks a wrist walker until then (at 0.5 m, a hand at shoulder height is at the end of an outstretched arm)",
    )
    p.add_argument(
        "--reach-within-m",
        type=float,
        default=0.1,
        help="how near the pool's walkers are asked to come (m): with --progress-arrive a pelvis goal's pace runs "
        "until the pelvis is this near and the walker stands from there, and the reach loss charges goal joints' "
        "misses beyond it. The protocols count 0.1 m a success; asked for exactly that, walkers stopped at its edge "
        "(D.2's median miss 10-16 cm with 2-6 joints controlled)",
    )
    p.add_argument("--stand-mps", type=float, default=0.1, help="pelvis speed the stand loss lets pass, m/s")
    p.add_argument(
        "--w-reach",
        type=float,
        default=0.0,
        help="weight of the reach loss on the drift pool (m²): a walker whose wrist goal is within 1 m of its "
        "pelvis (horizontally), or whose pelvis is within 0.3 m of a whole pose's pelvis goal (--drift-pose-frac), "
        "pays its goal joints' distance to their goals beyond 0.1 m (the success radius), squared, the pelvis "
        "aside; the gradient moves the posture, not the root",
    )
    p.add_argument(
        "--w-floor",
        type=float,
        default=0.0,
        help="weight of the floor loss: every foot joint's depth under the floor (m², zero in the data, whose "
        "feet are planted at z = 0) after each predicted step, in the rollouts and the drift pool",
    )
    p.add_argument(
        "--rest-start-frac",
        type=float,
        default=0.0,
        help="share of the training rollouts that start at a clip's first frame (mostly standing), so the first "
        "steps out of rest are trained free running",
    )
    p.add_argument(
        "--w-contact",
        type=float,
        default=0.0,
        help="foot-contact loss in the rollouts (m²): a foot planted in the data (contact.rs labels) at both ends of "
        "a transition pays its ankle and toe slide and their height error",
    )
    p.add_argument(
        "--w-skate",
        type=float,
        default=0.0,
        help="foot-skate loss (m²) in the rollouts and the drift pool: the lowest foot joint's slide per frame beyond "
        "0.3 cm, at most 1.5 cm, squared (NOTES.md's FS as a loss, on the model's own motion, no labels needed)",
    )
    p.add_argument(
        "--extreme-goal-frac",
        type=float,
        default=0.0,
        help="share of samples whose wrist goal is the window's highest or lowest wrist position",
    )
    p.add_argument(
        "--drift-foot-max-m",
        type=float,
        default=None,
        help="the drift pool's ground loss: the lowest foot joint's highest height, m (default: the data's 99.9 %%, "
        "which its jumps set; walkers whose feet hover above the floor pay from here)",
    )
    p.add_argument(
        "--stand-when-free",
        action="store_true",
        help="a sample without goals whose pelvis moves more than 0.25 m in its window keeps a pelvis goal",
    )
    p.add_argument(
        "--onset-frac",
        type=float,
        default=0.0,
        help="share of samples drawn from rows where a walk sets off (the pelvis under 0.3 m/s, then 1 m away within "
        "3 s), with the usual pseudo-goals: the data holds few of them, so a far goal from standing gets a creep",
    )
    p.add_argument(
        "--reach-frac",
        type=float,
        default=0.0,
        help="share of samples drawn from windows where a hand rises 0.3 m or more within a second after the "
        "rollout, or falls as far to under 0.6 m, that wrist's highest or lowest point there a goal (reach_starts): "
        "the intention then says what the hand is about to do",
    )
    p.add_argument(
        "--still-frac",
        type=float,
        default=0.0,
        help="share of samples drawn from rows whose pelvis stays within 0.25 m for 2 s, with no goal at all",
    )
    p.add_argument("--free-bits", type=float, default=0.02, help="KL floor per latent dimension, nats")
    p.add_argument("--w-pos", type=float, default=100.0, help="weight of the all-joint position MSE (m²)")
    p.add_argument("--w-ctrl", type=float, default=100.0, help="extra weight on the controlled joints")
    p.add_argument("--mlp-width", type=int, default=DEFAULT_CONFIG["mlp_width"])
    p.add_argument("--mlp-layers", type=int, default=DEFAULT_CONFIG["mlp_layers"])
    p.add_argument("--dropout", type=float, default=DEFAULT_CONFIG["dropout"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu", help="cpu or cuda; under torchrun, cuda is each process's LOCAL_RANK GPU")
    p.add_argument(
        "--precision",
        choices=("auto", "fp32", "bf16"),
        default="auto",
        help="the networks' arithmetic: auto is bf16 autocast on CUDA and on a CPU with bf16 matrix hardware "
        "(AVX512_BF16 or AMX), float32 elsewhere; the pose update and the losses stay float32",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-samples", type=int, default=1024)
    p.add_argument("--ckpt-minutes", type=float, default=5.0)
    p.add_argument("--log-every", type=int, default=20, help="iterations between progress lines")
    p.add_argument("--max-iters", type=int, default=0, help="stop after this many iterations (tests, benchmarks)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument(
        "--encoder-warmup-minutes",
        type=float,
        default=0.0,
        help="train only the encoder (no drift pool) for this many minutes after the start or resume: for a "
        "checkpoint rebuilt from a model file (comet_train.from_onnx), whose encoder is fresh",
    )
    p.add_argument(
        "--keep-snapshots",
        action="store_true",
        help="also keep the weights of every checkpoint in OUT/snapshots/MINUTES.pt (for comet_train.average)",
    )
    return p.parse_args(argv)


def model_config(args) -> dict:
    return dict(DEFAULT_CONFIG, mlp_width=args.mlp_width, mlp_layers=args.mlp_layers, dropout=args.dropout)


def ar_probability(progress: float, args) -> float:
    """Scheduled sampling: teacher forcing, a linear ramp, then free running (MotionVAE's three phases); with
    --p-ar-final below 1 the last phase keeps that share of steps free running."""
    final = getattr(args, "p_ar_final", 1.0)
    if progress < args.tf_until:
        return 0.0
    if progress >= args.ramp_until:
        return final
    return final * (progress - args.tf_until) / max(args.ramp_until - args.tf_until, 1e-9)


def rollout_steps(progress: float, args) -> int:
    """The rollout length at `progress`: --steps-from while teacher-forced, then growing with the ramp to --steps."""
    first = getattr(args, "steps_from", None)
    if not first or first >= args.steps or progress >= args.ramp_until:
        return args.steps
    f = max(0.0, progress - args.tf_until) / max(args.ramp_until - args.tf_until, 1e-9)
    return round(first + f * (args.steps - first))


def rollout_losses(model, ds, start, goals, goal_mask, steps, p_ar, args, gen, prior_z=False):
    """Mean losses over a `steps`-transition rollout from dataset rows `start` (LongTensor [B])."""
    st = ds.stats
    pose, root = ds.poses[start], ds.roots[start]
    totals = {"rec": 0.0, "kl": 0.0, "pos": 0.0, "ctrl": 0.0, "floor": 0.0, "contact": 0.0, "skate": 0.0}
    w_contact = getattr(args, "w_contact", 0.0)
    w_skate = getattr(args, "w_skate", 0.0)
    feet = torch.tensor(FEET, device=pose.device)  # [2 feet, (ankle, toes)]
    for k in range(steps):
        row = start + k
        gt_delta = ds.deltas[row]
        cur_pos = F.world_positions(pose, root)
        tokens, mask = F.intention(cur_pos, root, goals, goal_mask)
        pose_s, delta_s = st.pose(pose), st.delta(gt_delta)
        if prior_z:
            z = torch.randn(pose.shape[0], model.cfg["latent_dim"], generator=gen, device=pose.device)
            pred_s = model.decoder(pose_s, tokens, mask, z)
            mu = logvar = torch.zeros_like(z)
        elif getattr(args, "prior_z_frac", 0.0) > 0.0:
            # The encoder runs only on the rows that decode its sample: the others' z comes from the prior, and
            # their posterior would only have fed the KL, whose mean over the posterior rows estimates the same.
            b, latent = pose.shape[0], model.cfg["latent_dim"]
            use_prior = torch.rand(b, generator=gen, device=pose.device) < args.prior_z_frac
            post = torch.nonzero(~use_prior).squeeze(1)
            z = torch.randn(b, latent, generator=gen, device=pose.device)
            if len(post):
                mu, logvar = model.encoder(pose_s[post], delta_s[post], tokens[post], mask[post])
                z_post = mu + torch.randn(mu.shape, generator=gen, device=mu.device) * torch.exp(0.5 * logvar)
                z = z.index_copy(0, post, z_post)
            else:
                mu = logvar = torch.zeros(1, latent, device=pose.device)
            pred_s = model.decoder(pose_s, tokens, mask, z)
        else:
            pred_s, mu, logvar = model(pose_s, delta_s, tokens, mask)
        rec = ((pred_s - delta_s) ** 2).mean()
        kl_dim = (0.5 * (mu**2 + logvar.exp() - 1.0 - logvar)).mean(0)
        kl = kl_dim.clamp_min(args.free_bits).sum()
        next_pose, next_root, next_pos = F.apply_delta(pose, root, st.delta_raw(pred_s))
        gt_pos = ds.positions[row + 1]
        err = ((next_pos - gt_pos) ** 2).sum(-1)  # [B,22], m²
        pos = err.mean()
        ctrl = (err[:, F.CONTROLLABLE_JOINTS] * goal_mask).sum() / goal_mask.sum().clamp_min(1.0)
        totals["rec"] = totals["rec"] + rec
        totals["kl"] = totals["kl"] + kl
        totals["pos"] = totals["pos"] + pos
        totals["ctrl"] = totals["ctrl"] + ctrl
        totals["floor"] = totals["floor"] + under_floor(next_pos)
        if w_contact:
            # MDM's foot-contact loss: a foot planted at both ends of the transition stays where it is, at the
            # data's height.
            planted = ds.contacts[row] * ds.contacts[row + 1]  # [B,2]
            slide = ((next_pos[:, feet, :2] - cur_pos[:, feet, :2]) ** 2).sum(-1)  # [B,2,2]
            height = (next_pos[:, feet, 2] - gt_pos[:, feet, 2]) ** 2
            per_foot = (slide + height).mean(-1)
            totals["contact"] = totals["contact"] + (per_foot * planted).sum() / planted.sum().clamp_min(1.0)
        if w_skate:
            totals["skate"] = totals["skate"] + lowest_foot_slide(cur_pos, next_pos)
        if k + 1 < steps:
            use = (torch.rand(pose.shape[0], 1, generator=gen, device=pose.device) < p_ar).float()
            pose = use * next_pose + (1 - use) * ds.poses[row + 1]
            root = use * next_root + (1 - use) * ds.roots[row + 1]
    out = {k: v / steps for k, v in totals.items()}
    out["loss"] = out["rec"] + args.beta * out["kl"] + args.w_pos * out["pos"] + args.w_ctrl * out["ctrl"]
    if w_contact:
        out["loss"] = out["loss"] + w_contact * out["contact"]
    else:
        del out["contact"]
    if w_skate:
        out["loss"] = out["loss"] + w_skate * out["skate"]
    else:
        del out["skate"]
    w_floor = getattr(args, "w_floor", 0.0)
    if w_floor:
        out["loss"] = out["loss"] + w_floor * out["floor"]
    return out


def pelvis_travel(ds, starts: np.ndarray, ends: np.ndarray, horizon: int) -> np.ndarray:
    """How far (horizontally, m) the pelvis gets from each of `starts` within `horizon` frames or by its window's
    end, looked at every 5 frames."""
    pelvis = ds.positions[:, 0, :2].cpu().numpy()
    travel = np.zeros(len(starts))
    for k in range(5, horizon + 1, 5):
        rows = np.minimum(starts + k, ends - 1)
        travel = np.maximum(travel, np.linalg.norm(pelvis[rows] - pelvis[starts], axis=-1))
    return travel


def still_starts(ds, starts: np.ndarray, ends: np.ndarray, horizon: int = 60, still_m: float = 0.25) -> np.ndarray:
    """Indices into `starts` whose pelvis stays within `still_m` (horizontally) of the start for `horizon`
    frames, or to the window's end."""
    return np.flatnonzero(pelvis_travel(ds, starts, ends, horizon) <= still_m)


def onset_starts(
    ds, starts: np.ndarray, ends: np.ndarray, horizon: int = 90, still_mps: float = 0.3, go_m: float = 1.0
) -> np.ndarray:
    """Indices into `starts` where a walk sets off: the pelvis is slower than `still_mps` at the start and `go_m`
    or more away (horizontally) within `horizon` frames, or by the window's end. The default data has 191 such
    windows of 244,595 (63 from under 0.1 m/s to 1 m within 2 s): its walks start in motion."""
    pelvis = ds.positions[:, 0, :2].cpu().numpy()
    speed = 30.0 * np.linalg.norm(pelvis[np.minimum(starts + 1, ends - 1)] - pelvis[starts], axis=-1)
    return np.flatnonzero((pelvis_travel(ds, starts, ends, horizon) >= go_m) & (speed < still_mps))


def reach_starts(
    ds, starts: np.ndarray, ends: np.ndarray, steps: int, horizon: int = 30, move_m: float = 0.3, low_m: float = 0.6
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows where a hand reaches during the rollout: a wrist's height at a frame of the `horizon` frames after
    the rollout's `steps` lies `move_m` or more above its height at the start, or as far below it and under
    `low_m`. Returns the indices into `starts`, each one's wrist slot (4 left, 5 right: `F.CONTROLLABLE_JOINTS`)
    and the row of its highest or lowest point there, the goal. With goals seconds past the rollout, the data
    never shows the hand moving because of one: a raised hand is a pose the rollout already starts in."""
    z = ds.positions[:, 20:22, 2].cpu().numpy()  # [rows, (left, right wrist)]
    lo = np.minimum(starts + steps, ends - 1)
    hi = np.minimum(lo + horizon, ends)
    window = np.minimum(lo[:, None] + np.arange(horizon)[None], (hi - 1)[:, None])  # [N, horizon] rows
    zw = z[window]  # [N, horizon, 2]
    rise, fall = zw.max(1) - z[starts], z[starts] - zw.min(1)  # [N, 2]
    # A hand that comes down to the hip is the end of a reach, not one: a fall counts where it reaches low.
    fall = np.where(zw.min(1) < low_m, fall, 0.0)
    gain = np.maximum(rise, fall)
    slot = gain.argmax(-1)
    pick = np.flatnonzero((hi > lo) & (gain[np.arange(len(starts)), slot] >= move_m))
    slot = slot[pick]
    up = rise[pick, slot] >= fall[pick, slot]
    col = zw[pick, :, slot]
    at = np.where(up, col.argmax(-1), col.argmin(-1))
    return pick, 4 + slot, window[pick, at]


def reach_goals(
    ds, goals: torch.Tensor, goal_mask: torch.Tensor, chosen: np.ndarray, slot: np.ndarray, row: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """The samples `chosen` (bool [B]) aim their reaching wrist (`slot`) at its point `row` (both [B], read where
    chosen), on top of their other pseudo-goals."""
    if not chosen.any():
        return goals, goal_mask
    goals, goal_mask = goals.clone(), goal_mask.clone()
    b = torch.from_numpy(np.flatnonzero(chosen)).to(goals.device)
    s = torch.from_numpy(slot[chosen]).to(goals.device)
    r = torch.from_numpy(row[chosen]).to(ds.positions.device)
    joints = torch.tensor(F.CONTROLLABLE_JOINTS, device=ds.positions.device)[s.to(ds.positions.device)]
    goals[b, s] = ds.positions[r, joints].to(goals.device)
    goal_mask[b, s] = 1.0
    return goals, goal_mask


def draw_share(idx: np.ndarray, frac: float, candidates: np.ndarray, rng: np.random.Generator):
    """`idx` with a `frac` share of its entries replaced by random `candidates`, and which were (none where
    `frac` is 0 or there are no candidates)."""
    if frac <= 0 or not len(candidates):
        return idx, np.zeros(len(idx), dtype=bool)
    chosen = rng.random(len(idx)) < frac
    return np.where(chosen, candidates[rng.integers(0, len(candidates), size=len(idx))], idx), chosen


SKATE_TOLERANCE_M = 0.003
"""`lowest_foot_slide`'s free slide per frame: under half of NOTES.md's 0.667 cm, so the loss acts before FS counts."""
SKATE_CAP_M = 0.015
"""…and the most a frame's excess slide counts: beyond 1.8 cm a frame (0.54 m/s) the lowest joint is a foot
swinging or the lowest joint passing from one foot to the other, which the data does too (uncapped, the data's
own loss is 2.5 cm RMS, as large as the model's; capped, 0.37 cm)."""


def lowest_foot_slide(prev_pos: torch.Tensor, pos: torch.Tensor, soft_m: float = 0.01) -> torch.Tensor:
    """NOTES.md's foot skate as a loss, m²: the horizontal slide of the lowest foot joint from `prev_pos` to `pos`
    ([B,22,3], world) beyond `SKATE_TOLERANCE_M`, at most `SKATE_CAP_M`, squared, mean over the batch. Which joint
    is lowest is a softmin over heights (temperature `soft_m`) held fixed, so the gradient stops the slide rather
    than swapping the feet. The lowest foot pays at any height, so lifting both feet is no way out of it."""
    h = pos[:, F.FOOT_JOINTS, 2].detach()
    weight = torch.softmax(-h / soft_m, -1)
    step = pos[:, F.FOOT_JOINTS, :2] - prev_pos[:, F.FOOT_JOINTS, :2]
    slide = torch.sqrt((step**2).sum(-1) + 1e-12)
    excess = torch.clamp(torch.relu(slide - SKATE_TOLERANCE_M), max=SKATE_CAP_M)
    return (weight * excess**2).sum(-1).mean()


def under_floor(pos: torch.Tensor) -> torch.Tensor:
    """Squared depth of the foot joints under the floor, summed over them, mean over the batch (m²)."""
    return torch.relu(-pos[:, F.FOOT_JOINTS, 2]).pow(2).sum(-1).mean()


def ground_bounds(ds, rng: np.random.Generator, samples: int = 50_000, foot_max_m: float | None = None) -> dict:
    """The training split's range (0.1–99.9 %, m) of the lowest foot joint's height and of the pelvis height.
    `foot_max_m` lowers the lowest foot's upper bound (the data's 99.9 % is set by its jumps: 12 cm)."""
    rows = ds.rows("train")
    pick = torch.from_numpy(rng.choice(rows, size=min(samples, len(rows)), replace=False)).to(ds.poses.device)
    lowest = ds.positions[pick][:, F.FOOT_JOINTS, 2].amin(-1)
    height = ds.poses[pick, F.POSE_HEIGHT]
    q = torch.tensor([0.001, 0.999], device=lowest.device)
    (f_lo, f_hi), (h_lo, h_hi) = torch.quantile(lowest, q).tolist(), torch.quantile(height, q).tolist()
    if foot_max_m is not None:
        f_hi = min(f_hi, foot_max_m)
    return {"foot": (f_lo, f_hi), "pelvis": (h_lo, h_hi)}


JOINT_POSITIONS = slice(F.POSE_POSITIONS, F.POSE_VELOCITIES)


JOINT_VELOCITIES = slice(F.POSE_VELOCITIES, F.POSE_DIM)


def nearest_features(pose: torch.Tensor, velocity_s: float = 0.0) -> torch.Tensor:
    """What the nearest-frame loss compares, [B, 66], or [B, 132] with `velocity_s` > 0: the heading-frame joint
    positions (m) and the joint velocities (m/s) times `velocity_s`. A body that glides, its feet moving with the
    pelvis, is near a standing frame in position but near no frame of the data in motion."""
    if velocity_s <= 0.0:
        return pose[:, JOINT_POSITIONS]
    return torch.cat([pose[:, JOINT_POSITIONS], velocity_s * pose[:, JOINT_VELOCITIES]], -1)


def nearest_rms(pose: torch.Tensor, bank: torch.Tensor, velocity_s: float = 0.0, chunk: int = 128) -> torch.Tensor:
    """Per pose [B, 265]: the RMS distance over the 22 joints (m) of its `nearest_features` to the nearest row of
    `bank` (the same features of training frames). The search runs without gradients; the distance to the chosen
    row keeps them."""
    return nearest_row_rms(nearest_features(pose, velocity_s), bank, F.JOINT_COUNT, chunk)


def nearest_row_rms(q: torch.Tensor, bank: torch.Tensor, points: int, chunk: int = 128) -> torch.Tensor:
    """Per row of `q` [B, D]: the RMS distance over its `points` 3-vectors (m) to the nearest row of `bank`
    [M, D]. The search runs without gradients; the distance to the chosen row keeps them."""
    with torch.no_grad():
        # |b|² - 2 q·b in one fused product, over chunks of 128 queries (a [128, M] block): 1.8x faster on the
        # CPU than a separate subtraction over blocks of 512, and the same rows (bench/nearest-search.py).
        b2, bank_t = bank.pow(2).sum(-1), bank.T
        idx = torch.cat([torch.addmm(b2, c, bank_t, alpha=-2.0).argmin(-1) for c in q.detach().split(chunk)])
    return ((q - bank[idx]).pow(2).sum(-1) / points).clamp_min(1e-12).sqrt()


def nearest_bank(
    ds, rng: np.random.Generator, frames: int, quantile: float, queries: int = 5_000, velocity_s: float = 0.0
):
    """`frames` random training frames' `nearest_features` [M, 66 or 132], and the `quantile` of the validation
    frames' `nearest_rms` to them (m): the floor under which --w-nearest charges nothing."""
    rows = ds.rows("train")
    bank = ds.poses[torch.from_numpy(rng.choice(rows, size=min(frames, len(rows)), replace=False)).to(ds.poses.device)]
    bank = nearest_features(bank, velocity_s).contiguous()
    held = ds.rows("val")
    if len(held) == 0:
        held = rows
    pick = torch.from_numpy(rng.choice(held, size=min(queries, len(held)), replace=False)).to(ds.poses.device)
    with torch.no_grad():
        d = nearest_rms(ds.poses[pick], bank, velocity_s)
    return bank, float(torch.quantile(d.double(), quantile))


WALKING_JOINTS = [0, 7, 8, 10, 11, 20, 21]
"""What `walking_features` follows: the pelvis, ankles, toes and wrists."""
WALKING_LAGS = (0, 2, 4, 6, 8, 10)
"""`walking_features`' frames, back from the current one: a third of a second, about half a step."""
WRIST_JOINTS = [20, 21]
"""The left and right wrist (`F.JOINT_NAMES`), whose height --w-walking-hands charges."""


def walking_features(history: list[torch.Tensor], root: torch.Tensor) -> torch.Tensor:
    """[B, 126]: the world positions [B,22,3] of `history` (oldest first, the current frame last) at
    `WALKING_LAGS` frames back, of `WALKING_JOINTS`, in the current frame's heading frame (`root` [B,3], x, y, yaw;
    metres). A walk holds its stance foot where it is and swings the other; a glide carries both with the pelvis."""
    frames = torch.stack([history[-1 - lag][:, WALKING_JOINTS] for lag in WALKING_LAGS], 1)  # [B, L, J, 3]
    origin = torch.stack([root[:, 0], root[:, 1], torch.zeros_like(root[:, 0])], -1)[:, None, None]
    local = F.rotate_z(-root[:, 2][:, None, None], frames - origin)
    return local.reshape(local.shape[0], -1)


def walking_rms(features: torch.Tensor, bank: torch.Tensor, chunk: int = 128) -> torch.Tensor:
    """Per window [B, 126]: the RMS distance (m, over its joints and frames) to the nearest row of `bank`; the
    search runs without gradients, the distance to the chosen row keeps them."""
    return nearest_row_rms(features, bank, features.shape[-1] // 3, chunk)


def walking_windows(ds, split: str, mps: tuple[float, float]) -> np.ndarray:
    """Rows of `split` that end a `WALKING_LAGS` window inside their training window with the pelvis at `mps`
    (horizontally, m/s, over the last frame)."""
    span = max(WALKING_LAGS)
    pelvis = ds.positions[:, 0, :2].cpu().numpy()
    rows = []
    for s, n, _ in ds.windows[ds.windows[:, 2] == SPLITS[split]]:
        r = np.arange(s + span, s + n)
        speed = 30.0 * np.linalg.norm(pelvis[r] - pelvis[r - 1], axis=-1)
        rows.append(r[(speed >= mps[0]) & (speed <= mps[1])])
    return np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)


def data_walking_features(ds, rows: np.ndarray) -> torch.Tensor:
    """`walking_features` of the data's windows ending at `rows`."""
    r = torch.from_numpy(rows).to(ds.positions.device)
    history = [ds.positions[r - lag] for lag in range(max(WALKING_LAGS), -1, -1)]
    return walking_features(history, ds.roots[r])


def walking_wrist_height(ds, mps=(0.8, 1.6), quantile: float = 0.99) -> float:
    """The `quantile` of both wrists' height (m) over the training split's walking windows (`walking_windows`)."""
    rows = walking_windows(ds, "train", mps)
    if len(rows) == 0:
        raise ValueError(f"--w-walking-hands: no training window ends with the pelvis at {mps[0]}-{mps[1]} m/s")
    z = ds.positions[torch.from_numpy(rows)][:, WRIST_JOINTS, 2].flatten().double()
    return float(np.quantile(z.cpu().numpy(), quantile))


def walking_bank(ds, rng: np.random.Generator, windows: int, quantile: float, mps=(0.8, 1.6), queries: int = 5_000):
    """Up to `windows` of the training split's walking windows (`walking_windows`) as `walking_features`, and the
    `quantile` of the held-out walking windows' `walking_rms` to them (m): the floor under which --w-walking
    charges nothing."""
    rows = walking_windows(ds, "train", mps)
    if len(rows) == 0:
        raise ValueError(f"--w-walking: no training window ends with the pelvis at {mps[0]}-{mps[1]} m/s")
    held = walking_windows(ds, "val", mps)
    if len(held) == 0:
        held = rows
    bank = data_walking_features(ds, rng.choice(rows, size=min(windows, len(rows)), replace=False)).contiguous()
    with torch.no_grad():
        d = walking_rms(data_walking_features(ds, rng.choice(held, size=min(queries, len(held)), replace=False)), bank)
    return bank, float(torch.quantile(d.double(), quantile))


def outside(x: torch.Tensor, lo: float, hi: float) -> torch.Tensor:
    """Squared distance of x outside [lo, hi] (0 inside)."""
    return torch.relu(x - hi) ** 2 + torch.relu(lo - x) ** 2


SUCCESS_RADIUS_M = 0.1
"""A goal is reached within this distance (the protocols' success radius, wasm/src/eval/metrics.rs)."""
ARRIVAL_M = 0.3
"""The progress loss asks for less pace over this last stretch before its goal, down to none at it."""


@dataclass
class DriftPool:
    """Free-running rollouts kept across iterations: pose [P,265], root [P,3], one goal each [P,6,3] with
    goal_mask [P,6] (all zero for the goal-free share) and the frames until each goal is replaced [P]."""

    pose: torch.Tensor
    root: torch.Tensor
    goals: torch.Tensor
    goal_mask: torch.Tensor
    goal_frames_left: torch.Tensor
    walkers: torch.Tensor  # [P] bool: this rollout carries goals
    rgf: torch.Tensor | None = None  # [P] bool: this rollout runs with feedback (--drift-rgf)
    rgf_active: torch.Tensor | None = None  # [P] bool: Algorithm 1's feedback_active (set on new goals)

    @staticmethod
    def start(ds, rows: torch.Tensor, goal_frac: float, rng: np.random.Generator, rgf_frac: float = 0.0) -> "DriftPool":
        p, device = len(rows), ds.poses.device
        walkers = torch.from_numpy(rng.random(p) < goal_frac).to(device)
        rgf = torch.from_numpy(rng.random(p) < rgf_frac).to(device)
        return DriftPool(
            ds.poses[rows],
            ds.roots[rows],
            torch.zeros(p, 6, 3, device=device),
            torch.zeros(p, 6, device=device),
            torch.zeros(p, device=device),
            walkers,
            rgf,
            torch.ones(p, dtype=torch.bool, device=device),
        )


POOL_FIELDS = ("pose", "root", "goals", "goal_mask", "goal_frames_left", "walkers", "rgf", "rgf_active")


def pool_state(pool: DriftPool, goal_frac: float, rgf_frac: float) -> dict:
    """The pool as saved in `last.pt`, with the shares it was drawn with."""
    return {"goal_frac": goal_frac, "rgf_frac": rgf_frac, **{k: getattr(pool, k) for k in POOL_FIELDS}}


def restore_pool(fresh: DriftPool, saved: dict | None, goal_frac: float, rgf_frac: float) -> tuple[DriftPool, str]:
    """`--resume` continues the saved pool, whose rollouts may be minutes into their lives, instead of starting
    them all over from data (the pool losses see no drifted state until they have drifted again). A pool of
    another size is not restored; with other walker or RGF shares only the poses and roots are kept, and the
    shares, goals and feedback flags are drawn afresh."""
    if saved is None:
        return fresh, "new"
    if saved["pose"].shape != fresh.pose.shape:
        return fresh, f"new (the saved pool holds {saved['pose'].shape[0]} rollouts)"
    device = fresh.pose.device
    if saved["goal_frac"] == goal_frac and saved["rgf_frac"] == rgf_frac and (saved["rgf"] is None) == (fresh.rgf is None):
        return DriftPool(**{k: None if saved[k] is None else saved[k].to(device) for k in POOL_FIELDS}), "restored"
    return replace(fresh, pose=saved["pose"].to(device), root=saved["root"].to(device)), "restored poses (new shares)"


def new_goals(
    pool: DriftPool,
    rng: np.random.Generator,
    every_frames: float,
    wrist_frac: float = 0.0,
    pose_frac: float = 0.0,
    draw_poses=None,
    pelvis_only: torch.Tensor | None = None,
) -> DriftPool:
    """Gives each goal-carrying rollout whose goal has run out one goal in a random direction: a pelvis goal 1-3 m
    away at its current pelvis height (as the long-run test and the app's clicks do), or with probability
    `wrist_frac` a left- or right-wrist goal 0.5-3 m away at 0.5-1.8 m height (the single-joint protocol's range),
    or with probability `pose_frac` a whole pose: the six controllable joints of `draw_poses(n)` ([n, 6, 3], in
    their heading frame) set down with the pelvis 0-2 m away, facing a random way (an in-betweening keyframe).
    Rows flagged in `pelvis_only` [P] get a pelvis goal."""
    due = pool.walkers & (pool.goal_frames_left <= 0)
    if not due.any():
        return pool
    n, device = int(due.sum()), pool.pose.device
    kind = rng.random(n)
    if pelvis_only is not None:
        kind = np.where(pelvis_only[due].cpu().numpy(), 1.0, kind)
    wrist = kind < wrist_frac
    whole = (~wrist & (kind < wrist_frac + pose_frac)) if draw_poses is not None else np.zeros(n, dtype=bool)
    angle = rng.uniform(-math.pi, math.pi, n)
    dist = np.where(wrist, rng.uniform(0.5, 3.0, n), rng.uniform(1.0, 3.0, n))
    slot = np.where(wrist, 4 + rng.integers(0, 2, n), 0)  # CONTROLLABLE_JOINTS: 4 left wrist, 5 right wrist
    height = torch.where(
        torch.from_numpy(wrist).to(device),
        torch.from_numpy(rng.uniform(0.5, 1.8, n).astype(np.float32)).to(device),
        pool.pose[due, F.POSE_HEIGHT],
    )
    rows = due.nonzero(as_tuple=True)[0]
    slot_t = torch.from_numpy(slot).to(device)
    goals, mask, left = pool.goals.clone(), pool.goal_mask.clone(), pool.goal_frames_left.clone()
    goals[due] = 0.0
    mask[due] = 0.0
    goals[rows, slot_t, 0] = pool.root[due, 0] + torch.from_numpy((dist * np.cos(angle)).astype(np.float32)).to(device)
    goals[rows, slot_t, 1] = pool.root[due, 1] + torch.from_numpy((dist * np.sin(angle)).astype(np.float32)).to(device)
    goals[rows, slot_t, 2] = height
    mask[rows, slot_t] = 1.0
    if whole.any():
        picked = rows[torch.from_numpy(whole).to(device)]
        m = len(picked)
        local = draw_poses(m).to(device)
        yaw = torch.from_numpy(rng.uniform(-math.pi, math.pi, m).astype(np.float32)).to(device)
        away, towards = rng.uniform(0.0, 2.0, m), rng.uniform(-math.pi, math.pi, m)
        offset = np.stack([away * np.cos(towards), away * np.sin(towards)], -1).astype(np.float32)
        at = pool.root[picked, :2] + torch.from_numpy(offset).to(device)
        placed = F.rotate_z(yaw[:, None], local)
        placed[..., :2] += at[:, None, :]
        goals[picked] = placed
        mask[picked] = 1.0
    left[due] = every_frames
    active = pool.rgf_active
    if active is not None:
        active = active.clone()
        active[due] = True
    return replace(pool, goals=goals, goal_mask=mask, goal_frames_left=left, rgf_active=active)


def turn_shortfall(yaw0: torch.Tensor, yaw1: torch.Tensor, to_goal: torch.Tensor, rps: float, fps: float = 30.0):
    """The turn loss per row ((rad/s)²): with the goal direction `to_goal` [B,2] more than 30° off the heading
    `yaw0`, the turn rate from `yaw0` to `yaw1` toward it short of `rps`, asked in full from 90° off. Beyond 150°
    a turn either way counts: there the two ways round are near equal, and a sign that flips with noise would
    hold the walker still."""
    off = F.wrap_angle(torch.atan2(to_goal[:, 1], to_goal[:, 0]) - yaw0).detach()
    rate = fps * F.wrap_angle(yaw1 - yaw0)
    toward = torch.where(off.abs() > math.radians(150), rate.abs(), rate * torch.sign(off))
    asked = rps * torch.clamp((off.abs() - math.radians(30)) / math.radians(60), 0.0, 1.0)
    return torch.relu(asked - toward) ** 2


def drift_losses(
    model, ds, pool: DriftPool, args, gen, bounds, feedback: Feedback | None = None, bank=None, walking_bank=None
):
    """Advances the drift pool by `--drift-skip` frames without gradients, then `--drift-steps` with them, free
    running with z ~ N(0, I) and the plain decoder step (the goal-carrying share toward its goals; the `pool.rgf`
    share with `feedback` applied, as rollout.rollout does). Returns a dict of the graded frames' losses, m²
    or (m/s)², each a mean per frame: `ground` (lowest foot joint and pelvis height outside the data's range;
    `ground_weighted` times --w-ground, `ground_free` over the rollouts without feedback),
    `floor` (`under_floor`), `progress` (goal-carrying rollouts farther than 1 m from a pelvis goal, with
    --progress-arrive 0.1 m tapering over the last 0.3 m, or --wrist-reach-m from a wrist goal: pelvis speed toward
    it short of `--progress-mps`), `stand` (the goal-free rollouts, the walkers whose goal joint is within 0.3 m of
    its goal, a pelvis 0.1 m with --progress-arrive, and wrist walkers within reach: pelvis speed beyond
    `--stand-mps`), `reach` (with --w-reach: walkers within 1 m of a wrist goal or 0.3 m of a whole pose's pelvis
    goal, the goal joints' distance to them beyond 0.1 m, squared, the pelvis aside, through the posture with the
    root held), `nearest` (with --w-nearest: `nearest_rms` to `bank` above `bounds["nearest_m"]`, squared, m²),
    `skate` (with --w-skate: `lowest_foot_slide`), `turn` (with --w-turn: `turn_shortfall` of the progress loss's
    walkers --turn-from-m or more beyond where their pace ends), `walking_hands` (with --w-walking-hands: the
    walkers --w-walking charges, their wrists' height above `bounds["walking_wrist_m"]`, squared, summed over
    both), `walking` (with --w-walking: walkers more than
    --walking-from-m beyond where their pace ends, `walking_rms` of their last `WALKING_LAGS` frames, the skipped
    ones included, to `walking_bank` above `bounds["walking_m"]`, squared, m²), and the detached new pool.
    These states are the model's own after seconds of free running, where the bare decoder drifts off the floor (models/README.md); the ground and
    floor losses are zero wherever the data's range holds."""
    st = ds.stats
    p = pool.pose.shape[0]
    skip = getattr(args, "drift_skip", 0)
    pace = getattr(args, "progress_mps", 0.6)
    rgf_rows = None
    if feedback is not None and pool.rgf is not None and pool.rgf.any():
        rgf_rows = pool.rgf.nonzero(as_tuple=True)[0]

    def step(pose, root, active):
        z = torch.randn(p, model.cfg["latent_dim"], generator=gen, device=pose.device)
        # Goal-free rows (mask 0) get inactive tokens.
        tokens, mask = F.intention(F.world_positions(pose, root), root, pool.goals, pool.goal_mask)
        delta = st.delta_raw(model.decoder(st.pose(pose), tokens, mask, z))
        next_pose, next_root, pos = F.apply_delta(pose, root, delta)
        if rgf_rows is not None:
            r = rgf_rows
            d, a = feedback.correct(delta[r], next_pose[r], next_root[r], pool.goals[r], pool.goal_mask[r], active[r])
            fp, fr, fpos = F.apply_delta(pose[r], root[r], d)
            next_pose, next_root, pos = next_pose.index_put((r,), fp), next_root.index_put((r,), fr), pos.index_put((r,), fpos)
            active = active.index_put((r,), a)
        return next_pose, next_root, pos, active

    pose, root = pool.pose, pool.root
    active = pool.rgf_active if pool.rgf_active is not None else torch.ones(p, dtype=torch.bool, device=pose.device)
    # World positions of the frames so far (the skipped ones without gradients), for --w-walking's windows.
    history = [F.world_positions(pose, root)]
    if skip > 0:
        with torch.no_grad():
            for _ in range(skip):
                pose, root, pos, active = step(pose, root, active)
                history.append(pos)
    ground = floor = progress = stand = nearest = skate = turn = hands = 0.0
    w_hands = getattr(args, "w_walking_hands", 0.0)
    if w_hands and bounds.get("walking_wrist_m") is None:
        raise ValueError("--w-walking-hands needs the data's walking wrist height (walking_wrist_height)")
    w_turn, turn_rps = getattr(args, "w_turn", 0.0), getattr(args, "turn_rps", 1.5)
    turn_from_m = getattr(args, "turn_from_m", 0.5)
    stand_mps = getattr(args, "stand_mps", 0.1)
    w_skate = getattr(args, "w_skate", 0.0)
    prev_pos = F.world_positions(pose, root) if w_skate else None
    w_nearest = getattr(args, "w_nearest", 0.0)
    if w_nearest and (bank is None or bounds.get("nearest_m") is None):
        raise ValueError("--w-nearest needs the bank of training frames (nearest_bank)")
    w_walking = getattr(args, "w_walking", 0.0)
    if w_walking and (walking_bank is None or bounds.get("walking_m") is None):
        raise ValueError("--w-walking needs the bank of walking frames (walking_bank)")
    # A tensor from the start: with fewer than `WALKING_LAGS` frames of history (a short --drift-skip) the first
    # frames have no window and pay nothing.
    walking = torch.zeros((), device=pool.pose.device)
    walking_from_m = getattr(args, "walking_from_m", 1.0)
    w_ground = float(getattr(args, "w_ground", 100.0))
    # The rollouts without feedback, whose ground loss is also reported alone.
    free = ~pool.rgf if rgf_rows is not None else torch.ones(p, dtype=torch.bool, device=pose.device)
    ground_weighted = ground_free = 0.0
    # Each walker has one goal (new_goals): its joint's slot and point; goal-free rows get slot 0, unused.
    slot = pool.goal_mask.argmax(-1)
    rows = torch.arange(p, device=pose.device)
    goal_point = pool.goals[rows, slot]
    goal_joint = torch.tensor(F.CONTROLLABLE_JOINTS, device=pose.device)[slot]
    goal_xy = goal_point[:, :2]
    w_reach = getattr(args, "w_reach", 0.0)
    reach = 0.0
    joint_dist = torch.linalg.vector_norm(F.world_positions(pose, root)[rows, goal_joint] - goal_point, dim=-1).detach()
    # With --progress-arrive, pace is asked until the pelvis is on a pelvis goal (the success radius), slowing over
    # the last 0.3 m so that the walker arrives rather than overshoots, and it stands from there. Without it (the
    # committed model's recipe): pace beyond 1 m, stand within 0.3 m, and walkers stop 0.2-0.3 m short (D.2 reached
    # 14 % of its pelvis goals). A wrist walker walks until its goal is within reach of the pelvis (--wrist-reach-m)
    # and stands from there, or wherever its hand is within 0.3 m: the posture's reach does the rest (a walker left
    # free within reach walked its pelvis onto the goal's spot and kept the hand down).
    arrive = getattr(args, "progress_arrive", False)
    wrist_goal = slot >= 4
    within_m = getattr(args, "reach_within_m", SUCCESS_RADIUS_M)
    pace_until_m = torch.where(wrist_goal, getattr(args, "wrist_reach_m", 0.5), within_m if arrive else 1.0)
    stand_within_m = torch.where(wrist_goal, 0.3, within_m if arrive else 0.3)
    # The reach loss's joints: each walker's goal joints but the pelvis (slot 0).
    charged = pool.goal_mask * (torch.arange(len(F.CONTROLLABLE_JOINTS), device=pose.device) > 0)
    for _ in range(args.drift_steps):
        to_goal = goal_xy - root[:, :2].detach()
        dist = torch.linalg.vector_norm(to_goal, dim=-1)
        far = (pool.walkers & (dist > pace_until_m)).float()
        asked = torch.clamp((dist - pace_until_m) / ARRIVAL_M, max=1.0) * pace if arrive else pace
        standers = (~pool.walkers | (joint_dist <= stand_within_m) | (wrist_goal & (dist <= pace_until_m))).float()
        previous_xy, previous_yaw = root[:, :2], root[:, 2]
        pose, root, pos, active = step(pose, root, active)
        if w_skate:
            skate = skate + lowest_foot_slide(prev_pos, pos)
            prev_pos = pos
        lowest = pos[:, F.FOOT_JOINTS, 2].amin(-1)
        off_ground = outside(lowest, *bounds["foot"]) + outside(pose[:, F.POSE_HEIGHT], *bounds["pelvis"])
        ground = ground + off_ground.mean()
        ground_weighted = ground_weighted + (w_ground * off_ground).mean()
        ground_free = ground_free + (off_ground * free).sum() / free.sum().clamp_min(1)
        floor = floor + under_floor(pos)
        if w_nearest:
            d = nearest_rms(pose, bank, getattr(args, "nearest_velocity_s", 0.0))
            nearest = nearest + torch.relu(d - bounds["nearest_m"]).pow(2).mean()
        history = history[-max(WALKING_LAGS) :] + [pos]
        # The far walkers: the walking and walking-hands losses charge them.
        going = pool.walkers & (dist > pace_until_m + walking_from_m)
        if w_hands:
            raised = torch.relu(pos[:, WRIST_JOINTS, 2] - bounds["walking_wrist_m"]).pow(2).sum(-1)
            hands = hands + (raised * going).sum() / going.sum().clamp_min(1)
        if w_walking and len(history) > max(WALKING_LAGS):
            # Only the far walkers pay, so only their windows are searched (a third of the pool or less).
            goers = torch.nonzero(going).squeeze(1)
            if len(goers):
                windows = walking_features([h[goers] for h in history], root[goers])
                walking = walking + torch.relu(walking_rms(windows, walking_bank) - bounds["walking_m"]).pow(2).mean()
        joint_dist = torch.linalg.vector_norm(pos[rows, goal_joint] - goal_point, dim=-1).detach()
        if w_reach:
            # Through the body's posture only (the root held): the hand reaches, the legs carry the body there.
            # Through the root as well, the cheapest way to the goal is to glide (0.1 steps/s, foot skate 100 %).
            # Every goal joint but the pelvis: with the root held, a pelvis goal's miss is its distance over the
            # floor, which no posture changes. A wrist goal is charged within 1 m, a whole pose on its pelvis goal.
            posture = F.world_positions(pose, root.detach())[:, F.CONTROLLABLE_JOINTS]
            miss = torch.relu(torch.linalg.vector_norm(posture - pool.goals, dim=-1) - within_m) ** 2
            per_walker = (miss * charged).sum(-1) / charged.sum(-1).clamp_min(1.0)
            within = pool.walkers & torch.where(wrist_goal, dist <= 1.0, dist <= ARRIVAL_M) & (charged.sum(-1) > 0)
            reach = reach + (per_walker * within).sum() / within.float().sum().clamp_min(1.0)
        speed = 30.0 * ((root[:, :2] - previous_xy) * to_goal).sum(-1) / dist.clamp_min(1e-6)
        progress = progress + (torch.relu(asked - speed) ** 2 * far).sum() / far.sum().clamp_min(1.0)
        if w_turn:
            turners = (pool.walkers & (dist > pace_until_m + turn_from_m)).float()
            shortfall = turn_shortfall(previous_yaw, root[:, 2], to_goal, turn_rps)
            turn = turn + (shortfall * turners).sum() / turners.sum().clamp_min(1.0)
        ground_speed = 30.0 * torch.linalg.vector_norm(root[:, :2] - previous_xy, dim=-1)
        stand = stand + (torch.relu(ground_speed - stand_mps) ** 2 * standers).sum() / standers.sum().clamp_min(1.0)
    left = pool.goal_frames_left - skip - args.drift_steps
    n = args.drift_steps
    losses = {
        "ground": ground / n,
        "ground_weighted": ground_weighted / n,
        "ground_free": ground_free / n,
        "floor": floor / n,
        "progress": progress / n,
        "stand": stand / n,
    }
    if w_nearest:
        losses["nearest"] = nearest / n
    if w_walking:
        losses["walking"] = walking / n
    if w_skate:
        losses["skate"] = skate / n
    if w_reach:
        losses["reach"] = reach / n
    if w_turn:
        losses["turn"] = turn / n
    if w_hands:
        losses["walking_hands"] = hands / n
    moved = replace(pool, pose=pose.detach(), root=root.detach(), goal_frames_left=left, rgf_active=active.detach())
    return losses, moved


def shift_height(pose: torch.Tensor, dz: torch.Tensor) -> torch.Tensor:
    """p with the whole body moved up by dz [B] (pelvis height and every joint's z; velocities unchanged)."""
    pose = pose.clone()
    pose[:, F.POSE_HEIGHT] += dz
    pose[:, F.POSE_POSITIONS + 2 : F.POSE_VELOCITIES : 3] += dz[:, None]
    return pose


def clip_first_rows(ds, split: str = "train") -> np.ndarray:
    """The first row of every clip of `split` (a clip's start, mostly a standing pose)."""
    return np.array([c["first_row"] for c in ds.clips if c.get("split") == split and "first_row" in c], dtype=np.int64)


def refresh_pool(
    ds,
    pool: DriftPool,
    starts,
    rng,
    life_frames: float,
    steps: int,
    perturb_m: float = 0.0,
    goal_every_frames=120.0,
    rest_starts: np.ndarray | None = None,
    rest_frac: float = 0.0,
    wrist_frac: float = 0.0,
    long_frac: float = 0.0,
    long_life_frames: float = 0.0,
    lost_m: float = 0.0,
    pose_frac: float = 0.0,
    pose_rows: np.ndarray | None = None,
    pose_rows_frac: float = 0.0,
    reach_starts: np.ndarray | None = None,
    reach_frac: float = 0.0,
) -> DriftPool:
    """Restarts each pool rollout from a random training row with probability steps / life_frames (the first
    `long_frac` of the rows: steps / long_life_frames), and any that went non-finite or whose lowest foot joint
    lies more than `lost_m` off the floor, moved up or down by up to `perturb_m`; a share `rest_frac` of the
    restarts begins at one of `rest_starts` instead, and a share `reach_frac` at one of `reach_starts` (a walker
    there with a pelvis goal). A restarted walker gets a new goal, as does one whose goal ran
    out; with `pose_frac`, a share of the new goals is the six controllable joints of a random training row (with
    `pose_rows_frac`, of one of `pose_rows` instead)."""
    pose, root, left = pool.pose, pool.root, pool.goal_frames_left
    n_rows = pose.shape[0]
    reach_walker = None
    life = np.full(n_rows, max(life_frames, 1.0))
    life[: round(long_frac * n_rows)] = max(long_life_frames, 1.0)
    restart = torch.from_numpy(rng.random(n_rows) < steps / life).to(pose.device)
    restart |= ~torch.isfinite(pose).all(-1) | ~torch.isfinite(root).all(-1)
    if lost_m > 0:
        lowest_m = F.world_positions(pose, root)[:, F.FOOT_JOINTS, 2].amin(-1)
        restart |= lowest_m.abs() > lost_m
    if restart.any():
        n = int(restart.sum())
        picked = starts[rng.integers(0, len(starts), size=n)]
        if rest_starts is not None and len(rest_starts) and rest_frac > 0:
            at_rest = rng.random(n) < rest_frac
            picked = np.where(at_rest, rest_starts[rng.integers(0, len(rest_starts), size=n)], picked)
        if reach_starts is not None and len(reach_starts) and reach_frac > 0:
            at_reach = rng.random(n) < reach_frac
            picked = np.where(at_reach, reach_starts[rng.integers(0, len(reach_starts), size=n)], picked)
            # A walker restarted at a reach walks to a pelvis goal: the case where its hands held it (D.2).
            reach_walker = torch.zeros_like(restart)
            reach_walker[restart] = torch.from_numpy(at_reach).to(pose.device)
        rows = torch.from_numpy(picked).to(pose.device)
        pose, root, left = pose.clone(), root.clone(), left.clone()
        dz = torch.from_numpy(rng.uniform(-perturb_m, perturb_m, size=len(rows)).astype(np.float32)).to(pose.device)
        pose[restart], root[restart] = shift_height(ds.poses[rows], dz), ds.roots[rows]
        left[restart] = 0.0
        if pool.rgf_active is not None:
            pool = replace(pool, rgf_active=pool.rgf_active | restart)

    def draw_poses(n: int) -> torch.Tensor:
        picked = starts[rng.integers(0, len(starts), size=n)]
        if pose_rows is not None and len(pose_rows) and pose_rows_frac > 0:
            chosen = rng.random(n) < pose_rows_frac
            picked = np.where(chosen, pose_rows[rng.integers(0, len(pose_rows), size=n)], picked)
        rows = torch.from_numpy(picked).to(pose.device)
        local = ds.poses[rows, F.POSE_POSITIONS : F.POSE_VELOCITIES].reshape(n, F.JOINT_COUNT, 3)
        return local[:, F.CONTROLLABLE_JOINTS]

    moved = replace(pool, pose=pose, root=root, goal_frames_left=left)
    return new_goals(
        moved, rng, goal_every_frames, wrist_frac, pose_frac, draw_poses if pose_frac > 0 else None, reach_walker
    )


def validation_subset(ds, args, device) -> tuple:
    """The fixed validation windows and their goals (seeded apart from training, so every run and
    `comet_train.average` score the same subset): starts, goals, goal mask, and the split's walking rows for the
    one-step foot skate."""
    vrng = np.random.default_rng(12345)
    split = "val"
    vs, ve = ds.starts(split, args.steps)
    if len(vs) == 0:
        split = "train"
        vs, ve = ds.starts(split, args.steps)
    pick = vrng.choice(len(vs), size=min(args.val_samples, len(vs)), replace=False)
    vg, vm = sample_goals(ds, vs[pick], ve[pick], args.steps, vrng, {})
    walking = walking_rows(ds, split, samples=args.val_samples).to(device)
    return torch.from_numpy(vs[pick]).to(device), vg, vm, walking


def validate(model, ds, val, args, gen):
    """Teacher-forced reconstruction/KL and the free-running position error (prior z) on a fixed val subset, and
    the foot skate of one step from its walking poses (`foot_skate.one_step_foot_skate`, prior z)."""
    start, goals, goal_mask, walking = val
    model.eval()
    with torch.no_grad():
        tf = rollout_losses(model, ds, start, goals, goal_mask, args.steps, 0.0, args, gen)
        ar = rollout_losses(model, ds, start, goals, goal_mask, args.steps, 1.0, args, gen, prior_z=True)
        skate = one_step_foot_skate(model.decoder, ds, walking)
    model.train()
    record = {
        "val_rec": float(tf["rec"]),
        "val_kl": float(tf["kl"]),
        "val_pos_cm": 100.0 * math.sqrt(float(tf["pos"])),
        "val_ar_rec": float(ar["rec"]),
        "val_ar_pos_cm": 100.0 * math.sqrt(float(ar["pos"])),
    }
    if skate["rows"]:
        record["val_one_step_foot_skate"] = skate["prior_z"]
    return record


def save_checkpoint(out: Path, model, opt, state, args, pool: dict | None = None, stats: dict | None = None):
    """Writes OUT/last.pt (with `stats`, the standardisation the weights were trained with) and args.json (and a
    snapshot); under torchrun only on rank 0."""
    if int(os.environ.get("RANK", "0")) != 0:
        return
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "last.pt.tmp"
    ck = {"model": model.state_dict(), "opt": opt.state_dict(), "state": state, "cfg": model.cfg}
    if stats is not None:
        ck["stats"] = {k: stats[k] for k in STATS_KEYS + ("delta_constant",) if k in stats}
    if pool is not None:
        ck["pool"] = pool
    torch.save(ck, tmp)
    tmp.replace(out / "last.pt")
    if getattr(args, "keep_snapshots", False):
        # The weights alone, named by training minute (to 6 ms, so that a short run keeps its saves apart), for
        # comet_train.average.
        snaps = out / "snapshots"
        snaps.mkdir(exist_ok=True)
        torch.save({"model": model.state_dict(), "state": state, "cfg": model.cfg}, snaps / f"{state['seconds'] / 60:010.4f}.pt")
    (out / "args.json").write_text(json.dumps(vars(args), indent=1))


def train(args) -> dict:
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    ranks = Ranks(args.device)
    device = ranks.device
    share = ranks.share(args.batch)
    out = Path(args.out)
    ds = Dataset(args.data, device)
    starts, ends = ds.starts("train", args.steps)
    if len(starts) == 0:
        raise SystemExit(f"no training window is longer than {args.steps} frames")
    rows_per_epoch = len(ds.rows("train"))
    iters_per_epoch = max(1, math.ceil(rows_per_epoch / (args.batch * args.steps)))
    total_iters = max(1, int(args.epochs * iters_per_epoch))

    model = Comet(model_config(args)).to(device)
    # Every rank starts from the same weights; dropout and the posterior noise then differ per rank.
    if not ranks.main:
        torch.manual_seed(ranks.seed(args.seed))
    bf16 = uses_bf16(args.precision, device)
    if bf16:
        autocast_networks(model, device)
    if ranks.main:
        print(f"networks in {'bf16 autocast' if bf16 else 'float32'} on {device.type}", flush=True)
    # One fused kernel for the whole step (11 ms against the for-each version's 51–80 on two CPU cores).
    opt = torch.optim.Adam(model.parameters(), lr=args.lr, fused=True)
    state = {"iter": 0, "transitions": 0, "seconds": 0.0, "history": []}
    saved_pool = None
    if args.resume and (out / "last.pt").exists():
        ck = torch.load(out / "last.pt", map_location=device, weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        state = ck["state"]
        saved_pool = ck.get("pool")
        print(f"resumed at iteration {state['iter']} ({state['transitions']} transitions)", flush=True)
        # The weights keep the standardisation they were trained with, whatever the folder's stats.json says
        # (a folder prepared with more clips, e.g. `comet prep --onset-stop`, has its own).
        if "stats" in ck and ds.use_stats(ck["stats"]):
            print("standardising with the checkpoint's stats, not the data folder's", flush=True)
    ranks.agree(state["iter"], "the iteration to start from (every node must see the same OUT)")
    ranks.barrier()  # every rank has read last.pt before rank 0 rewrites it
    save_checkpoint(out, model, opt, state, args, saved_pool, ds.stats_dict)

    # The shared stream draws the global batch alike on every rank; the noise and pool refreshes are per rank.
    rng = np.random.default_rng(args.seed + state["iter"])
    gen = torch.Generator(device=device).manual_seed(ranks.seed(args.seed + state["iter"]))
    pool_rng = ranks.own_rng(rng, args.seed + state["iter"])
    val = validation_subset(ds, args, device)

    print(
        f"params: decoder {parameter_count(model.decoder)}, encoder {parameter_count(model.encoder)}; "
        f"{rows_per_epoch} training rows, {iters_per_epoch} iterations/epoch, {total_iters} planned",
        flush=True,
    )
    pool = bounds = rest_starts = feedback = bank = walk_bank = None
    if getattr(args, "drift_pool", 0) > 0:
        bounds = ground_bounds(ds, np.random.default_rng(7), foot_max_m=getattr(args, "drift_foot_max_m", None))
        rows = torch.from_numpy(starts[rng.integers(0, len(starts), size=args.drift_pool)]).to(device)
        rgf_path = getattr(args, "drift_rgf", None)
        feedback = (
            Feedback(json.loads(Path(rgf_path).read_text()), alpha=getattr(args, "drift_rgf_alpha", 0.01), dtype=torch.float32, device=device)
            if rgf_path
            else None
        )
        goal_frac = getattr(args, "drift_goal_frac", 0.0)
        rgf_frac = getattr(args, "drift_rgf_frac", 0.5) if feedback else 0.0
        pool, how = restore_pool(DriftPool.start(ds, rows, goal_frac, rng, rgf_frac), saved_pool, goal_frac, rgf_frac)
        pool = ranks.split(pool)  # the whole pool is drawn and restored alike everywhere; each rank runs its share
        # Clip starts that leave room for a drift step inside the clip.
        rest_starts = np.intersect1d(clip_first_rows(ds), starts)
        if getattr(args, "w_nearest", 0.0):
            bank, bounds["nearest_m"] = nearest_bank(
                ds, np.random.default_rng(7), args.nearest_bank, args.nearest_quantile, velocity_s=args.nearest_velocity_s
            )
        if getattr(args, "w_walking", 0.0):
            walk_bank, bounds["walking_m"] = walking_bank(
                ds, np.random.default_rng(8), args.nearest_bank, args.nearest_quantile, tuple(args.walking_mps)
            )
        if getattr(args, "w_walking_hands", 0.0):
            bounds["walking_wrist_m"] = walking_wrist_height(ds, tuple(args.walking_mps))
        print(f"drift pool: {args.drift_pool} rollouts ({how}); ground bounds {json.dumps(bounds)}", flush=True)

    def saved_pool_state():
        return None if pool is None else pool_state(ranks.gather(pool), goal_frac, rgf_frac)

    # Indices into `starts` of the windows that begin a clip (for --rest-start-frac).
    rest_idx = np.flatnonzero(np.isin(starts, clip_first_rows(ds)))
    still_idx = still_starts(ds, starts, ends) if getattr(args, "still_frac", 0.0) > 0 else np.zeros(0, dtype=np.int64)
    if len(still_idx):
        print(f"still starts: {len(still_idx)} of {len(starts)}", flush=True)
    onset_idx = onset_starts(ds, starts, ends) if getattr(args, "onset_frac", 0.0) > 0 else np.zeros(0, dtype=np.int64)
    if len(onset_idx):
        print(f"onset starts: {len(onset_idx)} of {len(starts)}", flush=True)
    reach_frac = getattr(args, "reach_frac", 0.0)
    empty = np.zeros(0, dtype=np.int64)
    wants_reach = reach_frac > 0 or any(
        getattr(args, a, 0.0) > 0 for a in ("drift_pose_reach_frac", "drift_reach_start_frac")
    )
    reach_idx, reach_slot, reach_row = reach_starts(ds, starts, ends, args.steps) if wants_reach else (empty,) * 3
    if len(reach_idx):
        print(f"reach starts: {len(reach_idx)} of {len(starts)}", flush=True)
    # The pool's reach restarts: a hand about to rise (the window's start) or at its top or bottom (its goal frame).
    pool_reach_rows = np.concatenate([starts[reach_idx], reach_row]) if len(reach_idx) else empty
    t_start = ranks.now() - state["seconds"]
    warmup_until = ranks.now() + 60 * getattr(args, "encoder_warmup_minutes", 0.0)
    warming = False
    t_ckpt = ranks.now()
    t_log, n_log = time.time(), 0
    acc = {}
    while state["iter"] < total_iters:
        # Progress drives the schedules; with a time budget, whichever of iterations and time is further along.
        progress = state["iter"] / total_iters
        if args.max_minutes:
            progress = max(progress, (ranks.now() - t_start) / (args.max_minutes * 60))
        p_ar = ar_probability(progress, args)
        steps = rollout_steps(progress, args)
        lr_scale = 1.0 - 0.9 * max(0.0, progress - args.decay_from) / max(1.0 - args.decay_from, 1e-9)
        for group in opt.param_groups:
            group["lr"] = args.lr * lr_scale
        idx = rng.integers(0, len(starts), size=args.batch)
        idx, _ = draw_share(idx, getattr(args, "rest_start_frac", 0.0), rest_idx, rng)
        idx, _ = draw_share(idx, getattr(args, "onset_frac", 0.0), onset_idx, rng)
        idx, still = draw_share(idx, getattr(args, "still_frac", 0.0), still_idx, rng)
        reaching = np.zeros(len(idx), dtype=bool)
        if len(reach_idx):
            reaching = rng.random(len(idx)) < reach_frac
            k = rng.integers(0, len(reach_idx), size=len(idx))
            idx, still = np.where(reaching, reach_idx[k], idx), still & ~reaching
        goal_cfg = {
            "extreme_frac": getattr(args, "extreme_goal_frac", 0.0),
            "stand_when_free": getattr(args, "stand_when_free", False),
            "hands_when_asked": getattr(args, "hands_when_asked", False),
            "free_rows": still,
        }
        goals, goal_mask = sample_goals(ds, starts[idx], ends[idx], args.steps, rng, goal_cfg)
        if reaching.any():
            goals, goal_mask = reach_goals(ds, goals, goal_mask, reaching, reach_slot[k], reach_row[k])
        start = torch.from_numpy(starts[idx]).to(device)
        start, goals, goal_mask = start[share], goals[share], goal_mask[share]  # this rank's slice
        if warming != (ranks.now() < warmup_until):
            # A fixed decoder while the encoder learns to explain the data to it (Adam skips gradient-less weights).
            warming = not warming
            model.decoder.requires_grad_(not warming)
            print(f"encoder warm-up {'starts' if warming else 'ends'} at iteration {state['iter']}", flush=True)
        losses = rollout_losses(model, ds, start, goals, goal_mask, steps, p_ar, args, gen)
        if pool is not None and not warming and progress >= getattr(args, "drift_from", 0.0):
            pool = refresh_pool(
                ds,
                pool,
                starts,
                pool_rng,
                30 * args.drift_life_s,
                getattr(args, "drift_skip", 0) + args.drift_steps,
                getattr(args, "drift_perturb_m", 0.0),
                30 * getattr(args, "drift_goal_every_s", 4.0),
                rest_starts,
                getattr(args, "drift_rest_frac", 0.0),
                getattr(args, "drift_wrist_frac", 0.0),
                getattr(args, "drift_long_frac", 0.0),
                30 * getattr(args, "drift_long_life_s", 120.0),
                getattr(args, "drift_lost_m", 0.0),
                getattr(args, "drift_pose_frac", 0.0),
                reach_row,
                getattr(args, "drift_pose_reach_frac", 0.0),
                pool_reach_rows,
                getattr(args, "drift_reach_start_frac", 0.0),
            )
            drift, pool = drift_losses(model, ds, pool, args, gen, bounds, feedback, bank, walk_bank)
            losses["ground"], losses["drift_floor"], losses["progress"] = drift["ground"], drift["floor"], drift["progress"]
            losses["stand"] = drift["stand"]
            losses["ground_free"] = drift["ground_free"]
            losses["loss"] = losses["loss"] + drift["ground_weighted"]
            if getattr(args, "w_floor", 0.0):
                losses["loss"] = losses["loss"] + args.w_floor * drift["floor"]
            if getattr(args, "w_progress", 0.0):
                losses["loss"] = losses["loss"] + args.w_progress * drift["progress"]
            if getattr(args, "w_stand", 0.0):
                losses["loss"] = losses["loss"] + args.w_stand * drift["stand"]
            if getattr(args, "w_turn", 0.0):
                losses["turn"] = drift["turn"]
                losses["loss"] = losses["loss"] + args.w_turn * drift["turn"]
            if getattr(args, "w_walking_hands", 0.0):
                losses["walking_hands"] = drift["walking_hands"]
                losses["loss"] = losses["loss"] + args.w_walking_hands * drift["walking_hands"]
            if getattr(args, "w_reach", 0.0):
                losses["reach"] = drift["reach"]
                losses["loss"] = losses["loss"] + args.w_reach * drift["reach"]
            if getattr(args, "w_nearest", 0.0):
                losses["nearest"] = drift["nearest"]
                losses["loss"] = losses["loss"] + args.w_nearest * drift["nearest"]
            if getattr(args, "w_walking", 0.0):
                losses["walking"] = drift["walking"]
                losses["loss"] = losses["loss"] + args.w_walking * drift["walking"]
            if getattr(args, "w_skate", 0.0):
                losses["drift_skate"] = drift["skate"]
                losses["loss"] = losses["loss"] + args.w_skate * drift["skate"]
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        ranks.average_gradients(model.parameters())
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        state["iter"] += 1
        epochs_before = state["transitions"] // rows_per_epoch
        state["transitions"] += args.batch * steps
        n_log += args.batch * steps
        for k, v in losses.items():
            acc[k] = acc.get(k, 0.0) + float(v.detach())
        acc["n"] = acc.get("n", 0) + 1
        epoch = state["transitions"] / rows_per_epoch
        # By rows seen, not iterations: with --steps-from an iteration moves fewer of them early on.
        end_of_epoch = state["transitions"] // rows_per_epoch > epochs_before
        elapsed = ranks.now() - t_start
        stop = (
            (args.max_iters and state["iter"] >= args.max_iters)
            or (args.max_minutes and elapsed > args.max_minutes * 60)
            or (getattr(args, "stop_minutes", 0.0) and elapsed > args.stop_minutes * 60)
        )
        if state["iter"] % args.log_every == 0 or end_of_epoch or stop or state["iter"] >= total_iters:
            dt = time.time() - t_log
            line = ranks.mean({k: v / acc["n"] for k, v in acc.items()})
            print(
                f"epoch {epoch:.3f} iter {state['iter']} p_ar {p_ar:.2f} loss {line['loss']:.4f} rec {line['rec']:.4f} "
                f"kl {line['kl']:.3f} pos_cm {100 * math.sqrt(line['pos']):.2f} ctrl_cm {100 * math.sqrt(line['ctrl']):.2f} "
                + (f"ground_cm {100 * math.sqrt(line['ground']):.2f} " if "ground" in line else "")
                + (f"ground_free_cm {100 * math.sqrt(line['ground_free']):.2f} " if "ground_free" in line else "")
                + f"floor_cm {100 * math.sqrt(line['floor']):.2f} "
                + (f"contact_cm {100 * math.sqrt(line['contact']):.2f} " if "contact" in line else "")
                + (f"skate_cm {100 * math.sqrt(line['skate']):.2f} " if "skate" in line else "")
                + (f"drift_skate_cm {100 * math.sqrt(line['drift_skate']):.2f} " if "drift_skate" in line else "")
                + (f"drift_floor_cm {100 * math.sqrt(line['drift_floor']):.2f} " if "drift_floor" in line else "")
                + (f"progress_mps {math.sqrt(line['progress']):.2f} " if "progress" in line else "")
                + (f"stand_mps {math.sqrt(line['stand']):.2f} " if "stand" in line else "")
                + (f"turn_rps {math.sqrt(line['turn']):.2f} " if "turn" in line else "")
                + (f"reach_cm {100 * math.sqrt(line['reach']):.2f} " if "reach" in line else "")
                + (f"nearest_cm {100 * math.sqrt(line['nearest']):.2f} " if "nearest" in line else "")
                + (f"walking_cm {100 * math.sqrt(line['walking']):.2f} " if "walking" in line else "")
                + (f"hands_cm {100 * math.sqrt(line['walking_hands']):.2f} " if "walking_hands" in line else "")
                + f"transitions/s {n_log / max(dt, 1e-9):.0f}",
                flush=True,
            )
            acc, t_log, n_log = {}, time.time(), 0
        if end_of_epoch or stop or state["iter"] >= total_iters:
            v = validate(model, ds, val, args, gen)
            state["seconds"] = ranks.now() - t_start
            record = {"epoch": round(epoch, 3), "iter": state["iter"], "p_ar": p_ar, "lr": args.lr * lr_scale, "minutes": state["seconds"] / 60, **v}
            state["history"].append(record)
            print("validation " + json.dumps(record), flush=True)
            if ranks.main:
                with open(out / "log.jsonl", "a") as f:
                    f.write(json.dumps(record) + "\n")
            save_checkpoint(out, model, opt, state, args, saved_pool_state(), ds.stats_dict)
            t_ckpt = ranks.now()
        elif ranks.now() - t_ckpt > args.ckpt_minutes * 60:
            state["seconds"] = ranks.now() - t_start
            save_checkpoint(out, model, opt, state, args, saved_pool_state(), ds.stats_dict)
            t_ckpt = ranks.now()
        if stop:
            break
    return state


def main(argv=None):
    train(parse_args(argv))


if __name__ == "__main__":
    main()
