"""The layout networks: a small U-Net, the two-stage layout net and the single-U-Net ablation.

Both take the network input made by `stages.layout.features.depth_features` at the working
resolution (a quarter of the depth image's in each axis) and give logits at that resolution:

- `TwoStageLayoutNet`: stage one, U-Net(features) -> floor, ceiling; stage two,
  U-Net(features + sigmoid(floor, ceiling)) -> wall. Walls are judged in the context of floor and
  ceiling, which is what lets the net call a bookshelf front or a door "not wall".
- `SingleLayoutNet`: one U-Net(features) -> wall, floor, ceiling (the ablation baseline).

Logits come out in LAYOUT_CLASSES order (wall, floor, ceiling) for both.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from stages.layout.features import feature_channels

Architecture = Literal["two_stage", "single"]


@dataclass(frozen=True, slots=True)
class NetConfig:
    """What builds a layout net; stored as plain values beside the weights."""

    architecture: Architecture = "two_stage"
    """two_stage (floor+ceiling, then wall) or single (one U-Net, three maps)."""
    in_channels: int = 6
    """Channels of the depth features (see features.FEATURE_CHANNELS)."""
    widths: tuple[int, ...] = (8, 16, 32, 48, 64)
    """Channels per U-Net level, finest first; each level after the first halves the size."""
    downsample: int = 4
    """Working resolution = depth resolution / downsample (area pooling of valid depth)."""
    features: str = "v1"
    """The feature set (features.FEATURE_SETS): v1, the 6 scale-free channels; v2, those plus the
    metric plane offset. Weights files written before this field existed are v1."""

    def __post_init__(self) -> None:
        expected = len(feature_channels(self.features))
        if self.in_channels != expected:
            raise ValueError(
                f"feature set {self.features!r} has {expected} channels, the net config says {self.in_channels}"
            )

    @staticmethod
    def for_features(features: str = "v1", **values: object) -> NetConfig:
        """A config whose in_channels match the feature set."""
        return NetConfig(in_channels=len(feature_channels(features)), features=features, **values)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        values = asdict(self)
        values["widths"] = list(self.widths)
        return values

    @staticmethod
    def from_dict(values: dict[str, object]) -> NetConfig:
        return NetConfig(
            architecture=str(values["architecture"]),  # type: ignore[arg-type]
            in_channels=int(values["in_channels"]),  # type: ignore[arg-type]
            widths=tuple(int(w) for w in values["widths"]),  # type: ignore[union-attr]
            downsample=int(values["downsample"]),  # type: ignore[arg-type]
            features=str(values.get("features", "v1")),
        )


def _conv_bn_relu(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """A small U-Net shaped for one CPU core.

    Encoder: level 0 is one 3x3 conv at the working resolution; each coarser level halves the size
    with a stride-2 3x3 conv (cheaper than conv + max-pool), plus a second 3x3 conv from level 2 on.
    Decoder (levels >= 1): the coarser map, projected by a 1x1 conv to this level's width, upsampled
    (nearest) and *added* to the skip, then a 3x3 conv. At level 0, where most pixels are, only
    1x1 heads: logits = up(head(level-1 map)) + head(level-0 skip), which equals a 1x1 head on the
    sum, but upsamples c_out channels instead of w0.

    (B, c_in, H, W) -> (B, c_out, H, W) logits; H and W are padded inside to a multiple of
    2**(levels-1) (pass padded input to skip that) and cropped back.
    """

    def __init__(self, c_in: int, c_out: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        if len(widths) < 2:
            raise ValueError(f"a U-Net needs at least two levels, got widths {widths}")
        self.widths = widths
        self.encoders = nn.ModuleList()
        previous = c_in
        for level, width in enumerate(widths):
            layers = [_conv_bn_relu(previous, width, stride=1 if level == 0 else 2)]
            if level >= 2:
                layers.append(_conv_bn_relu(width, width))
            self.encoders.append(nn.Sequential(*layers))
            previous = width
        self.laterals = nn.ModuleList()
        self.decoders = nn.ModuleList()
        for level in range(len(widths) - 2, 0, -1):
            self.laterals.append(nn.Conv2d(widths[level + 1], widths[level], 1))
            self.decoders.append(_conv_bn_relu(widths[level], widths[level]))
        self.head_coarse = nn.Conv2d(widths[1], c_out, 1)
        self.head_fine = nn.Conv2d(widths[0], c_out, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        height, width = x.shape[-2:]
        multiple = 2 ** (len(self.widths) - 1)
        pad_h, pad_w = (-height) % multiple, (-width) % multiple
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
        skips = []
        for encoder in self.encoders:
            x = encoder(x)
            skips.append(x)
        skips.pop()  # the bottleneck is x itself
        for lateral, decoder in zip(self.laterals, self.decoders):
            skip = skips.pop()
            x = F.interpolate(lateral(x), size=skip.shape[-2:], mode="nearest") + skip
            x = decoder(x)
        fine = skips.pop()  # level 0
        logits = F.interpolate(self.head_coarse(x), size=fine.shape[-2:], mode="nearest")
        logits = logits + self.head_fine(fine)
        if pad_h or pad_w:
            logits = logits[..., :height, :width]
        return logits


class TwoStageLayoutNet(nn.Module):
    """Stage one: features -> floor, ceiling; stage two: features + those maps -> wall."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.floor_ceiling = UNet(cfg.in_channels, 2, cfg.widths)
        self.wall = UNet(cfg.in_channels + 2, 1, cfg.widths)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, C, h, w) -> (B, 3, h, w) logits, wall, floor, ceiling."""
        floor_ceiling = self.floor_ceiling(features)  # Bx2xhxw
        # Stage two sees stage one's maps as probabilities, without training stage one through it.
        context = torch.sigmoid(floor_ceiling).detach()
        stage_two_input = torch.cat([features, context], dim=1)  # Bx(C+2)xhxw
        if features.is_contiguous(memory_format=torch.channels_last):
            # The crop in UNet.forward loses the layout; keep stage two on the fast path.
            stage_two_input = stage_two_input.contiguous(memory_format=torch.channels_last)
        wall = self.wall(stage_two_input)  # Bx1xhxw
        return torch.cat([wall, floor_ceiling], dim=1)


class SingleLayoutNet(nn.Module):
    """The ablation: one U-Net, features -> wall, floor, ceiling."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.net = UNet(cfg.in_channels, 3, cfg.widths)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features)


def build_net(cfg: NetConfig) -> nn.Module:
    if cfg.architecture == "two_stage":
        return TwoStageLayoutNet(cfg)
    if cfg.architecture == "single":
        return SingleLayoutNet(cfg)
    raise ValueError(f"unknown layout architecture {cfg.architecture!r} (two_stage or single)")


def fuse_for_inference(net: nn.Module) -> nn.Module:
    """Fold every BatchNorm into the conv before it (eval mode only): same outputs, fewer ops."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    net.eval()
    for module in net.modules():
        if isinstance(module, nn.Sequential) and len(module) == 3:
            conv, bn, relu = module
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                module[0] = fuse_conv_bn_eval(conv, bn)
                module[1] = nn.Identity()
    return net


def parameter_count(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())
