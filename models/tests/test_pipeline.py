"""Train -> resume -> export -> onnxruntime -> verify -> GMM on a tiny synthetic dataset the test writes itself."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from comet_train import evaluate, export, gmm, synthetic, train, verify
from comet_train.jsonio import dumps_f32

SMALL = ["--mlp-width", "32", "--mlp-layers", "4", "--batch", "16", "--steps", "4", "--threads", "1",
         "--val-samples", "16", "--log-every", "1"]  # fmt: skip


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("comet")
    data = synthetic.write_dataset(root / "data", clips=6, frames=60)
    out = root / "ckpt"
    args = train.parse_args(["--data", str(data), "--out", str(out), "--epochs", "50", "--max-iters", "2", *SMALL])
    state = train.train(args)
    return data, out, state


def goal_batch(ds, seed: int, goal_cfg: dict, size: int = 64):
    """`size` random 4-step training windows of `ds` and their pseudo-goals: starts, ends, idx, goals, mask."""
    from comet_train.data import sample_goals

    starts, ends = ds.starts("train", 4)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(starts), size)
    goals, mask = sample_goals(ds, starts[idx], ends[idx], 4, rng, goal_cfg)
    return starts, ends, idx, goals, mask


def test_one_training_step_writes_a_checkpoint(trained):
    data, out, state = trained
    assert state["iter"] == 2
    assert (out / "last.pt").exists() and (out / "args.json").exists()
    assert json.loads((out / "args.json").read_text())["steps"] == 4
    assert all(np.isfinite(v) for r in state["history"] for k, v in r.items() if isinstance(v, float))


def test_resume_continues_from_the_checkpoint(trained, tmp_path):
    data, out, _ = trained
    before = torch.load(out / "last.pt", weights_only=False)
    args = train.parse_args(["--data", str(data), "--out", str(out), "--epochs", "50", "--max-iters", "3", "--resume", *SMALL])
    state = train.train(args)
    assert state["iter"] == 3
    assert state["transitions"] == before["state"]["transitions"] + 16 * 4
    after = torch.load(out / "last.pt", weights_only=False)
    changed = [k for k in before["model"] if not torch.equal(before["model"][k], after["model"][k])]
    assert changed, "resumed training did not update the weights"


def test_export_round_trips_through_onnxruntime(trained, tmp_path):
    data, out, _ = trained
    model, _ = export.load_model(out / "last.pt")
    path = tmp_path / "comet.onnx"
    m = export.export_onnx(model.decoder, path)
    names = {i.name for i in m.graph.initializer}
    for n, _ in model.decoder.named_parameters():
        assert n in names
    assert m.opset_import[0].version == 20
    ops = {n.op_type for n in m.graph.node}
    assert ops <= {"MatMul", "Gemm", "Add", "Mul", "Sub", "LayerNormalization", "Gelu", "Softmax", "Reshape",
                   "Transpose", "Concat", "Unsqueeze", "Slice", "Shape", "Expand", "Gather", "Squeeze"}, ops
    rng = np.random.default_rng(0)
    feed = {"pose": rng.standard_normal((3, 265)).astype(np.float32),
            "intention": rng.uniform(-1, 1, (3, 7, 3)).astype(np.float32),
            "mask": np.array([[1, 0, 1, 1, 0, 0, 1], [0] * 7, [1] * 7], np.float32),
            "z": rng.standard_normal((3, 64)).astype(np.float32)}  # fmt: skip
    feed["intention"] *= feed["mask"][..., None]
    got = ort.InferenceSession(str(path)).run(["delta"], feed)[0]
    with torch.no_grad():
        want = model.decoder(*(torch.from_numpy(feed[k]) for k in ("pose", "intention", "mask", "z"))).numpy()
    assert np.abs(got - want).max() < 1e-5
    meta = export.metadata(model, json.loads((data / "stats.json").read_text()), export.training_summary(torch.load(out / "last.pt", weights_only=False), data))
    assert meta["architecture"]["mlp_width"] == 32 and len(meta["stats"]["pose_mean"]) == 265
    json.loads(dumps_f32(meta))


def test_verify_writes_a_decoder_golden(trained, tmp_path):
    data, out, _ = trained
    model, _ = export.load_model(out / "last.pt")
    path = tmp_path / "comet.onnx"
    export.export_onnx(model.decoder, path)
    golden = tmp_path / "decoder.json"
    worst = verify.run(out / "last.pt", path, data, golden, steps=5)
    g = json.loads(golden.read_text())
    assert len(g["steps"]) == 5 and len(g["steps"][0]["delta"]) == 136 and worst < 1e-5


def test_evaluation_and_gmm_run(trained, tmp_path):
    data, out, _ = trained
    model, _ = export.load_model(out / "last.pt")
    ds = verify.Dataset(data)
    free = evaluate.free_rollout(model.decoder, ds, 0, 1.0, 2, 0)
    assert free["finite"] in (True, False) and len(free["pelvis_height_m"]) == 2
    assert 0.0 <= free["grounded_share"] <= 1.0
    goal = evaluate.goal_reaching(model.decoder, ds, 0, 4, 0, seconds=1.0)
    assert 0.0 <= goal["success_rate"] <= 1.0
    goal = evaluate.goal_reaching(model.decoder, ds, 0, 4, 0, seconds=1.0, guidance=(5.0, 0.5))
    assert goal["finite"] and goal["guidance"] == [5.0, 0.5]
    target = tmp_path / "gmm.json"
    gmm.main(["--data", str(data), "--out", str(target), "--k", "2", "--max-frames", "100"])
    g = json.loads(target.read_text())
    assert g["k"] == 2 and g["dim"] == 133 and np.array(g["covariances"]).shape == (2, 133, 133)
    assert abs(sum(g["weights"]) - 1) < 1e-5


def test_feedback_pulls_f_toward_the_nearest_mean_stops_near_the_goal_and_leaves_a_goal_free_row():
    from comet_train import features as F
    from comet_train.rollout import Feedback

    eye = np.eye(133).tolist()
    gmm_dict = {"means": [[0.0] * 133, [5.0] * 133], "covariances": [eye, eye]}
    rgf = Feedback(gmm_dict, alpha=0.1, stop_m=1.0)
    pose = torch.zeros(3, F.POSE_DIM)
    pose[:, : F.RGF_DIM] = 1.0  # nearer the zero mean
    root = torch.zeros(3, 3)
    goals = torch.zeros(3, 6, 3)
    goals[0, 0, 0] = 3.0  # sample 0: a far goal
    goals[1, 0, 0] = 0.5  # sample 1: the goal is within the stop distance
    mask = torch.tensor([[1.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0], [0.0] * 6])  # sample 2: no goal
    delta, active = rgf.correct(torch.zeros(3, F.DELTA_DIM), pose, root, goals, mask, torch.ones(3, dtype=torch.bool))
    assert torch.allclose(delta[:, F.DELTA_HEIGHT], torch.tensor([-0.1, -0.1, 0.0]))
    assert torch.allclose(delta[:2, F.DELTA_ROT6D :], torch.full((2, 132), -0.1))
    assert torch.equal(delta[2], torch.zeros(F.DELTA_DIM)), "a goal-free row is not pulled (feedback.rs)"
    assert active.tolist() == [True, False, True]


def test_constant_delta_channels_stay_at_their_mean(trained):
    """A channel constant in the data (std stored as the placeholder 1) is written as its mean, whatever the
    network predicts (FORMAT.md, "Constant channels")."""
    from comet_train.data import Stats

    stats = {"pose_mean": [0.0] * 4, "pose_std": [1.0] * 4, "delta_mean": [0.5, 0.0, 0.0], "delta_std": [1.0, 0.2, 1.0]}
    s = Stats(stats)
    assert s.delta_constant == [0, 2]
    raw = s.delta_raw(torch.tensor([[3.0, 1.0, -2.0]]))
    assert torch.allclose(raw, torch.tensor([[0.5, 0.2, 0.0]]))
    s = Stats({**stats, "delta_constant": [1]})
    assert torch.allclose(s.delta_raw(torch.tensor([[3.0, 1.0, -2.0]])), torch.tensor([[3.5, 0.0, -2.0]]))


def test_prior_z_training_step_runs(trained, tmp_path):
    data, _, _ = trained
    out = tmp_path / "prior"
    args = train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "1", "--prior-z-frac", "0.5", *SMALL])
    state = train.train(args)
    assert state["iter"] == 1 and (out / "last.pt").exists()


def test_guidance_extrapolates_from_the_goal_free_step():
    """rollout.guided is the runtime's Model::predict_guided: δ(I) + w·(δ(I) − δ(∅)), w per channel group, and
    the plain step for rows without an active token."""
    from comet_train import features as F
    from comet_train.rollout import TRAJECTORY_CHANNELS, guided

    def step(pose_s, tokens, mask, z):  # a stand-in decoder: δ = 1 + (sum of the active tokens)
        return torch.ones(pose_s.shape[0], F.DELTA_DIM) + (tokens * mask[..., None]).sum((1, 2))[:, None]

    tokens = torch.zeros(2, 7, 3)
    tokens[:, 0, 0] = 0.5
    mask = torch.tensor([[1.0, 0, 0, 0, 0, 0, 0], [0.0] * 7])
    out = guided(step, torch.zeros(2, 5), tokens, mask, torch.zeros(2, 64), (4.0, 0.5))
    assert torch.allclose(out[0, :TRAJECTORY_CHANNELS], torch.full((TRAJECTORY_CHANNELS,), 1.5 + 4.0 * 0.5))
    assert torch.allclose(out[0, TRAJECTORY_CHANNELS:], torch.full((F.DELTA_DIM - TRAJECTORY_CHANNELS,), 1.75))
    assert torch.allclose(out[1], torch.ones(F.DELTA_DIM))
    plain = guided(step, torch.zeros(2, 5), tokens, mask, torch.zeros(2, 64), (0.0, 0.0))
    assert torch.equal(plain, step(torch.zeros(2, 5), tokens, mask, None))


def test_guidance_with_a_torch_decoder_shares_the_pose_mlp_and_matches_two_full_passes():
    from comet_train import features as F
    from comet_train.model import Comet
    from comet_train.rollout import guided

    decoder = Comet({"mlp_width": 32, "mlp_layers": 4}).decoder.eval()
    calls = []
    decoder.pose_mlp.register_forward_hook(lambda *_: calls.append(1))
    g = torch.Generator().manual_seed(0)
    pose, tokens, z = torch.randn(4, F.POSE_DIM, generator=g), torch.randn(4, 7, 3, generator=g), torch.randn(4, 64, generator=g)
    mask = torch.tensor([[1.0, 0, 0, 0, 0, 0, 1], [0.0] * 7, [0, 1.0, 1, 0, 0, 0, 0], [0.0] * 6 + [1.0]])
    with torch.no_grad():
        shared = guided(decoder, pose, tokens, mask, z, (7.0, 0.5))
        assert len(calls) == 1, "one pose-MLP pass for both"
        two_passes = guided(lambda *a: decoder(*a), pose, tokens, mask, z, (7.0, 0.5))
    assert torch.allclose(shared, two_passes, atol=1e-5)


def test_the_encoder_runs_only_on_the_rows_that_decode_its_sample(trained):
    from comet_train.data import Dataset
    from comet_train.model import Comet

    data, _, _ = trained
    ds = Dataset(data)
    starts, _, idx, goals, mask = goal_batch(ds, 1, {})
    model = Comet({"mlp_width": 32, "mlp_layers": 4})
    rows = []
    model.encoder.register_forward_hook(lambda m, inputs, out: rows.append(inputs[0].shape[0]))
    for frac, expect in ((1.0, []), (0.0, [64] * 4)):
        rows.clear()
        args = train.parse_args(["--data", str(data), "--out", "unused", "--prior-z-frac", str(frac), *SMALL])
        args.prior_z_frac = frac
        out = train.rollout_losses(model, ds, torch.from_numpy(starts[idx]), goals, mask, 4, 1.0, args, torch.Generator())
        assert torch.isfinite(out["loss"])
        assert rows == expect, (frac, rows)
    rows.clear()
    args.prior_z_frac = 0.75
    train.rollout_losses(model, ds, torch.from_numpy(starts[idx]), goals, mask, 4, 1.0, args, torch.Generator().manual_seed(2))
    assert len(rows) == 4 and all(0 < r < 40 for r in rows), rows  # about a quarter of 64 rows each step


def test_drift_pool_training_step_runs_and_the_ground_loss_is_zero_in_range(trained, tmp_path):
    data, _, _ = trained
    out = tmp_path / "drift"
    args = train.parse_args(
        ["--data", str(data), "--out", str(out), "--max-iters", "2", "--drift-pool", "8", "--drift-steps", "2", *SMALL]
    )
    state = train.train(args)
    assert state["iter"] == 2 and (out / "last.pt").exists()
    x = torch.tensor([-0.1, 0.0, 0.05, 0.3])
    assert torch.allclose(train.outside(x, 0.0, 0.1), torch.tensor([0.01, 0.0, 0.0, 0.04]))


def test_drift_pool_restarts_non_finite_rollouts(trained):
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    pool = train.DriftPool.start(ds, torch.arange(4), 0.0, np.random.default_rng(0))
    pose = pool.pose.clone()
    pose[2, 0] = float("nan")
    pool = train.replace(pool, pose=pose)
    fresh = train.refresh_pool(ds, pool, starts, np.random.default_rng(0), 1e9, 1)
    assert torch.isfinite(fresh.pose).all() and torch.equal(fresh.pose[[0, 1, 3]], pose[[0, 1, 3]])
    assert not fresh.goal_mask.any(), "a goal-free pool gets no goals"


def test_drift_pool_long_lived_share_and_lost_rollouts(trained):
    from comet_train import features as F
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:1]).repeat(64), 0.0, np.random.default_rng(0))
    # Moved off its data row, a row that restarts changes; a life of one step restarts every short-lived row.
    pose = pool.pose.clone()
    pose[:, F.POSE_HEIGHT] += 0.01
    pool = train.replace(pool, pose=pose)
    fresh = train.refresh_pool(ds, pool, starts, np.random.default_rng(1), 1.0, 1, long_frac=0.5, long_life_frames=1e9)
    kept = (fresh.pose == pose).all(-1)
    assert kept[:32].all() and not kept[32:].any(), "the first half lives long, the rest restarts"
    # A rollout floated 0.5 m off the floor restarts when lost_m says so, and only then.
    pose = train.shift_height(pool.pose, torch.tensor([0.5 if i == 5 else 0.0 for i in range(64)]))
    floated = train.replace(pool, pose=pose)
    lost = train.refresh_pool(ds, floated, starts, np.random.default_rng(1), 1e9, 1, lost_m=0.3)
    same = (lost.pose == pose).all(-1)
    assert not same[5] and same[torch.arange(64) != 5].all()
    assert (train.refresh_pool(ds, floated, starts, np.random.default_rng(1), 1e9, 1).pose == pose).all()


def test_drift_walkers_get_pelvis_goals_1_to_3_m_away_and_a_new_one_when_due(trained, tmp_path):
    from comet_train import features as F
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    rng = np.random.default_rng(3)
    pool = train.DriftPool.start(ds, torch.arange(16), 0.5, np.random.default_rng(1))
    walkers = pool.walkers
    assert 0 < int(walkers.sum()) < 16
    pool = train.refresh_pool(ds, pool, starts, rng, 1e9, 1, goal_every_frames=30.0)
    assert torch.equal(pool.goal_mask[:, 0] > 0, walkers) and not pool.goal_mask[:, 1:].any()
    d = torch.linalg.vector_norm(pool.goals[walkers, 0, :2] - pool.root[walkers, :2], dim=-1)
    assert ((d >= 1.0 - 1e-5) & (d <= 3.0 + 1e-5)).all()
    assert torch.allclose(pool.goals[walkers, 0, 2], pool.pose[walkers, F.POSE_HEIGHT])
    # A goal that has not run out stays; one that has is replaced.
    kept = train.refresh_pool(ds, pool, starts, rng, 1e9, 1, goal_every_frames=30.0)
    assert torch.equal(kept.goals, pool.goals)
    due = train.replace(pool, goal_frames_left=torch.zeros(16))
    moved = train.refresh_pool(ds, due, starts, rng, 1e9, 1, goal_every_frames=30.0)
    assert not torch.equal(moved.goals[walkers], pool.goals[walkers])
    # A training step with walkers runs end to end.
    out = tmp_path / "walk"
    args = train.parse_args(
        ["--data", str(data), "--out", str(out), "--max-iters", "2", "--drift-pool", "8", "--drift-steps", "2",
         "--drift-goal-frac", "0.5", *SMALL]
    )
    assert train.train(args)["iter"] == 2


def test_drift_restarts_can_begin_at_clip_starts(trained):
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    rest = np.intersect1d(train.clip_first_rows(ds), starts)
    assert len(rest) > 0 and set(rest.tolist()) <= {c["first_row"] for c in ds.clips if c["split"] == "train"}
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:32] + 1), 0.0, np.random.default_rng(0))
    fresh = train.refresh_pool(ds, pool, starts, np.random.default_rng(1), 1.0, 1, rest_starts=rest, rest_frac=1.0)
    rest_poses = ds.poses[torch.from_numpy(rest)]
    for pose in fresh.pose:
        assert (rest_poses == pose).all(-1).any(), "every restart is a clip's first frame"


def test_drift_restarts_can_begin_at_a_reach(trained, tmp_path):
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    reach = starts[5:9]
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:32] + 1), 0.0, np.random.default_rng(0))
    fresh = train.refresh_pool(ds, pool, starts, np.random.default_rng(1), 1.0, 1, reach_starts=reach, reach_frac=1.0)
    reach_poses = ds.poses[torch.from_numpy(reach)]
    for pose in fresh.pose:
        assert (reach_poses == pose).all(-1).any(), "every restart is one of the reach rows"
    none = train.refresh_pool(ds, pool, starts, np.random.default_rng(1), 1.0, 1, reach_starts=reach, reach_frac=0.0)
    assert not all((reach_poses == pose).all(-1).any() for pose in none.pose)
    # Its walkers walk to pelvis goals, whatever share of wrist and whole-pose goals the pool asks for.
    walking = train.DriftPool.start(ds, torch.from_numpy(starts[:32] + 1), 1.0, np.random.default_rng(0))
    goals = lambda frac: train.refresh_pool(  # noqa: E731
        ds, walking, starts, np.random.default_rng(2), 1.0, 1, wrist_frac=0.5, pose_frac=0.5, reach_starts=reach,
        reach_frac=frac,
    ).goal_mask
    assert walking.walkers.all()
    assert (goals(1.0)[:, 0] == 1).all() and (goals(1.0)[:, 1:] == 0).all()
    assert (goals(0.0)[:, 1:] > 0).any()
    # The training loop hands the reach windows' rows to the pool.
    args = train.parse_args(
        ["--data", str(data), "--out", str(tmp_path / "reach"), "--max-iters", "2", "--drift-pool", "8",
         "--drift-steps", "2", "--drift-goal-frac", "0.5", "--drift-reach-start-frac", "1.0", *SMALL]
    )
    assert train.train(args)["iter"] == 2


def test_a_height_shift_moves_every_joint_and_keeps_velocities(trained):
    from comet_train import features as F
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    pose, root = ds.poses[:3], ds.roots[:3]
    dz = torch.tensor([0.1, -0.05, 0.0])
    shifted = train.shift_height(pose, dz)
    moved = F.world_positions(shifted, root) - F.world_positions(pose, root)  # [3, 22, 3]
    assert torch.allclose(moved[..., :2], torch.zeros(3, 22, 2), atol=1e-6)
    assert torch.allclose(moved[..., 2], dz[:, None].expand(3, 22), atol=1e-6)
    assert torch.allclose(shifted[:, F.POSE_HEIGHT] - pose[:, F.POSE_HEIGHT], dz)
    assert torch.equal(shifted[:, F.POSE_VELOCITIES :], pose[:, F.POSE_VELOCITIES :])


def test_the_floor_loss_counts_only_foot_depth_under_the_floor():
    from comet_train import features as F

    pos = torch.zeros(2, 22, 3)
    pos[0, F.FOOT_JOINTS[0], 2] = -0.03
    pos[0, F.FOOT_JOINTS[1], 2] = 0.2  # above the floor: free
    pos[1, 0, 2] = -0.5  # the pelvis is not a foot joint
    assert torch.isclose(train.under_floor(pos), torch.tensor(0.03**2 / 2))


def test_floor_loss_rest_starts_and_drift_skip_train(trained, tmp_path):
    data, _, _ = trained
    out = tmp_path / "floor"
    extra = ["--drift-pool", "8", "--drift-steps", "2", "--drift-skip", "3", "--drift-life-s", "60"]
    args = train.parse_args(
        ["--data", str(data), "--out", str(out), "--max-iters", "2", "--w-floor", "500", "--rest-start-frac", "1", *extra, *SMALL]
    )
    state = train.train(args)
    assert state["iter"] == 2 and (out / "last.pt").exists()


def test_the_drift_pool_skips_frames_without_gradients(trained):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 0.0, np.random.default_rng(0))
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    base = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", *SMALL])
    outs = {}
    for skip in (0, 3):
        args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--drift-skip", str(skip), *SMALL])
        gen = torch.Generator().manual_seed(0)
        losses, moved = train.drift_losses(model, ds, pool, args, gen, bounds)
        assert losses["ground"].requires_grad and all(torch.isfinite(v) for v in losses.values())
        assert torch.equal(moved.goal_frames_left, pool.goal_frames_left - skip - 2)
        outs[skip] = moved.pose
    assert base.drift_skip == 0
    # Three more frames (same seed, different draws): the pool ends elsewhere.
    assert not torch.allclose(outs[0], outs[3])


def _gmm_json(tmp_path, ds, k=2):
    from comet_train import features as F

    f = ds.poses[:, : F.RGF_DIM].double().numpy()
    g = gmm.GaussianMixture(n_components=k, covariance_type="full", reg_covar=1e-3, random_state=0).fit(f[:200])
    path = tmp_path / "gmm.json"
    path.write_text(json.dumps({"means": g.means_.tolist(), "covariances": g.covariances_.tolist()}))
    return path


def test_the_progress_loss_asks_walkers_far_from_their_goal_for_pace(trained, tmp_path):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--progress-mps", "0.6", *SMALL])
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    walkers = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0))
    # Goals 100 m away: an untrained decoder walks nowhere near 0.6 m/s toward them, so the loss is positive.
    far = train.new_goals(walkers, np.random.default_rng(0), 30.0)
    far.goals[:, 0, :2] = far.root[:, :2] + 100.0
    losses, _ = train.drift_losses(model, ds, far, args, torch.Generator().manual_seed(0), bounds)
    assert losses["progress"] > 0 and losses["progress"].requires_grad
    # Goal-free rollouts and walkers on their goal are free.
    idle = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 0.0, np.random.default_rng(0))
    losses, _ = train.drift_losses(model, ds, idle, args, torch.Generator().manual_seed(0), bounds)
    assert float(losses["progress"]) == 0.0
    near = replace_goals_at_pelvis(far)
    losses, _ = train.drift_losses(model, ds, near, args, torch.Generator().manual_seed(0), bounds)
    assert float(losses["progress"]) == 0.0


def replace_goals_at_pelvis(pool):
    goals = pool.goals.clone()
    goals[:, 0, :2] = pool.root[:, :2]
    return train.replace(pool, goals=goals)


def test_the_drift_pool_runs_its_rgf_share_with_feedback(trained, tmp_path):
    from comet_train.data import Dataset
    from comet_train.rollout import Feedback

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "1", *SMALL])
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    path = _gmm_json(tmp_path, ds)
    fb = Feedback(json.loads(path.read_text()), alpha=0.5, dtype=torch.float32)
    # Every row carries a goal: without one the feedback does not pull.
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:6]), 1.0, np.random.default_rng(0), rgf_frac=0.5)
    pool = train.new_goals(pool, np.random.default_rng(1), 120.0)
    assert 0 < int(pool.rgf.sum()) < 6
    _, plain = train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), bounds)
    _, fed = train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), bounds, fb)
    moved = ~torch.isclose(plain.pose, fed.pose, atol=1e-6).all(-1)
    assert torch.equal(moved, pool.rgf), "feedback changes exactly the rgf share"
    # And through the trainer's options.
    out = tmp_path / "rgf"
    extra = ["--drift-pool", "8", "--drift-steps", "2", "--drift-goal-frac", "0.5", "--drift-rgf", str(path), "--w-progress", "1",
             "--drift-rgf-alpha", "0.1"]  # fmt: skip
    state = train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "2", *extra, *SMALL]))
    assert state["iter"] == 2


def test_the_ground_loss_is_weighted_by_w_ground_and_reported_for_the_share_without_feedback(trained, tmp_path):
    from comet_train.data import Dataset
    from comet_train.rollout import Feedback

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    # Bounds no pose of the fixture meets, so every rollout pays the ground loss.
    bounds = {"foot": (5.0, 6.0), "pelvis": (5.0, 6.0)}
    fb = Feedback(json.loads(_gmm_json(tmp_path, ds).read_text()), dtype=torch.float32)
    # Every row carries a goal: without one the feedback does not pull.
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:6]), 1.0, np.random.default_rng(0), rgf_frac=0.5)
    pool = train.new_goals(pool, np.random.default_rng(1), 120.0)
    free = ~pool.rgf
    assert 0 < int(free.sum()) < 6
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "1", "--w-ground", "3", *SMALL])
    losses, moved = train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), bounds, fb)
    assert float(losses["ground"]) > 0
    assert torch.isclose(losses["ground_weighted"], 3 * losses["ground"])
    # ground_free is the mean over the share without feedback alone.
    lowest = train.F.world_positions(moved.pose, moved.root)[:, train.F.FOOT_JOINTS, 2].amin(-1)
    height = moved.pose[:, train.F.POSE_HEIGHT]
    per_row = train.outside(lowest, *bounds["foot"]) + train.outside(height, *bounds["pelvis"])
    assert torch.isclose(losses["ground"], per_row.mean())
    assert torch.isclose(losses["ground_free"], per_row[free].mean())


def test_ground_bounds_hold_the_data_and_the_foot_ceiling_can_be_lowered(trained):
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    b = train.ground_bounds(ds, np.random.default_rng(0))
    assert set(b) == {"foot", "pelvis"} and all(lo <= hi for lo, hi in b.values())
    # --drift-foot-max-m lowers the lowest foot's ceiling and leaves the rest.
    low = train.ground_bounds(ds, np.random.default_rng(0), foot_max_m=b["foot"][0] + 0.01)
    assert low["foot"] == (b["foot"][0], b["foot"][0] + 0.01) and low["pelvis"] == b["pelvis"]
    assert train.parse_args(["--data", "d", "--out", "o", "--drift-foot-max-m", "0.02"]).drift_foot_max_m == 0.02


def test_the_nearest_frame_loss_with_velocities_tells_a_glide_from_a_stand(trained, tmp_path):
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    bank, threshold = train.nearest_bank(ds, np.random.default_rng(0), 1_000, 0.99, velocity_s=0.2)
    assert bank.shape[1] == 132 and threshold > 0.0
    frame = ds.poses[torch.from_numpy(ds.rows("train")[:1])].clone()
    own = float(train.nearest_rms(frame, bank, 0.2))
    # The same posture carried over the floor at 1 m/s, every joint with it: 20 cm of velocity feature a joint.
    glide = frame.clone()
    glide[:, train.JOINT_VELOCITIES] = frame[:, train.JOINT_VELOCITIES] + torch.tensor([1.0, 0.0, 0.0]).repeat(22)
    assert float(train.nearest_rms(glide, bank, 0.2)) > own + 0.05
    # Positions alone cannot tell them apart.
    positions, _ = train.nearest_bank(ds, np.random.default_rng(0), 1_000, 0.99)
    assert float(train.nearest_rms(glide, positions)) == pytest.approx(float(train.nearest_rms(frame, positions)))
    out = tmp_path / "nearest-v"
    extra = ["--drift-pool", "4", "--drift-steps", "1", "--w-nearest", "1", "--nearest-bank", "500", "--nearest-velocity-s", "0.2"]
    state = train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "1", *extra, *SMALL]))
    assert state["iter"] == 1


def test_the_nearest_frame_loss_charges_the_distance_to_the_data_above_its_threshold(trained, tmp_path):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    bank, threshold = train.nearest_bank(ds, np.random.default_rng(0), 1_000, 0.99)
    assert bank.shape[1] == 66 and threshold > 0.0
    # A bank frame is its own nearest frame; lifted 10 cm, no frame is farther than itself.
    frame = torch.zeros(1, 265)
    frame[:, train.JOINT_POSITIONS] = bank[:1]
    assert float(train.nearest_rms(frame, bank)) < 1e-5
    lifted = float(train.nearest_rms(train.shift_height(frame, torch.tensor([0.1])), bank))
    assert 0.0 < lifted <= 0.1 + 1e-6
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 0.0, np.random.default_rng(0))
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "1", "--w-nearest", "1", *SMALL])

    def nearest(threshold_m):
        bounds = {"foot": (-10.0, 10.0), "pelvis": (-10.0, 10.0), "nearest_m": threshold_m}
        return train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), bounds, bank=bank)

    losses, moved = nearest(0.0)
    d = train.nearest_rms(moved.pose, bank)
    assert torch.isclose(losses["nearest"], d.pow(2).mean())
    assert losses["nearest"].requires_grad
    assert float(nearest(float(d.max()) + 1.0)[0]["nearest"].detach()) == 0.0
    # Without the bank there is nothing to measure against.
    with pytest.raises(ValueError, match="bank"):
        train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), {"foot": (0, 1), "pelvis": (0, 1)})
    # And through the trainer's options.
    out = tmp_path / "nearest"
    extra = ["--drift-pool", "4", "--drift-steps", "1", "--w-nearest", "1", "--nearest-bank", "500"]
    state = train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "1", *extra, *SMALL]))
    assert state["iter"] == 1


def test_average_takes_the_mean_of_the_snapshots_in_the_window(trained, tmp_path):
    from comet_train import average

    data, _, _ = trained
    run = tmp_path / "run"
    extra = ["--keep-snapshots", "--ckpt-minutes", "0"]
    train.train(train.parse_args(["--data", str(data), "--out", str(run), "--max-iters", "3", *extra, *SMALL]))
    snaps = sorted((run / "snapshots").glob("*.pt"))
    assert len(snaps) >= 2
    cks = [torch.load(p, weights_only=False) for p in snaps]
    minutes = [float(p.stem) for p in snaps]
    assert minutes == sorted(minutes) and all(abs(m - ck["state"]["seconds"] / 60) < 0.01 for m, ck in zip(minutes, cks))
    picked = average.snapshots(run, minutes[1], minutes[-1])
    assert picked == snaps[1:]
    ck = average.average(picked)
    name = next(k for k, v in ck["model"].items() if v.is_floating_point())
    expected = sum(c["model"][name].double() for c in cks[1:]) / len(picked)
    assert torch.allclose(ck["model"][name].double(), expected, atol=1e-7)
    assert ck["state"]["averaged"] == [p.stem for p in picked] and "opt" not in ck
    # The averaged checkpoint exports like any other, and says what it averaged.
    out = tmp_path / "avg.pt"
    average.main(["--run", str(run), "--from-minutes", "0", "--to-minutes", "1e9", "--out", str(out)])
    from comet_train import export

    (tmp_path / "m").mkdir()
    export.main(["--checkpoint", str(out), "--data", str(data), "--out", str(tmp_path / "m" / "comet.onnx")])
    meta = json.loads((tmp_path / "m" / "comet.json").read_text())
    assert meta["training"]["averaged_snapshots"] == [p.stem for p in snaps]
    assert meta["training"]["validation_of"] == "last snapshot"
    # With the data, the averaged weights are validated themselves, and the export reports that.
    average.main(["--run", str(run), "--from-minutes", "0", "--to-minutes", "1e9", "--out", str(out), "--data", str(data)])
    own = torch.load(out, weights_only=False)["state"]["averaged_validation"]
    assert {"val_rec", "val_kl", "val_pos_cm", "val_ar_rec", "val_ar_pos_cm", "val_one_step_foot_skate"} == set(own)
    assert all(np.isfinite(v) for v in own.values())
    # Not the last snapshot's numbers copied over: the mean's weights score differently.
    assert own["val_rec"] != cks[-1]["state"]["history"][-1]["val_rec"]
    export.main(["--checkpoint", str(out), "--data", str(data), "--out", str(tmp_path / "m" / "comet.onnx")])
    meta = json.loads((tmp_path / "m" / "comet.json").read_text())
    assert meta["training"]["final_validation"] == own and "validation_of" not in meta["training"]
    with pytest.raises(ValueError, match="no snapshots"):
        average.average(average.snapshots(run, 1e8, 1e9))


def test_resume_continues_the_drift_pool(trained, tmp_path, capsys):
    data, _, _ = trained
    out = tmp_path / "pool"
    extra = ["--drift-pool", "4", "--drift-steps", "2", "--drift-goal-frac", "0.5", "--drift-life-s", "1e6", *SMALL]
    train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "2", *extra]))
    saved = torch.load(out / "last.pt", weights_only=False)["pool"]
    assert saved["pose"].shape == (4, 265) and saved["goal_frac"] == 0.5
    capsys.readouterr()
    train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "3", "--resume", *extra]))
    assert "4 rollouts (restored)" in capsys.readouterr().out
    # The restored rollouts ran on from where they were (no restart: a life of 1e6 s), not from fresh data rows.
    after = torch.load(out / "last.pt", weights_only=False)["pool"]
    assert not torch.equal(after["pose"], saved["pose"]) and torch.equal(after["walkers"], saved["walkers"])

    # Directly: a pool of another size is not restored; other shares keep only the poses and roots.
    rng = np.random.default_rng(0)
    ds = train.Dataset(data)
    fresh = train.DriftPool.start(ds, torch.arange(4), 0.5, rng)
    pool, how = train.restore_pool(fresh, saved, 0.5, 0.0)
    assert how == "restored" and torch.equal(pool.pose, saved["pose"]) and torch.equal(pool.goals, saved["goals"])
    pool, how = train.restore_pool(fresh, saved, 0.25, 0.0)
    assert how.startswith("restored poses") and torch.equal(pool.pose, saved["pose"]) and pool.walkers is fresh.walkers
    small = train.DriftPool.start(ds, torch.arange(3), 0.5, rng)
    pool, how = train.restore_pool(small, saved, 0.5, 0.0)
    assert pool is small and "holds 4" in how
    assert train.restore_pool(fresh, None, 0.5, 0.0) == (fresh, "new")


def test_stop_minutes_ends_a_run_that_has_already_passed_it(trained, tmp_path):
    data, _, _ = trained
    out = tmp_path / "stop"
    # A tiny budget already spent: the first iteration stops and checkpoints, though 50 epochs are planned.
    args = train.parse_args(["--data", str(data), "--out", str(out), "--epochs", "50", "--stop-minutes", "1e-9", *SMALL])
    state = train.train(args)
    assert state["iter"] == 1 and (out / "last.pt").exists()


def _eval_model(ckpt):
    """The fixture's checkpoint as a model in eval mode (no dropout: the same seed gives the same step)."""
    from comet_train.model import Comet

    ck = torch.load(ckpt / "last.pt", weights_only=False)
    model = Comet(ck["cfg"])
    model.load_state_dict(ck["model"])
    return model.eval()


def _exported(data, out, tmp_path):
    """The fixture's checkpoint exported as a model folder: (model, checkpoint, comet.onnx path, comet.json)."""
    model, ck = export.load_model(out / "last.pt")
    onnx_path = tmp_path / "model" / "comet.onnx"
    onnx_path.parent.mkdir()
    export.export_onnx(model.decoder, onnx_path)
    meta = export.metadata(model, json.loads((data / "stats.json").read_text()), export.training_summary(ck, data))
    (onnx_path.parent / "comet.json").write_text(dumps_f32(meta))
    return model, ck, onnx_path, meta


def test_a_checkpoint_rebuilt_from_the_model_file_resumes_with_the_shipped_decoder(trained, tmp_path):
    from comet_train import from_onnx

    data, out, _ = trained
    model, ck, onnx_path, meta = _exported(data, out, tmp_path)

    run = tmp_path / "run"
    from_onnx.main(["--onnx", str(onnx_path), "--out", str(run)])
    rebuilt = torch.load(run / "last.pt", weights_only=False)
    shipped = model.decoder.state_dict()
    for k, v in shipped.items():
        assert torch.equal(rebuilt["model"][f"decoder.{k}"], v), k
    assert rebuilt["state"]["iter"] == ck["state"]["iter"] and rebuilt["cfg"]["mlp_width"] == 32

    # The warm-up trains the encoder alone; afterwards the decoder moves too.
    extra = ["--data", str(data), "--out", str(run), "--resume", *SMALL]
    train.train(train.parse_args([*extra, "--max-iters", str(ck["state"]["iter"] + 2), "--encoder-warmup-minutes", "60"]))
    warmed = torch.load(run / "last.pt", weights_only=False)["model"]
    assert all(torch.equal(warmed[f"decoder.{k}"], v) for k, v in shipped.items())
    assert any(not torch.equal(warmed[k], rebuilt["model"][k]) for k in warmed if k.startswith("encoder."))
    train.train(train.parse_args([*extra, "--max-iters", str(ck["state"]["iter"] + 3)]))
    tuned = torch.load(run / "last.pt", weights_only=False)["model"]
    assert any(not torch.equal(tuned[f"decoder.{k}"], v) for k, v in shipped.items())

    # A run is not overwritten, and a file that is not a model is refused with a message.
    with pytest.raises(SystemExit, match="exists"):
        from_onnx.main(["--onnx", str(onnx_path), "--out", str(run)])
    broken = tmp_path / "broken" / "comet.onnx"
    broken.parent.mkdir()
    broken.write_bytes(b"not a model")
    (broken.parent / "comet.json").write_text(dumps_f32(meta))
    with pytest.raises(SystemExit, match="cannot rebuild"):
        from_onnx.main(["--onnx", str(broken), "--out", str(tmp_path / "other")])


def test_the_encoder_file_carries_the_trained_encoder_into_a_rebuilt_checkpoint(trained, tmp_path):
    from comet_train import encoder_file, from_onnx

    data, out, _ = trained
    model, _, onnx_path, _ = _exported(data, out, tmp_path)
    enc = tmp_path / "encoder.pt"
    encoder_file.main(["--checkpoint", str(out / "last.pt"), "--out", str(enc)])
    run = tmp_path / "run"
    from_onnx.main(["--onnx", str(onnx_path), "--encoder", str(enc), "--out", str(run)])
    rebuilt = torch.load(run / "last.pt", weights_only=False)["model"]
    for k, v in model.encoder.state_dict().items():
        # float16 storage: within half-precision rounding of the trained weights.
        assert torch.allclose(rebuilt[f"encoder.{k}"], v, rtol=1e-3, atol=1e-4), k
    # A file of another kind is refused with a message, not a traceback.
    with pytest.raises(SystemExit, match="cannot rebuild"):
        from_onnx.main(["--onnx", str(onnx_path), "--encoder", str(onnx_path), "--out", str(tmp_path / "other")])


def test_contact_labels_hold_through_a_small_rise_and_release_above_the_exit_height():
    from comet_train.data import contact_labels

    heights = [0.01, 0.01, 0.05, 0.06, 0.05, 0.09, 0.05]
    pos = np.zeros((len(heights), 22, 3), dtype=np.float32)
    pos[:, 10, 2] = heights  # left toes; the left ankle 6 cm above them
    pos[:, 7, 2] = np.array(heights) + 0.06
    pos[:, [8, 11], 2] = 0.3  # the right foot in the air
    labels = contact_labels(pos, [(0, len(heights))])
    # The same sequence as contact.rs's hysteresis test.
    assert labels[:, 0].tolist() == [True, True, True, True, True, False, False]
    assert not labels[:, 1].any()


def test_the_naturalness_flags_train_and_log_the_contact_loss(tmp_path):
    data = synthetic.write_dataset(tmp_path / "data", clips=6, frames=60)
    out = tmp_path / "ckpt"
    args = train.parse_args([
        "--data", str(data), "--out", str(out), "--epochs", "50", "--max-iters", "2", *SMALL,
        "--w-contact", "1000", "--extreme-goal-frac", "0.5", "--stand-when-free", "--still-frac", "0.5",
    ])  # fmt: skip
    train.train(args)
    ck = torch.load(out / "last.pt", weights_only=False)
    assert ck["state"]["iter"] == 2
    assert all(torch.isfinite(v).all() for v in ck["model"].values())


def test_the_skate_loss_charges_a_sliding_lowest_foot_at_any_height_and_not_a_planted_one():
    prev = torch.zeros(3, 22, 3)
    prev[:, :, 2] = 0.5  # everything but the feet far above the floor
    prev[:, [7, 8], 2] = 0.08  # ankles
    prev[:, [10, 11], 2] = 0.0  # toes on the floor
    pos = prev.clone()
    pos[:, :, 0] += 0.012  # the body moves 1.2 cm forward...
    pos[0, 10, 0] = 0.0  # ...sample 0 keeps its left toes planted (the right toes slide with the body)
    pos[0, [8, 11], 2] += 0.1  # and lifts its right foot
    pos[1, [10, 11], 2] = 0.0  # sample 1 slides both toes along the floor
    pos[2, [7, 8, 10, 11], 2] += 0.3  # sample 2 floats both feet: no way out
    per = [float(train.lowest_foot_slide(prev[i : i + 1], pos[i : i + 1])) for i in range(3)]
    slide = (0.012 - train.SKATE_TOLERANCE_M) ** 2
    assert per[0] < 1e-3 * slide
    assert per[1] == pytest.approx(slide, rel=1e-4)
    assert per[2] == pytest.approx(slide, rel=1e-4)
    # The gradient moves the sliding toes back, not up.
    moved = pos[1:2].clone().requires_grad_(True)
    train.lowest_foot_slide(prev[1:2], moved).backward()
    assert moved.grad[0, 10, 0] > 0 and moved.grad[0, 10, 2] == 0
    # A swing (5 cm a frame) pays the cap and no gradient: the data's feet do that too.
    swing = pos[1:2].clone()
    swing[0, [7, 8, 10, 11], 0] = 0.05
    swing.requires_grad_(True)
    assert float(train.lowest_foot_slide(prev[1:2], swing)) == pytest.approx(train.SKATE_CAP_M**2, rel=1e-3)
    train.lowest_foot_slide(prev[1:2], swing).backward()
    assert swing.grad.abs().max() == 0


def test_the_skate_loss_trains_in_the_rollouts_and_the_drift_pool(tmp_path, capsys):
    data = synthetic.write_dataset(tmp_path / "data", clips=6, frames=60)
    out = tmp_path / "ckpt"
    args = train.parse_args([
        "--data", str(data), "--out", str(out), "--epochs", "50", "--max-iters", "2", *SMALL,
        "--w-skate", "1000", "--drift-pool", "4", "--drift-steps", "2",
    ])  # fmt: skip
    train.train(args)
    progress = capsys.readouterr().out
    assert " skate_cm " in progress and " drift_skate_cm " in progress
    ck = torch.load(out / "last.pt", weights_only=False)
    assert all(torch.isfinite(v).all() for v in ck["model"].values())


def test_onset_starts_are_the_still_rows_a_walk_sets_off_from():
    from types import SimpleNamespace

    # Clip 1 (rows 0-199) stands for 30 frames, then walks at 1.2 m/s; clip 2 (rows 200-399) only stands.
    positions = torch.zeros(400, 22, 3)
    positions[30:200, :, 0] = 0.04 * torch.arange(1, 171, dtype=torch.float32)[:, None]
    starts = np.array([0, 10, 28, 40, 200, 250])
    ends = np.array([200, 200, 200, 200, 400, 400])
    onsets = train.onset_starts(SimpleNamespace(positions=positions), starts, ends)
    assert onsets.tolist() == [0, 1, 2]  # not mid-walk (40), not a stand that never leaves (200, 250)
    # From frame 0 the walk is 1 m away only after 54 frames: a shorter horizon misses it.
    assert train.onset_starts(SimpleNamespace(positions=positions), starts, ends, horizon=50).tolist() == [1, 2]


def test_the_drift_pool_trains_beside_onset_starts_and_a_lower_foot_ceiling(tmp_path, capsys):
    data = synthetic.write_dataset(tmp_path / "data", clips=6, frames=60)
    out = tmp_path / "ckpt"
    args = train.parse_args([
        "--data", str(data), "--out", str(out), "--epochs", "50", "--max-iters", "2", *SMALL,
        "--drift-pool", "4", "--drift-steps", "2", "--drift-foot-max-m", "0.02", "--onset-frac", "0.5",
    ])  # fmt: skip
    train.train(args)
    assert " ground_cm " in capsys.readouterr().out
    ck = torch.load(out / "last.pt", weights_only=False)
    assert all(torch.isfinite(v).all() for v in ck["model"].values())


def goal_windows(tmp_path, seed: int):
    """A small synthetic dataset and 64 random 4-step windows of its training split, for the goal sampler."""
    from comet_train.data import Dataset

    data = synthetic.write_dataset(tmp_path / "data", clips=6, frames=60)
    ds = Dataset(data)
    starts, ends = ds.starts("train", 4)
    rng = np.random.default_rng(seed)
    return data, ds, starts, ends, rng, rng.integers(0, len(starts), size=64)


def test_wrist_goals_at_the_window_extremes_and_no_goal_only_when_standing(tmp_path):
    from comet_train.data import sample_goals

    _, ds, starts, ends, rng, idx = goal_windows(tmp_path, 3)
    goals, mask = sample_goals(ds, starts[idx], ends[idx], 4, rng, {"extreme_frac": 1.0, "no_goal_p": 0.0})
    # Every sample aims a wrist, at the highest or lowest wrist height of its window.
    assert (mask[:, 4:].sum(1) > 0).all()
    for i in range(len(idx)):
        lo, hi = starts[idx[i]] + 4, ends[idx[i]]
        z = ds.positions[lo:hi, 20:22, 2]
        for w in (0, 1):
            if mask[i, 4 + w] > 0 and goals[i, 4 + w, 2] in (z[:, w].max(), z[:, w].min()):
                break
        else:
            raise AssertionError(f"sample {i}: no wrist goal at its window's extreme")
    # With every sample left without goals, --stand-when-free gives the moving ones their pelvis goal back.
    _, free = sample_goals(ds, starts[idx], ends[idx], 4, rng, {"no_goal_p": 1.0, "stand_when_free": True})
    moving = [np.linalg.norm(ds.positions[starts[i] : ends[i], 0, :2].numpy() - ds.positions[starts[i], 0, :2].numpy(), axis=-1).max() > 0.25 for i in idx]
    assert (free[:, 0].numpy() > 0).tolist() == moving


def test_a_hand_that_rises_in_the_window_has_its_goal_with_hands_when_asked(tmp_path):
    from comet_train.data import rising_wrists, sample_goals

    data, ds, starts, ends, rng, idx = goal_windows(tmp_path, 5)
    rising = rising_wrists(ds, starts[idx], ends[idx], raise_m=0.05)
    for i in range(len(idx)):
        z = ds.positions[starts[idx[i]] : ends[idx[i]], 20:22, 2]
        assert rising[i].tolist() == ((z.amax(0) - z[0]) >= 0.05).tolist()
    assert rising.any() and not rising.all(), "the synthetic walks raise some hands and not others"
    cfg = {"no_goal_p": 1.0, "hands_when_asked": True, "raise_m": 0.05}
    _, mask = sample_goals(ds, starts[idx], ends[idx], 4, rng, cfg)
    # Every other goal dropped: exactly the rising wrists are asked for.
    assert (mask[:, 4:6].numpy() > 0).tolist() == rising.tolist() and not mask[:, :4].any()
    # The training loop asks for them in its still rows too.
    args = train.parse_args(
        ["--data", str(data), "--out", str(tmp_path / "run"), "--max-iters", "2", "--still-frac", "0.5",
         "--hands-when-asked", *SMALL]
    )
    assert train.train(args)["iter"] == 2


def test_one_step_foot_skate_is_the_datas_for_an_exact_decoder_and_counts_a_sliding_one(trained):
    from comet_train import foot_skate

    data, _, _ = trained
    ds = verify.Dataset(data)
    rows = foot_skate.walking_rows(ds, "train", band=(0.0, math.inf))
    assert len(rows) > 0

    class DataDelta(torch.nn.Module):
        """Returns the data's own δ at `rows` (standardised), its root step pushed forward by `push_m`."""

        def __init__(self, push_m):
            super().__init__()
            self.z_embed = torch.nn.Linear(64, 64)
            self.push_m = push_m

        def forward(self, pose_s, tokens, mask, z):
            delta = ds.deltas[rows].clone()
            delta[:, 0] += self.push_m
            return ds.stats.delta(delta)

    exact = foot_skate.one_step_foot_skate(DataDelta(0.0), ds, rows)
    assert exact["rows"] == len(rows)
    assert abs(exact["prior_z"] - exact["data"]) <= 1.0 / len(rows) and exact["zero_z"] == exact["prior_z"]
    assert exact["prior_z_foot_error_cm_mean"] < 0.01
    pushed = foot_skate.one_step_foot_skate(DataDelta(0.5), ds, rows)
    assert pushed["prior_z"] == 1.0 and pushed["prior_z_foot_error_cm_mean"] > 40.0
    none = foot_skate.walking_rows(ds, "train", band=(1e6, math.inf))
    assert len(none) == 0 and foot_skate.one_step_foot_skate(DataDelta(0.0), ds, none) == {"rows": 0}


def test_report_prints_the_one_step_foot_skate_where_the_log_has_it():
    from comet_train import report

    old = {"epoch": 1.0, "minutes": 2.0, "p_ar": 0.5, "val_rec": 0.4, "val_kl": 3.0, "val_pos_cm": 1.0,
           "val_ar_rec": 0.5, "val_ar_pos_cm": 6.0}  # fmt: skip
    rows = report.table([old, old | {"val_one_step_foot_skate": 0.393}]).splitlines()
    assert rows[0].count("|") == rows[2].count("|") == rows[3].count("|") == 10
    assert rows[2].endswith("| – |") and rows[3].endswith("| 39.3 |")


def test_scheduled_sampling_ends_at_p_ar_final():
    args = train.parse_args(["--data", "d", "--out", "o", "--tf-until", "0.1", "--ramp-until", "0.5", "--p-ar-final", "0.8"])
    assert train.ar_probability(0.05, args) == 0.0
    assert train.ar_probability(0.3, args) == pytest.approx(0.4)
    assert train.ar_probability(0.5, args) == pytest.approx(0.8)
    assert train.ar_probability(0.99, args) == pytest.approx(0.8)
    free = train.parse_args(["--data", "d", "--out", "o", "--tf-until", "0.1", "--ramp-until", "0.5"])
    assert train.ar_probability(0.7, free) == 1.0


def test_rollouts_grow_from_steps_from_to_steps_over_the_ramp(trained, tmp_path):
    args = train.parse_args(["--data", "d", "--out", "o", "--steps", "30", "--steps-from", "10", "--tf-until", "0.1",
                             "--ramp-until", "0.5"])  # fmt: skip
    assert [train.rollout_steps(f, args) for f in (0.0, 0.1, 0.3, 0.5, 0.9)] == [10, 10, 20, 30, 30]
    assert train.rollout_steps(0.0, train.parse_args(["--data", "d", "--out", "o", "--steps", "30"])) == 30
    # A run counts the transitions its short rollouts made, and validates by rows seen.
    data, _, _ = trained
    out = tmp_path / "short"
    state = train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "3", "--epochs", "50",
                                          *SMALL, "--steps", "4", "--steps-from", "2", "--tf-until", "1"]))  # fmt: skip
    assert state["transitions"] == 3 * 16 * 2


def test_the_drift_pool_waits_for_drift_from(trained, tmp_path, capsys):
    data, _, _ = trained
    common = ["--data", str(data), "--max-iters", "2", "--epochs", "50", "--drift-pool", "8", "--drift-steps", "2", *SMALL]
    train.train(train.parse_args(["--out", str(tmp_path / "late"), "--drift-from", "0.5", *common]))
    late = [l for l in capsys.readouterr().out.splitlines() if l.startswith("epoch")]
    assert late and not any("ground_cm" in l for l in late)
    train.train(train.parse_args(["--out", str(tmp_path / "early"), *common]))
    early = [l for l in capsys.readouterr().out.splitlines() if l.startswith("epoch")]
    assert early and all("ground_cm" in l for l in early)


def test_the_stand_loss_charges_goal_free_and_arrived_rollouts_that_move(trained):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--stand-mps", "0", *SMALL])
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    # The untrained decoder moves its pelvis every frame: with nothing let pass, goal-free rollouts pay.
    idle = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 0.0, np.random.default_rng(0))
    losses, _ = train.drift_losses(model, ds, idle, args, gen(), bounds)
    assert losses["stand"] > 0 and losses["stand"].requires_grad
    # So do walkers at their goal; walkers 100 m from it do not.
    walkers = train.new_goals(train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0)), np.random.default_rng(0), 30.0)
    losses, _ = train.drift_losses(model, ds, replace_goals_at_pelvis(walkers), args, gen(), bounds)
    assert losses["stand"] > 0
    walkers.goals[:, 0, :2] = walkers.root[:, :2] + 100.0
    losses, _ = train.drift_losses(model, ds, walkers, args, gen(), bounds)
    assert float(losses["stand"]) == 0.0
    # A wrist walker stands once its goal is within reach, even with the hand far from it (1 m above).
    wrists = train.new_goals(train.replace(walkers, goal_frames_left=torch.zeros(4)), np.random.default_rng(0), 30.0, 1.0)
    slot = wrists.goal_mask.argmax(-1)
    wrists.goals[torch.arange(4), slot] = torch.cat([wrists.root[:, :2] + 0.2, wrists.pose[:, :1] + 1.0], -1)
    losses, _ = train.drift_losses(model, ds, wrists, args, gen(), bounds)
    assert losses["stand"] > 0
    wrists.goals[torch.arange(4), slot, :2] += 2.0
    losses, _ = train.drift_losses(model, ds, wrists, args, gen(), bounds)
    assert float(losses["stand"]) == 0.0
    # A pass speed above any the decoder reaches leaves everyone free.
    loose = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--stand-mps", "1000", *SMALL])
    losses, _ = train.drift_losses(model, ds, idle, loose, gen(), bounds)
    assert float(losses["stand"]) == 0.0


def test_drift_walkers_get_wrist_goals_in_the_single_joint_range(trained):
    from comet_train.data import Dataset

    data, _, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:64]), 1.0, np.random.default_rng(0))
    pool = train.new_goals(pool, np.random.default_rng(2), 120.0, wrist_frac=0.5)
    assert torch.equal(pool.goal_mask.sum(-1), torch.ones(64)), "one goal per walker"
    slot = pool.goal_mask.argmax(-1)
    wrists = slot >= 4
    assert 10 < int(wrists.sum()) < 54 and set(slot.tolist()) <= {0, 4, 5}
    point = pool.goals[torch.arange(64), slot]
    away = torch.linalg.vector_norm(point[:, :2] - pool.root[:, :2], dim=-1)
    assert bool(((away >= 0.5 - 1e-4) & (away <= 3.0 + 1e-4))[wrists].all())
    assert bool(((point[:, 2] >= 0.5) & (point[:, 2] <= 1.8))[wrists].all())
    assert bool((away[~wrists] >= 1.0 - 1e-4).all())
    plain = train.DriftPool.start(ds, torch.from_numpy(starts[:16]), 1.0, np.random.default_rng(0))
    none = train.new_goals(plain, np.random.default_rng(2), 120.0)
    assert bool((none.goal_mask[:, 0] == 1).all()), "without --drift-wrist-frac every goal is a pelvis goal"


def test_reach_windows_find_a_hand_that_rises_or_falls_after_the_rollout():
    from types import SimpleNamespace

    positions = torch.zeros(300, 22, 3)
    positions[:, 21, 2] = torch.clamp(0.8 + 0.07 * (torch.arange(300.0) - 50), 0.8, 1.5)  # right hand up at 50-60
    positions[:, 20, 2] = torch.clamp(1.2 - 0.05 * (torch.arange(300.0) - 200), 0.5, 1.2)  # left hand low from 200
    ds = SimpleNamespace(positions=positions)
    starts = np.arange(0, 260)
    ends = np.full(260, 300)
    idx, slot, row = train.reach_starts(ds, starts, ends, steps=10, horizon=30)
    ups, downs = idx[slot == 5], idx[slot == 4]
    # The right hand: windows that start 0.3 m or more below its top and see it 10-40 frames on; its highest point.
    assert len(ups) and ups.min() >= 50 - 40 and ups.max() <= 55 and bool((positions[row[slot == 5], 21, 2] >= 1.1).all())
    # The left hand: windows that see it 0.3 m lower and under 0.6 m, its lowest point.
    assert len(downs) and downs.min() > 150 and bool((positions[row[slot == 4], 20, 2] < positions[starts[downs], 20, 2] - 0.29).all())
    assert not set(range(60, 150)) & set(idx.tolist()), "a still hand is no reach"
    # Down to 0.7 m only, the same fall is the end of a gesture, not a low reach.
    positions[:, 20, 2] = torch.clamp(positions[:, 20, 2], min=0.7)
    assert not (train.reach_starts(ds, starts, ends, steps=10, horizon=30)[1] == 4).any()
    goals, mask = train.reach_goals(ds, torch.zeros(3, 6, 3), torch.zeros(3, 6), np.array([True, False, True]),
                                    np.array([5, 5, 4]), np.array([60, 0, 220]))  # fmt: skip
    assert mask.tolist() == [[0, 0, 0, 0, 0, 1], [0] * 6, [0, 0, 0, 0, 1, 0]]
    assert float(goals[0, 5, 2]) == float(positions[60, 21, 2]) and float(goals[2, 4, 2]) == float(positions[220, 20, 2])


def test_drift_walkers_can_get_a_whole_pose_set_down_near_them(trained):
    from comet_train import features as F
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    starts, _ = ds.starts("train", 4)
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:64]), 1.0, np.random.default_rng(0))
    pool = train.refresh_pool(ds, pool, starts, np.random.default_rng(4), 1e9, 1, pose_frac=0.5)
    whole = pool.goal_mask.sum(-1) == 6
    assert 10 < int(whole.sum()) < 54 and bool(((pool.goal_mask.sum(-1) == 1) | whole).all())
    goals = pool.goals[whole]
    away = torch.linalg.vector_norm(goals[:, 0, :2] - pool.root[whole, :2], dim=-1)
    assert bool((away <= 2.0 + 1e-4).all())
    # Each is a training row's pose, moved and turned: its joints keep their heights and their distances apart.
    bank = ds.poses[torch.from_numpy(starts), F.POSE_POSITIONS : F.POSE_VELOCITIES].reshape(-1, F.JOINT_COUNT, 3)
    bank = bank[:, F.CONTROLLABLE_JOINTS]
    for g in goals:
        same = (bank[..., 2] - g[:, 2]).abs().amax(-1) < 1e-5
        assert same.any(), "the heights are a training row's"
        spread = torch.cdist(g[None, :, :2], g[None, :, :2])
        assert torch.allclose(spread, torch.cdist(bank[same][:1, :, :2], bank[same][:1, :, :2]), atol=1e-4)
    # With pose_rows_frac 1 every whole pose is one of pose_rows: here one row, so each has its heights.
    row = starts[7]
    drawn = train.DriftPool.start(ds, torch.from_numpy(starts[:64]), 1.0, np.random.default_rng(0))
    drawn = train.refresh_pool(ds, drawn, starts, np.random.default_rng(4), 1e9, 1, pose_frac=1.0,
                               pose_rows=np.array([row]), pose_rows_frac=1.0)  # fmt: skip
    heights = ds.poses[row, F.POSE_POSITIONS : F.POSE_VELOCITIES].reshape(F.JOINT_COUNT, 3)[F.CONTROLLABLE_JOINTS, 2]
    assert bool((drawn.goal_mask.sum(-1) == 6).all())
    assert torch.allclose(drawn.goals[..., 2], heights.expand(64, -1), atol=1e-5)
    # Standing on a whole pose's pelvis goal with the hands far from theirs, the reach loss charges the walker.
    model = _eval_model(ckpt)
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "1", "--w-reach", "1", *SMALL])
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    on = pool.goals.clone()
    on[:, 0, :2] = pool.root[:, :2]
    on[:, 4:, 2] += 1.0
    on[~whole] = pool.goals[~whole]
    at = train.replace(pool, goals=on, walkers=whole)
    losses, _ = train.drift_losses(model, ds, at, args, torch.Generator().manual_seed(0), bounds)
    assert losses["reach"] > 0


def test_the_reach_loss_charges_walkers_near_a_goal_their_joint_misses(trained):
    from comet_train import features as F
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--w-reach", "1", *SMALL])
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0))
    pool = train.new_goals(pool, np.random.default_rng(0), 30.0, wrist_frac=1.0)
    slot = pool.goal_mask.argmax(-1)
    # A wrist goal 0.5 m above the pelvis (within 1 m horizontally): no pose of the fixture puts a wrist there.
    above = pool.pose[:, F.POSE_HEIGHT : F.POSE_HEIGHT + 1] + 0.5
    pool.goals[torch.arange(4), slot] = torch.cat([pool.root[:, :2], above], -1)
    losses, _ = train.drift_losses(model, ds, pool, args, gen(), bounds)
    assert losses["reach"] > 0 and losses["reach"].requires_grad
    # A goal 100 m away is not charged (the progress loss walks there first).
    pool.goals[torch.arange(4), slot, 0] += 100.0
    losses, _ = train.drift_losses(model, ds, pool, args, gen(), bounds)
    assert float(losses["reach"]) == 0.0
    # Goal-free rollouts are never charged.
    idle = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 0.0, np.random.default_rng(0))
    losses, _ = train.drift_losses(model, ds, idle, args, gen(), bounds)
    assert float(losses["reach"]) == 0.0
    # Nor are pelvis goals, however near: with the root held, no posture moves the pelvis over the floor.
    pelvis = train.new_goals(train.replace(pool, goal_frames_left=torch.zeros(4)), np.random.default_rng(0), 30.0)
    pelvis.goals[:, 0, :2] = pelvis.root[:, :2] + 0.5
    losses, _ = train.drift_losses(model, ds, pelvis, args, gen(), bounds)
    assert bool((pelvis.goal_mask[:, 0] == 1).all()) and float(losses["reach"]) == 0.0


def test_the_progress_loss_walks_a_walker_onto_its_goal_or_within_reach(trained):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    arrive = ["--data", str(data), "--out", "unused", "--drift-steps", "1", "--progress-mps", "100", "--progress-arrive",
              *SMALL]  # fmt: skip
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    start = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0))

    def at(wrist_frac, metres, argv=arrive):
        args = train.parse_args(argv)
        pool = train.new_goals(start, np.random.default_rng(0), 30.0, wrist_frac=wrist_frac)
        slot = pool.goal_mask.argmax(-1)
        pool.goals[torch.arange(4), slot, 0] = pool.root[:, 0] + metres
        pool.goals[torch.arange(4), slot, 1] = pool.root[:, 1]
        return float(train.drift_losses(model, ds, pool, args, gen(), bounds)[0]["progress"].detach())

    # 0.8 m away both still walk; 0.3 m away a hand is within reach, a pelvis not yet on its goal; on it, neither.
    assert at(0.0, 0.8) > 0.0 and at(1.0, 0.8) > 0.0
    assert at(1.0, 0.3) == 0.0 and at(0.0, 0.3) > 0.0
    assert at(0.0, 0.05) == 0.0
    # --reach-within-m asks a pelvis walker to come nearer than the protocols' 0.1 m.
    assert at(0.0, 0.05, [*arrive, "--reach-within-m", "0.03"]) > 0.0
    assert at(0.0, 0.02, [*arrive, "--reach-within-m", "0.03"]) == 0.0
    # --wrist-reach-m brings a wrist walker closer before the posture takes over.
    closer = [*arrive, "--wrist-reach-m", "0.3"]
    assert at(1.0, 0.4, closer) > 0.0 and at(1.0, 0.25, closer) == 0.0
    # The pace asked tapers over the last 0.3 m: less is asked 0.2 m out than 2 m out.
    assert at(0.0, 0.2) < at(0.0, 2.0)
    # Without --progress-arrive a pelvis walker is left alone within 1 m, a wrist walker is not.
    plain = [a for a in arrive if a != "--progress-arrive"]
    assert at(0.0, 0.8, plain) == 0.0 and at(1.0, 0.8, plain) > 0.0


def test_the_turn_loss_asks_a_walker_facing_away_to_turn_toward_its_goal(trained):
    from comet_train.data import Dataset

    still = torch.zeros(5)
    # Headings 0; goals ahead, 20° left, 90° left, 120° right and straight behind.
    angles = torch.tensor([0.0, 20.0, 90.0, -120.0, 180.0]) * math.pi / 180
    to_goal = torch.stack([torch.cos(angles), torch.sin(angles)], -1)
    asked = train.turn_shortfall(still, still, to_goal, 1.5)
    assert asked[:2].tolist() == [0.0, 0.0]
    assert asked[2:].tolist() == pytest.approx([2.25, 2.25, 2.25])
    # Turning left 1.5 rad/s pays nothing toward the left goals and behind, and more toward the right one.
    left = train.turn_shortfall(still, still + 0.05, to_goal, 1.5)
    assert left[2].item() == pytest.approx(0.0, abs=1e-9) and left[4].item() == pytest.approx(0.0, abs=1e-9)
    assert left[3].item() == pytest.approx(9.0)
    # Behind, either way round counts.
    assert train.turn_shortfall(still, still - 0.05, to_goal, 1.5)[4].item() == pytest.approx(0.0, abs=1e-9)
    # In the pool, a walker with its goal behind pays, one with it ahead does not, and the loss has a gradient.
    data, ckpt, _ = trained
    ds = Dataset(data)
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    bounds = {"foot": (0.0, 0.2), "pelvis": (0.5, 1.2)}
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "1", "--w-turn", "1", *SMALL])
    pool = train.new_goals(
        train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0)),
        np.random.default_rng(0),
        30.0,
    )

    def turn(heading_offset, metres=3.0):
        yaw = pool.root[:, 2] + heading_offset
        goals = pool.goals.clone()
        goals[:, 0, 0] = pool.root[:, 0] + metres * torch.cos(yaw)
        goals[:, 0, 1] = pool.root[:, 1] + metres * torch.sin(yaw)
        turned = dataclasses.replace(pool, goals=goals)
        return train.drift_losses(model, ds, turned, args, torch.Generator().manual_seed(0), bounds)[0]["turn"]

    behind = turn(math.pi)
    assert behind.requires_grad and float(behind.detach()) > 1.0
    assert float(turn(0.0).detach()) == 0.0
    # A goal behind but a step away (within --turn-from-m beyond where the pace ends) is not charged.
    assert float(turn(math.pi, 0.4).detach()) == 0.0


def test_the_walking_hands_loss_charges_far_walkers_whose_wrists_are_above_the_data_walks(trained):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    z = ds.positions[torch.from_numpy(train.walking_windows(ds, "train", (0.0, 50.0)))][:, train.WRIST_JOINTS, 2]
    assert train.walking_wrist_height(ds, (0.0, 50.0), 1.0) == pytest.approx(float(z.max()))
    with pytest.raises(ValueError, match="walking-hands"):
        train.walking_wrist_height(ds, (50.0, 60.0))
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--w-walking-hands", "1",
                             *SMALL])  # fmt: skip
    pool = train.new_goals(
        train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0)),
        np.random.default_rng(0),
        30.0,
    )

    def hands(goal_m, limit_m):
        goals = pool.goals.clone()
        goals[:, 0, :2] = pool.root[:, :2] + torch.tensor([goal_m, 0.0])
        bounds = {"foot": (-10.0, 10.0), "pelvis": (-10.0, 10.0), "walking_wrist_m": limit_m}
        p = dataclasses.replace(pool, goals=goals)
        return train.drift_losses(model, ds, p, args, torch.Generator().manual_seed(0), bounds)[0]["walking_hands"]

    # With every wrist above the limit, a walker 50 m from its goal pays, one 0.5 m from it does not; nor does one
    # whose wrists are under it.
    far = hands(50.0, -10.0)
    assert far.requires_grad and float(far.detach()) > 0.0
    assert float(hands(0.5, -10.0).detach()) == 0.0 and float(hands(50.0, 10.0).detach()) == 0.0
    with pytest.raises(ValueError, match="walking-hands"):
        train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), {"foot": (0, 1), "pelvis": (0, 1)})


def test_the_walking_loss_tells_a_step_from_a_glide_and_charges_far_walkers_only(trained, tmp_path):
    from comet_train.data import Dataset

    data, ckpt, _ = trained
    ds = Dataset(data)
    bank, threshold = train.walking_bank(ds, np.random.default_rng(0), 1_000, 0.9, (0.3, 5.0))
    assert bank.shape[1] == len(train.WALKING_JOINTS) * len(train.WALKING_LAGS) * 3 and threshold > 0.0
    rows = train.walking_windows(ds, "train", (0.3, 5.0))
    with pytest.raises(ValueError, match="no training window"):
        train.walking_bank(ds, np.random.default_rng(0), 1_000, 0.9, (50.0, 60.0))
    # A window of the data is its own nearest window.
    own = train.walking_rms(train.data_walking_features(ds, rows[:8]), train.data_walking_features(ds, rows[:8]))
    assert float(own.max()) < 1e-5
    # The current frame's posture carried over the floor at the same pace (every joint with the pelvis) is a glide:
    # in the heading frame its feet sweep backwards over the window together, and it lies far from every walk.
    r = torch.from_numpy(rows[:1])
    root = ds.roots[r]
    now = ds.positions[r]
    pace = ds.positions[r, 0, :2] - ds.positions[r - 1, 0, :2]  # metres a frame
    lifted = torch.cat([pace, torch.zeros(1, 1)], -1)[:, None]
    glide = [now - lag * lifted for lag in range(max(train.WALKING_LAGS), -1, -1)]
    walk = [ds.positions[r - lag] for lag in range(max(train.WALKING_LAGS), -1, -1)]
    assert float(train.walking_rms(train.walking_features(glide, root), bank)) > float(
        train.walking_rms(train.walking_features(walk, root), bank)
    ) + 0.02
    # In the pool only walkers far from their goals pay.
    model = _eval_model(ckpt)
    starts, _ = ds.starts("train", 4)
    pool = train.DriftPool.start(ds, torch.from_numpy(starts[:4]), 1.0, np.random.default_rng(0))
    args = train.parse_args(["--data", str(data), "--out", "unused", "--drift-steps", "2", "--drift-skip", "10",
                             "--w-walking", "1", *SMALL])  # fmt: skip
    bounds = {"foot": (-10.0, 10.0), "pelvis": (-10.0, 10.0), "walking_m": 0.0}

    def walking(goal_m):
        goals = pool.goals.clone()
        goals[:, :, :2] = pool.root[:, None, :2] + torch.tensor([goal_m, 0.0])
        p = dataclasses.replace(pool, goals=goals)
        return train.drift_losses(model, ds, p, args, torch.Generator().manual_seed(0), bounds, walking_bank=bank)[0]

    far = walking(50.0)["walking"]
    assert far.requires_grad and float(far.detach()) > 0.0
    assert float(walking(0.5)["walking"].detach()) == 0.0
    with pytest.raises(ValueError, match="walking"):
        train.drift_losses(model, ds, pool, args, torch.Generator().manual_seed(0), bounds)
    out = tmp_path / "walking"
    extra = ["--drift-pool", "4", "--drift-steps", "1", "--drift-skip", "10", "--drift-goal-frac", "1",
             "--w-walking", "1", "--nearest-bank", "500", "--walking-mps", "0.3", "5.0"]  # fmt: skip
    state = train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "1", *extra, *SMALL]))
    assert state["iter"] == 1


def test_a_resumed_run_keeps_the_standardisation_its_weights_were_trained_with(tmp_path, capsys):
    import shutil

    from comet_train import from_onnx

    data = synthetic.write_dataset(tmp_path / "data", clips=6, frames=60)
    out = tmp_path / "ckpt"
    train.train(train.parse_args(["--data", str(data), "--out", str(out), "--epochs", "50", "--max-iters", "1", *SMALL]))
    own = json.loads((data / "stats.json").read_text())
    # The same clips with a different stats.json, as a folder prepared with more clips has.
    other = tmp_path / "other"
    shutil.copytree(data, other)
    changed = {**own, "pose_std": [2.0 * s for s in own["pose_std"]]}
    (other / "stats.json").write_text(json.dumps(changed))
    train.train(train.parse_args(["--data", str(other), "--out", str(out), "--epochs", "50", "--max-iters", "2", "--resume", *SMALL]))
    assert "standardising with the checkpoint's stats" in capsys.readouterr().out
    ck = torch.load(out / "last.pt", weights_only=False)
    assert ck["stats"]["pose_std"] == pytest.approx(own["pose_std"])
    # The model file says the same, whichever folder it is exported against.
    (tmp_path / "m").mkdir()
    export.main(["--checkpoint", str(out / "last.pt"), "--data", str(other), "--out", str(tmp_path / "m" / "comet.onnx")])
    meta = json.loads((tmp_path / "m" / "comet.json").read_text())
    assert meta["stats"]["pose_std"] == pytest.approx(own["pose_std"], rel=1e-6)
    # And a run rebuilt from the model file carries them on.
    rebuilt = from_onnx.checkpoint(tmp_path / "m" / "comet.onnx", meta)
    assert rebuilt["stats"]["pose_std"] == pytest.approx(own["pose_std"], rel=1e-6)


def test_score_rates_every_snapshot_of_a_run_on_one_protocol(trained, tmp_path, capsys):
    from comet_train import score

    data, _, _ = trained
    out = tmp_path / "run"
    train.train(train.parse_args(["--data", str(data), "--out", str(out), "--max-iters", "2", "--epochs", "50",
                                  "--keep-snapshots", *SMALL]))  # fmt: skip
    snaps = sorted((out / "snapshots").glob("*.pt"))
    assert len(snaps) >= 2
    capsys.readouterr()
    score.main(["--data", str(data), "--steps", "3", "--val-samples", "16", str(out), str(out / "last.pt")])
    lines = [json.loads(l) for l in capsys.readouterr().out.splitlines()]
    assert [Path(r["path"]) for r in lines] == [*snaps, out / "last.pt"]
    assert all(math.isfinite(r["val_rec"]) and "val_kl" not in r for r in lines)
    # The same weights score the same; the posterior protocol reports its KL.
    assert lines[-1]["val_rec"] == pytest.approx(lines[-2]["val_rec"])
    score.main(["--data", str(data), "--steps", "3", "--val-samples", "16", "--prior-z-frac", "0", str(out / "last.pt")])
    assert "val_kl" in json.loads(capsys.readouterr().out)
    with pytest.raises(SystemExit):
        score.main(["--data", str(data), str(tmp_path / "missing")])


def test_equal_loss_interpolates_the_minutes_each_run_took_to_reach_the_others_final_loss():
    from comet_train.score import equal_loss

    fast = [{"minutes": 0.0, "val_rec": 1.0}, {"minutes": 4.0, "val_rec": 0.5}, {"minutes": 8.0, "val_rec": 0.3}]
    slow = [{"minutes": 0.0, "val_rec": 1.0}, {"minutes": 8.0, "val_rec": 0.6}]
    lines, result = equal_loss({"fast": fast, "slow": slow})
    assert result["minutes_fast_to_slow_final"] == pytest.approx(3.2)
    assert result["minutes_slow_to_fast_final"] is None
    assert "2.50x" in lines[0] and "did not reach" in lines[1]


def test_the_goal_probe_places_goals_around_each_start_and_scores_them(trained, capsys):
    from comet_train import probe
    from comet_train.data import Dataset
    from comet_train.export import load_model

    data, ckpt, _ = trained
    ds = Dataset(data)
    model, _ = load_model(ckpt / "last.pt")
    rows = probe.clip_starts(ds, "test", "walk", 4)
    with pytest.raises(ValueError, match="category"):
        probe.clip_starts(ds, "test", "swim", 4)
    result = probe.probe(model, ds, rows, distances_m=(0.0, 30.0), directions_deg=(0, 90), wrist_ahead_m=(30.0,), frames=3)
    assert result["starts"] == len(rows) == 1
    cells = {(r["distance_m"], r["direction_deg"]): r for r in result["pelvis"]}
    # A goal on the pelvis is reached at once; one 30 m away cannot be in 3 frames, and lies about 30 m off.
    assert cells[(0.0, 0)]["reached"] == 1.0 and cells[(0.0, 0)]["closest_m"] < 1e-4
    assert cells[(30.0, 90)]["reached"] == 0.0 and 29.0 < cells[(30.0, 90)]["closest_m"] < 31.0
    assert result["right_wrist"][0]["reached"] == 0.0
    # Directions are from the heading, left positive: the goal 30 m at 90 degrees lies to the start's left.
    pose, root, goals, _ = probe._goal_rows(ds, rows, [(0.0, 30.0, None)], probe.PELVIS_SLOT)
    heading_left = torch.stack([-torch.sin(root[:, 2]), torch.cos(root[:, 2])], -1)
    assert float(((goals[:, 0, :2] - root[:, :2]) * heading_left).sum(-1)) == pytest.approx(30.0, abs=1e-3)
    assert "pelvis goal reached" in probe.table(result)
    probe.main(["--data", str(data), "--category", "walk", "--frames", "2", "--json", str(ckpt / "last.pt")])
    out = capsys.readouterr().out.splitlines()
    assert "1 starts of 'walk'" in out[0] and json.loads(out[-1])["frames"] == 2
