"""`python -m pdt.cli` (as under torchrun): the `pdt` command."""
import sys

from pdt.cli import main

sys.exit(main())
