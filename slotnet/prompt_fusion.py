"""The prompt projection of Slot-Net: what the prompt embedding becomes before SAM's decoder adds it to the image one.

SAM's decoder adds the dense prompt to the start image's embedding and never mixes a location's two
embeddings through a non-linearity: its image-side updates are attention to the mask tokens only.
Telling the slot (START shows the empty cavity, the object arrives) from the place the object left
(START shows the object, it leaves) needs exactly such a mix of the start features and the change
features at one place and around it. Three projections (``model.prompt_projection``):

* ``linear`` (default): an identity-initialised 1x1 conv on the prompt embedding (a checkpoint's
  ``prompt_projection.weight`` / ``.bias``);
* ``none``: the prompt embedding as it is;
* ``fusion``: ``linear`` plus a residual of two 3x3 convs (GELU between) on the concatenated start and
  prompt embeddings, the last conv zero-initialised: at step 0 it is exactly ``linear``. For the tiny
  model at 192 px it costs ~16 M multiply-adds per sample against ~230 M of the two encoder passes.

Every projection is called ``projection(prompt_embeddings, image_embeddings)`` on (B, C, g, g) tensors.
"""
from __future__ import annotations

import torch
from torch import nn

PROMPT_PROJECTIONS = ("linear", "none", "fusion")


class LinearPromptProjection(nn.Conv2d):
    """An identity-initialised, zero-bias 1x1 conv on the prompt embedding (the image embedding is unused)."""

    def __init__(self, channels: int) -> None:
        super().__init__(channels, channels, kernel_size=1)
        with torch.no_grad():
            self.weight.copy_(torch.eye(channels).view(channels, channels, 1, 1))
            self.bias.zero_()

    def forward(self, prompt: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:  # type: ignore[override]
        return super().forward(prompt)


class NoPromptProjection(nn.Module):
    """The prompt embedding unchanged (``prompt_projection: none``)."""

    def forward(self, prompt: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:
        return prompt


class FusionPromptProjection(nn.Module):
    """``linear(prompt) + mix(cat[image, prompt])``: the start and change features of each token and its
    3 x 3 neighbours, combined non-linearly (see the module docstring). ``mix`` ends in a zero-initialised
    conv, so a fresh model computes what ``linear`` does."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.linear = LinearPromptProjection(channels)
        self.mix = nn.Sequential(
            nn.Conv2d(2 * channels, channels, kernel_size=3, padding=1),
            nn.GELU(),
            nn.Conv2d(channels, channels, kernel_size=3, padding=1),
        )
        with torch.no_grad():
            self.mix[-1].weight.zero_()
            self.mix[-1].bias.zero_()

    def forward(self, prompt: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:
        if image is None:
            raise ValueError("the fusion prompt projection needs the image embeddings")
        return self.linear(prompt) + self.mix(torch.cat([image, prompt], dim=1))


def build_prompt_projection(kind: str, channels: int) -> nn.Module:
    """The projection module of ``kind`` (one of :data:`PROMPT_PROJECTIONS`) for ``channels``-wide embeddings."""
    if kind == "linear":
        return LinearPromptProjection(channels)
    if kind == "none":
        return NoPromptProjection()
    if kind == "fusion":
        return FusionPromptProjection(channels)
    raise ValueError(f"unknown prompt projection {kind!r} (use one of {', '.join(PROMPT_PROJECTIONS)})")
