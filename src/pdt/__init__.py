"""pdt: Point Distribution Transformation with diffusion models.

Public API: `pdt.train`, `pdt.load`, `pdt.sample`, `pdt.remesh`, `pdt.rig`, `pdt.extract_lines` (see `pdt.api`). Imported lazily, so that
`import pdt.geometry` does not pull in torch.
"""
__all__ = ["train", "load", "sample", "remesh", "rig", "extract_lines"]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in __all__:
        from pdt import api

        return getattr(api, name)
    raise AttributeError(f"module 'pdt' has no attribute {name!r}")
