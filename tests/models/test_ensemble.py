"""The denoiser ensemble: the mean of its members' heads, with or without precomputed F_ref, and
refusal of members that cannot be averaged."""
import dataclasses

import pytest
import torch

from pdt.config import Config, ModelConfig
from pdt.errors import PdtError
from pdt.models.denoiser import Denoiser
from pdt.models.ensemble import Ensemble, check_members

CFG = ModelConfig(width=32, depth=2, heads=4, pvcnn_channels=(8, 16), pvcnn_resolutions=(6, 4), pos_frequencies=4)


def _member(seed, cfg=CFG):
    torch.manual_seed(seed)
    net = Denoiser(cfg)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))  # away from the zero-initialised head
    return net.eval()


def _inputs():
    g = torch.Generator().manual_seed(0)
    ref = torch.rand(1, 40, 3, generator=g) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(1, 40, 3, generator=g), dim=-1)
    return ref, normals, torch.randn(1, 40, 3, generator=g), torch.tensor([500])


def test_mean_of_member_heads():
    a, b = _member(1), _member(2, dataclasses.replace(CFG, width=48, heads=4))  # sizes may differ
    ens = Ensemble([a, b]).eval()
    ref, normals, x_t, t = _inputs()
    with torch.no_grad():
        ha = a(x_t, t, ref=ref, normals=normals)
        hb = b(x_t, t, ref=ref, normals=normals)
        assert not torch.allclose(ha, hb)
        f = ens.encode(ref, normals)
        assert len(f) == 2
        torch.testing.assert_close(ens(x_t, t, f_ref=f, ref=ref, normals=normals), (ha + hb) / 2)
        torch.testing.assert_close(ens(x_t, t, ref=ref, normals=normals), (ha + hb) / 2)
        one = Ensemble([a]).eval()
        torch.testing.assert_close(one(x_t, t, ref=ref, normals=normals), ha)


def test_refuses_members_that_cannot_be_averaged():
    base = Config()
    check_members([base, base])
    other = dataclasses.replace(base, model=dataclasses.replace(base.model, output="ref-precond"))
    with pytest.raises(PdtError, match="model.output"):
        check_members([base, other])
    far = dataclasses.replace(base, data=dataclasses.replace(base.data, reference="medial"))
    with pytest.raises(PdtError, match="data.reference"):
        check_members([base, far])
    with pytest.raises(PdtError):
        Ensemble([])
