"""The torch features against the Rust contract (wasm/src/skeleton.rs, wasm/src/features.rs, FORMAT.md)."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from comet_train import features as F
from comet_train import synthetic as S

REPO = Path(__file__).resolve().parents[2]


def rust_skeleton():
    text = (REPO / "wasm/src/skeleton.rs").read_text()
    block = text[text.index("pub const PARENTS") :]
    block = block[: block.index("];")]
    parents = [-1 if m.group(1) is None else int(m.group(1)) for m in re.finditer(r"(?:None|Some\((\d+)\))", block)]
    body = text[text.index("pub fn rest_offsets_m()") :]
    body = body[: body.index("\n}\n")]
    num = r"(-?\d+(?:\.\d+)?)"
    vec = re.compile(rf"Vec3::new\({num},\s*{num},\s*{num}\)")
    named = {m.group(1): tuple(float(x) for x in m.groups()[1:]) for m in re.finditer(rf"let (\w+) = Vec3::new\({num},\s*{num},\s*{num}\)", body)}
    array = body[body.index("\n    [\n") : body.rindex("]")]
    offsets = []
    for line in array.splitlines():
        line = line.split("//")[0].strip().rstrip(",")
        if not line or line == "[":
            continue
        line = line.lstrip("[").strip()
        if line == "Vec3::ZERO":
            offsets.append((0.0, 0.0, 0.0))
        elif m := vec.fullmatch(line):
            offsets.append(tuple(float(x) for x in m.groups()))
        elif line in named:
            offsets.append(named[line])
        else:
            raise AssertionError(f"unparsed offset line {line!r}")
    return parents, offsets


def test_rig_equals_the_rust_rig():
    parents, offsets = rust_skeleton()
    assert parents == F.PARENTS
    assert len(offsets) == F.JOINT_COUNT
    assert np.allclose(np.array(offsets), np.array(F.REST_OFFSETS_M), atol=0)


def random_states(frames=6, seed=3):
    local, pelvis = S.smooth_clip(frames, np.random.default_rng(seed))
    return F.states_from_rotations(local, pelvis)


def test_delta_then_update_reproduces_the_next_frame():
    p, r, x = random_states(8)
    d = F.delta_between(p[1:-1], r[1:-1], p[2:], r[2:])
    p2, r2, x2 = F.apply_delta(p[1:-1], r[1:-1], d)
    assert (p2 - p[2:]).abs().max() < 1e-4
    assert (r2 - r[2:]).abs().max() < 1e-5
    assert (x2 - x[2:]).abs().max() < 1e-5


def test_positions_are_in_the_heading_frame():
    p, r, _ = random_states(4)
    pelvis = p[:, F.POSE_POSITIONS : F.POSE_POSITIONS + 3]
    assert pelvis[:, :2].abs().max() < 1e-6
    assert torch.allclose(pelvis[:, 2], p[:, F.POSE_HEIGHT])


def test_update_survives_garbage_deltas():
    p, r, _ = random_states(3)
    d = torch.zeros(1, F.DELTA_DIM)
    d[0, F.DELTA_ROT6D : F.DELTA_ROT6D + 6] = -p[1, F.POSE_ROT6D : F.POSE_ROT6D + 6]  # a zero pelvis 6D
    d[0, F.DELTA_YAW] = float("nan")
    p2, r2, x2 = F.apply_delta(p[1:2], r[1:2], d)
    assert torch.isfinite(p2).all() and torch.isfinite(r2).all()
    # The degenerate pelvis became the identity tilt.
    assert torch.allclose(p2[0, F.POSE_ROT6D : F.POSE_ROT6D + 6], torch.tensor([1.0, 0, 0, 0, 1, 0]))


def test_yaw_fallback_uses_the_up_axis():
    # Forward axis straight up (pitched back 90°), up axis pointing along -X in the world: yaw = atan2(0, 1)·...
    pitch_back = torch.tensor([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])  # columns: forward=+Z, y, up=-X
    assert abs(float(F.heading_yaw(pitch_back)) - 0.0) < 1e-6  # sign flips -X to +X
    down = torch.tensor([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # forward=-Z, up=+X
    assert abs(float(F.heading_yaw(down))) < 1e-6
    yaw = torch.tensor(2.5)
    assert abs(float(F.heading_yaw(F.rz(yaw))) - 2.5) < 1e-6


def test_wrap_angle():
    a = torch.tensor([math.pi, -math.pi, 3 * math.pi + 0.5, -0.25])
    w = F.wrap_angle(a)
    assert torch.allclose(w, torch.tensor([-math.pi, -math.pi, -math.pi + 0.5, -0.25]), atol=1e-5)


def test_intention_features():
    positions = torch.zeros(1, 22, 3)
    root = torch.tensor([[0.0, 0.0, math.pi / 2]])  # facing +Y
    goals = torch.zeros(1, 6, 3)
    goals[0, 0] = torch.tensor([0.0, 2.0, 0.0])  # 2 m straight ahead
    mask = torch.tensor([[1.0, 0, 0, 0, 0, 0]])
    tok, m = F.intention(positions, root, goals, mask)
    assert torch.allclose(tok[0, 0], torch.tensor([1 - math.exp(-2.0), 0, 0]), atol=1e-6)
    assert tok[0, 1:6].abs().max() == 0
    assert torch.allclose(tok[0, 6], torch.zeros(3), atol=1e-6)  # already facing the goal: (1 - 1, 0, 0)
    assert m.tolist() == [[1, 0, 0, 0, 0, 0, 1]]
    # No goal: everything inactive.
    tok, m = F.intention(positions, root, goals, torch.zeros(1, 6))
    assert m.sum() == 0 and tok.abs().max() == 0
    # An explicit heading behind the character.
    tok, m = F.intention(positions, root, goals, torch.zeros(1, 6), torch.tensor([-math.pi / 2]), torch.ones(1))
    assert torch.allclose(tok[0, 6], torch.tensor([-2.0, 0, 0]), atol=1e-6) and m[0, 6] == 1


GOLDEN = REPO / "models/goldens/update.json"


def test_update_matches_the_rust_golden():
    if not GOLDEN.exists():
        pytest.skip("skipping: models/goldens/update.json not written yet (the Rust side writes it)")
    g = json.loads(GOLDEN.read_text())
    fps = float(g.get("fps", 30))
    cases = g["cases"]
    assert cases, "golden has no cases"
    t = lambda k: torch.tensor([c[k] for c in cases], dtype=torch.float32)  # noqa: E731
    p1, r1, _ = F.apply_delta(t("pose"), t("root"), t("delta"), fps)
    assert (p1 - t("pose_next")).abs().max() < 1e-4
    dr = r1 - t("root_next")
    dr[:, 2] = F.wrap_angle(dr[:, 2])
    assert dr.abs().max() < 1e-4
