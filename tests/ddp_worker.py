"""Run by tests/test_training.py under torchrun: train a few steps, save this rank's parameters."""
import sys

import torch
from safetensors.torch import save_file

from pdt.config import load_config
from pdt.training import Trainer

out = sys.argv[1]
cfg = load_config("tiny", ["train.steps=3", "data.num_shapes=4", "data.num_points=64", "model.width=32",
                           "model.depth=1", "model.pvcnn_channels=[8]", "model.pvcnn_resolutions=[4]",
                           "train.batch_size=2"])
trainer = Trainer(cfg, out, progress=False)
trainer.fit()
save_file({k: v.contiguous() for k, v in trainer.model.state_dict().items()}, f"{out}/rank{trainer.rank}.safetensors")
torch.distributed.destroy_process_group()
