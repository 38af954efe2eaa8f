"""Block detector: the table-camera image -> the cuboids' top-face centres and orientations.

Why: the object-pose policies (``upp.models.object_encoder``) learn fast on CPU because they read
where the blocks are. A camera-only policy can keep that speed by *learning to see where the blocks
are* from the simulator's privileged poses, then reading only images at run time. A global
regression from the image to poses misses by ~3 cm (``docs/results.md``, camera-only); predicting
in image space and back-projecting through the known table-camera calibration does not have to
learn the camera, which is the CenterNet recipe (Zhou et al., 2019, "Objects as Points"):

- a small fully-convolutional net predicts, on a grid at 1/``stride`` of the image, a centre
  heatmap (one logit per cell), the sub-cell offset of a centre (2) and the block's orientation as
  (cos 2 theta, sin 2 theta) (2; a cuboid is symmetric modulo pi);
- :meth:`BlockDetector.decode` keeps the local maxima of the heatmap (3x3 max-pool), the
  ``MAX_OBJECTS`` best of them, and turns each into normalized image coordinates (the goal
  vector's frame), an angle and a score. Everything is fixed-shape tensor arithmetic (no boolean
  indexing), so the module traces for TorchScript export.

Centres and angles are in normalized image coordinates (u / W, v / H), so one detector serves any
image size its grid divides; back-projection onto the table is the caller's (the encoder owns the
calibration, :class:`upp.models.detected_encoder.DetectedObjectEncoder`).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from upp import keys

HEAD_CHANNELS = 5  # heat logit, offset (2), cos 2 theta, sin 2 theta


def _block(c_in: int, c_out: int, stride: int = 1, dilation: int = 1, groups: int = 8) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
        nn.GroupNorm(groups if c_out % groups == 0 else 1, c_out),
        nn.GELU(),
    )


class BlockDetector(nn.Module):
    """``(B, 3, H, W)`` uint8 (or float in [0, 1]) table images -> ``(B, 5, H / stride, W / stride)``
    head maps; :meth:`decode` -> detections.

    A two-scale encoder-decoder: stride-2 convolutions down to 1/8 (a dilated conv there for
    context: a block is ~8 cells long at 1/4 of 128 x 96), upsampled to 1/4 and fused with the 1/4
    features and two coordinate channels (the orientation of a block seen in perspective depends
    on where it is), then 1x1 heads.

    Args:
        channels: widths at 1/2, 1/4 and 1/8 of the image.
        decoder_channels: width of the 1/4 decoder.
        max_objects: detections kept per image (``keys.MAX_OBJECTS`` by default).
        score_threshold: a detection with a lower heat score is reported absent.
    """

    stride = 4

    def __init__(
        self,
        channels: Sequence[int] = (16, 32, 64),
        decoder_channels: int = 32,
        max_objects: int = keys.MAX_OBJECTS,
        score_threshold: float = 0.3,
    ) -> None:
        super().__init__()
        c = [int(x) for x in channels]
        if len(c) != 3 or min(c) <= 0 or decoder_channels <= 0:
            raise ValueError(
                f"channels must be 3 positive widths and decoder_channels positive, got {channels}, "
                f"{decoder_channels}"
            )
        if not 0.0 < score_threshold < 1.0:
            raise ValueError(f"score_threshold must be in (0, 1), got {score_threshold!r}")
        if max_objects < 1:
            raise ValueError(f"max_objects must be >= 1, got {max_objects!r}")
        self.channels, self.decoder_channels = tuple(c), int(decoder_channels)
        self.max_objects, self.score_threshold = int(max_objects), float(score_threshold)
        self.down2 = _block(3, c[0], stride=2)
        self.down4 = _block(c[0], c[1], stride=2)
        self.down8 = nn.Sequential(_block(c[1], c[2], stride=2), _block(c[2], c[2], dilation=2))
        self.fuse = nn.Sequential(
            nn.Conv2d(c[2] + c[1] + 2, decoder_channels, 1, bias=False),
            nn.GroupNorm(8 if decoder_channels % 8 == 0 else 1, decoder_channels),
            nn.GELU(),
            _block(decoder_channels, decoder_channels),
        )
        self.head = nn.Conv2d(decoder_channels, HEAD_CHANNELS, 1)
        nn.init.constant_(self.head.bias[:1], -2.19)  # CenterNet's prior: sigmoid(-2.19) = 0.1

    def forward(self, images: Tensor) -> Tensor:
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be (B, 3, H, W), got {tuple(images.shape)}")
        h, w = images.shape[-2:]
        if h % 8 or w % 8:
            raise ValueError(f"image size must be divisible by 8, got {h} x {w}")
        x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
        f4 = self.down4(self.down2(x))
        f8 = self.down8(f4)
        up = F.interpolate(f8, size=f4.shape[-2:], mode="bilinear", align_corners=False)
        gh, gw = f4.shape[-2:]
        ys = (torch.arange(gh, device=x.device, dtype=x.dtype) + 0.5) / gh
        xs = (torch.arange(gw, device=x.device, dtype=x.dtype) + 0.5) / gw
        coords = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), 0).expand(x.shape[0], 2, gh, gw)
        return self.head(self.fuse(torch.cat([up, f4, coords], dim=1)))

    def decode(self, maps: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Head maps ``(B, 5, h, w)`` -> ``uv`` (B, K, 2) normalized image coordinates of the block
        centres, ``theta`` (B, K) in (-pi/2, pi/2], ``score`` (B, K) in [0, 1] (sorted, highest
        first; K = ``max_objects``). Absent detections are those under ``score_threshold``."""
        b, _, h, w = maps.shape
        heat = torch.sigmoid(maps[:, 0])
        peaks = heat * (F.max_pool2d(heat[:, None], 3, stride=1, padding=1)[:, 0] == heat).to(heat.dtype)
        k = min(self.max_objects, h * w)
        score, index = peaks.flatten(1).topk(k, dim=1)  # (B, K)
        row = torch.div(index, w, rounding_mode="floor")
        col = index - row * w
        rest = maps[:, 1:].flatten(2)  # (B, 4, h * w)
        picked = rest.gather(2, index[:, None, :].expand(b, 4, k))  # (B, 4, K)
        off = picked[:, :2].clamp(0.0, 1.0)
        uv = torch.stack([(col.to(maps.dtype) + off[:, 0]) / w, (row.to(maps.dtype) + off[:, 1]) / h], dim=-1)
        theta = 0.5 * torch.atan2(picked[:, 3], picked[:, 2])
        return uv, theta, score

    def config(self) -> dict[str, object]:
        """The constructor arguments (stored with the weights)."""
        return {
            "channels": list(self.channels),
            "decoder_channels": self.decoder_channels,
            "max_objects": self.max_objects,
            "score_threshold": self.score_threshold,
        }


def detector_targets(
    uv: Tensor, theta: Tensor, present: Tensor, grid_hw: tuple[int, int], sigma_cells: float = 1.0
) -> dict[str, Tensor]:
    """Training targets on a ``grid_hw`` grid from ground-truth centres.

    Args:
        uv: (B, N, 2) normalized image coordinates of the N object slots' centres.
        theta: (B, N) orientations (rad).
        present: (B, N) 1 for a real object, 0 for an empty slot (or one outside the image).
    Returns:
        ``heat`` (B, h, w) Gaussian peaks (max over objects, exactly 1 at each centre's cell),
        ``cell`` (B, N) flat cell index of each centre, ``offset`` (B, N, 2) sub-cell position in
        [0, 1), ``angle`` (B, N, 2) (cos 2 theta, sin 2 theta), ``mask`` (B, N) the slots that count.
    """
    h, w = grid_hw
    grid = uv * torch.tensor([w, h], dtype=uv.dtype, device=uv.device)  # (B, N, 2) in cells
    cell_xy = grid.floor()
    inside = (cell_xy[..., 0] >= 0) & (cell_xy[..., 0] < w) & (cell_xy[..., 1] >= 0) & (cell_xy[..., 1] < h)
    mask = (present > 0.5) & inside
    cx = cell_xy[..., 0].clamp(0, w - 1)
    cy = cell_xy[..., 1].clamp(0, h - 1)
    xs = torch.arange(w, dtype=uv.dtype, device=uv.device)
    ys = torch.arange(h, dtype=uv.dtype, device=uv.device)
    # Gaussian around each centre's cell (CenterNet: the peak cell is exactly 1).
    d2 = (xs[None, None, None, :] - cx[..., None, None]) ** 2 + (
        ys[None, None, :, None] - cy[..., None, None]
    ) ** 2
    heat = torch.exp(-d2 / (2 * sigma_cells**2)) * mask[..., None, None].to(uv.dtype)  # (B, N, h, w)
    return {
        "heat": heat.amax(dim=1) if heat.shape[1] else torch.zeros(uv.shape[0], h, w),
        "cell": (cy * w + cx).long(),
        "offset": grid - cell_xy,
        "angle": torch.stack([torch.cos(2 * theta), torch.sin(2 * theta)], dim=-1),
        "mask": mask,
    }


def detector_loss(maps: Tensor, targets: dict[str, Tensor]) -> dict[str, Tensor]:
    """CenterNet's penalty-reduced focal loss on the heatmap (alpha 2, beta 4, normalized by the
    number of objects) + L1 on offsets and orientation at the objects' cells."""
    heat_logit = maps[:, 0]
    gt = targets["heat"]
    p = torch.sigmoid(heat_logit).clamp(1e-4, 1 - 1e-4)
    pos = (gt >= 1.0 - 1e-6).to(p.dtype)
    n = targets["mask"].sum().clamp_min(1).to(p.dtype)
    focal = (
        -(pos * (1 - p) ** 2 * torch.log(p) + (1 - pos) * (1 - gt) ** 4 * p**2 * torch.log(1 - p)).sum() / n
    )
    b, n_slots = targets["cell"].shape
    rest = maps[:, 1:].flatten(2).gather(2, targets["cell"][:, None, :].expand(b, 4, n_slots))  # (B, 4, N)
    m = targets["mask"].to(p.dtype)
    offset = ((rest[:, :2].transpose(1, 2) - targets["offset"]).abs().sum(-1) * m).sum() / n
    angle = ((rest[:, 2:].transpose(1, 2) - targets["angle"]).abs().sum(-1) * m).sum() / n
    return {"heat": focal, "offset": offset, "angle": angle, "total": focal + offset + angle}
