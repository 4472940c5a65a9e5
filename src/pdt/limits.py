"""Ranges of the user-facing options, shared by the API's checks and the command line's."""
MAX_POINTS = 65536  # reference points per shape: 8 times the paper's largest N (8192); memory grows with N
MAX_SEED = 2**32 - 1
