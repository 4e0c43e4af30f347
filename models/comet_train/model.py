"""The COMET conditional VAE (supplementary B.1, Table 1): encoder q(z | p, δ, I), decoder p(δ | p, I, z).

Both are pre-norm Transformer encoders over token slots with a sinusoidal slot encoding. Decoder tokens:
[z, pose embedding, 6 joint intention tokens, orientation token]; encoder tokens: [query, pose+delta
embedding, the same 7 intention tokens]. Inactive intention tokens are masked out as attention keys. The
output is read from row 0; the last layer computes only that row (exact, and cheaper).
"""

import math

import torch
from torch import nn

from . import features as F

INTENTION_DIM = 3


class ResidualMLP(nn.Module):
    """`layers` linear layers: input projection, (layers − 2) / 2 residual pairs
    (LayerNorm → Linear → GELU → Dropout → Linear, added back), a final LayerNorm and output projection."""

    def __init__(self, in_dim: int, width: int, out_dim: int, layers: int, dropout: float):
        super().__init__()
        assert layers >= 2 and layers % 2 == 0
        self.input = nn.Linear(in_dim, width)
        self.blocks = nn.ModuleList([ResidualPair(width, dropout) for _ in range((layers - 2) // 2)])
        self.norm = nn.LayerNorm(width)
        self.output = nn.Linear(width, out_dim)

    def forward(self, x):
        h = self.input(x)
        for b in self.blocks:
            h = b(h)
        return self.output(self.norm(h))


class ResidualPair(nn.Module):
    def __init__(self, width: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.fc1 = nn.Linear(width, width)
        self.fc2 = nn.Linear(width, width)
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()

    def forward(self, x):
        return x + self.fc2(self.dropout(nn.functional.gelu(self.fc1(self.norm(x)))))


class Attention(nn.Module):
    """Multi-head self-attention with separate q/k/v/out projections (plain MatMuls for the runtime)."""

    def __init__(self, d: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(d, d)
        self.k = nn.Linear(d, d)
        self.v = nn.Linear(d, d)
        self.out = nn.Linear(d, d)

    def forward(self, x_q, x_kv, key_bias):
        b, nq, d = x_q.shape
        nk = x_kv.shape[1]
        h, hd = self.heads, d // self.heads
        q = self.q(x_q).reshape(b, nq, h, hd).transpose(1, 2)
        k = self.k(x_kv).reshape(b, nk, h, hd).transpose(1, 2)
        v = self.v(x_kv).reshape(b, nk, h, hd).transpose(1, 2)
        # The softmax in float32 also under bf16 autocast: on the CPU its element-wise steps run several times
        # slower in bf16 (the division 3.5x), and the products around it keep their bf16.
        scores = (q @ k.transpose(-1, -2)).float() * (1.0 / math.sqrt(hd)) + key_bias[:, None, None, :]
        if torch.onnx.is_in_onnx_export():
            a = torch.softmax(scores, dim=-1)
        else:
            # Same softmax, written out: torch's kernel is ~10x slower on CPU for rows of 9. The clamp keeps the
            # masked keys' −1e9 off exp's slow path (7x slower there); e^−80 is zero beside the row's e^0.
            e = torch.exp((scores - scores.amax(-1, keepdim=True).detach()).clamp_min(-80.0))
            a = e / e.sum(-1, keepdim=True)
        return self.out((a.to(v.dtype) @ v).transpose(1, 2).reshape(b, nq, d))


class Layer(nn.Module):
    """Pre-norm Transformer encoder layer: x += Attn(LN(x)); x += FFN(LN(x)) with a GELU FFN."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(d)
        self.attn = Attention(d, heads)
        self.norm2 = nn.LayerNorm(d)
        self.ffn1 = nn.Linear(d, ffn)
        self.ffn2 = nn.Linear(ffn, d)
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()

    def forward(self, x, key_bias, first_row_only: bool = False):
        n = self.norm1(x)
        q_in = n[:, :1] if first_row_only else n
        res = x[:, :1] if first_row_only else x
        h = res + self.dropout(self.attn(q_in, n, key_bias))
        return h + self.dropout(self.ffn2(nn.functional.gelu(self.ffn1(self.norm2(h)))))


def sinusoidal(slots: int, d: int) -> torch.Tensor:
    """Standard sinusoidal encoding: pe[s, 2i] = sin(s / 10000^(2i/d)), pe[s, 2i+1] = cos(...)."""
    pos = torch.arange(slots, dtype=torch.float64).unsqueeze(1)
    div = torch.exp(torch.arange(0, d, 2, dtype=torch.float64) * (-math.log(10000.0) / d))
    pe = torch.zeros(slots, d, dtype=torch.float64)
    pe[:, 0::2] = torch.sin(pos * div)
    pe[:, 1::2] = torch.cos(pos * div)
    return pe.float()


class TokenTransformer(nn.Module):
    """Embeds [row-0 token, feature embedding, 7 intention tokens], adds the slot encoding, runs the layers and
    returns the final-normed row 0."""

    def __init__(self, cfg: dict):
        super().__init__()
        d = cfg["d_model"]
        self.intention = nn.Linear(INTENTION_DIM, d)
        self.layers = nn.ModuleList(
            [Layer(d, cfg["heads"], cfg["ffn"], cfg["transformer_dropout"]) for _ in range(cfg["transformer_layers"])]
        )
        self.norm = nn.LayerNorm(d)
        self.register_buffer("slot_encoding", sinusoidal(2 + F.INTENTION_TOKENS, d), persistent=False)

    def forward(self, first, embedding, intention, mask):
        tokens = torch.cat([first.unsqueeze(1), embedding.unsqueeze(1), self.intention(intention)], dim=1)
        x = tokens + self.slot_encoding
        ones = torch.ones_like(mask[:, :2])
        # Inactive intention tokens are hidden as keys by a large negative bias (exact zero after softmax).
        key_bias = (torch.cat([ones, mask], dim=1) - 1.0) * 1e9
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = layer(x, key_bias, first_row_only=(i == last))
        return self.norm(x[:, 0])


DEFAULT_CONFIG = {
    "pose_dim": F.POSE_DIM,
    "delta_dim": F.DELTA_DIM,
    "latent_dim": 64,
    "d_model": 64,
    "heads": 8,
    "ffn": 64,
    "transformer_layers": 4,
    "mlp_layers": 16,
    "mlp_width": 256,
    "dropout": 0.1,
    "transformer_dropout": 0.0,
}


class Decoder(nn.Module):
    """p(δ | p, I, z): standardised pose [B,265], intention [B,7,3], mask [B,7], z [B,64] -> standardised δ."""

    def __init__(self, cfg: dict):
        super().__init__()
        d = cfg["d_model"]
        self.z_embed = nn.Linear(cfg["latent_dim"], d)
        self.pose_mlp = ResidualMLP(cfg["pose_dim"], cfg["mlp_width"], d, cfg["mlp_layers"], cfg["dropout"])
        self.transformer = TokenTransformer(cfg)
        self.head = nn.Linear(d, cfg["delta_dim"])

    def forward(self, pose, intention, mask, z):
        return self.from_embedding(self.pose_mlp(pose), intention, mask, z)

    def from_embedding(self, embedding, intention, mask, z):
        """The step after the pose MLP: intention guidance's second pass reuses the first's `pose_mlp(pose)`."""
        return self.head(self.transformer(self.z_embed(z), embedding, intention, mask))


class Encoder(nn.Module):
    """q(z | p, δ, I): a learned query token, the MLP embedding of [p, δ], the intention tokens -> (mu, logvar)."""

    def __init__(self, cfg: dict):
        super().__init__()
        d = cfg["d_model"]
        self.query = nn.Parameter(torch.zeros(d))
        self.mlp = ResidualMLP(
            cfg["pose_dim"] + cfg["delta_dim"], cfg["mlp_width"], d, cfg["mlp_layers"], cfg["dropout"]
        )
        self.transformer = TokenTransformer(cfg)
        self.head = nn.Linear(d, 2 * cfg["latent_dim"])

    def forward(self, pose, delta, intention, mask):
        first = self.query.expand(pose.shape[0], -1)
        h = self.transformer(first, self.mlp(torch.cat([pose, delta], dim=-1)), intention, mask)
        mu, logvar = self.head(h).chunk(2, dim=-1)
        return mu, logvar.clamp(-10.0, 10.0)


class Comet(nn.Module):
    def __init__(self, cfg: dict | None = None):
        super().__init__()
        self.cfg = dict(DEFAULT_CONFIG, **(cfg or {}))
        self.encoder = Encoder(self.cfg)
        self.decoder = Decoder(self.cfg)

    def forward(self, pose, delta, intention, mask):
        mu, logvar = self.encoder(pose, delta, intention, mask)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        return self.decoder(pose, intention, mask, z), mu, logvar


def parameter_count(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def decoder_flops_per_frame(cfg: dict) -> int:
    """Multiply-adds × 2 of one decoder step (matrix products only; the last layer computes one row)."""
    d, w, tokens = cfg["d_model"], cfg["mlp_width"], 2 + F.INTENTION_TOKENS
    mlp = cfg["pose_dim"] * w + (cfg["mlp_layers"] - 2) * w * w + w * d
    embed = cfg["latent_dim"] * d + F.INTENTION_TOKENS * INTENTION_DIM * d
    per_token_layer = 4 * d * d + 2 * d * cfg["ffn"]
    attn = 2 * tokens * tokens * d
    layers = cfg["transformer_layers"]
    full = (layers - 1) * (tokens * per_token_layer + attn)
    last = 2 * tokens * d * d + 2 * d * d + 2 * d * cfg["ffn"] + 2 * tokens * d
    return 2 * (mlp + embed + full + last + d * cfg["delta_dim"])
