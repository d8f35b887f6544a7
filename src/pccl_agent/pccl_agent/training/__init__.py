"""The PCCL training loop and what a run leaves behind: checkpoints, metrics, the run folder."""
