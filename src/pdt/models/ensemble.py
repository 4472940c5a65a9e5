"""An average of denoisers trained apart: one network call per member at every sampling step, their
heads averaged. Under `ref-precond` (and `eps`) the x0 estimate is affine in the head, so averaging
the heads averages the members' x0 estimates; members must share the output, sigma_data, reference
placement and diffusion process, which `check_members` enforces."""
from __future__ import annotations

import torch
from torch import nn

from pdt.errors import PdtError


class Ensemble(nn.Module):
    """Members with Denoiser's interface: encode(ref, normals) -> per-member F_ref (a tuple), and
    forward(x_t, t, f_ref=, ref=, normals=) -> the mean of the members' heads."""

    def __init__(self, members: list[nn.Module]):
        super().__init__()
        if len(members) < 1:
            raise PdtError("an ensemble needs at least one member")
        self.members = nn.ModuleList(members)

    def encode(self, ref: torch.Tensor, normals: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        return tuple(m.encode(ref, normals) for m in self.members)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, f_ref: tuple[torch.Tensor, ...] | None = None,
                ref: torch.Tensor | None = None, normals: torch.Tensor | None = None) -> torch.Tensor:
        fs = f_ref if f_ref is not None else (None,) * len(self.members)
        if len(fs) != len(self.members):
            raise ValueError(f"f_ref has {len(fs)} entries for {len(self.members)} members")
        heads = [m(x_t, t, f_ref=f, ref=ref, normals=normals) for m, f in zip(self.members, fs)]
        return torch.stack(heads).mean(0)


SHARED = (("model", "kind"), ("model", "output"), ("model", "sigma_data"), ("model", "use_normals"),
          ("data", "reference"), ("diffusion", "schedule"), ("diffusion", "timesteps"), ("diffusion", "scale"))


def check_members(configs: list) -> None:
    """Raise PdtError unless every member config agrees with the first on what the average needs."""
    first = configs[0]
    for i, c in enumerate(configs[1:], 1):
        for sec, key in SHARED:
            a, b = getattr(getattr(first, sec), key), getattr(getattr(c, sec), key)
            if a != b:
                raise PdtError(f"ensemble member {i} has {sec}.{key}={b!r} where member 0 has {a!r}")
        if first.model.kind == "regression":
            raise PdtError("the regression baseline cannot be an ensemble member")
