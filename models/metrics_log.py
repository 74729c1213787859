"""A training run's metric files: what :class:`models.trainer.Trainer` writes under ``run_dir/metrics`` and reads back.

``steps-SSSSSS.csv``: one row per logged training step (step, lr, grad_norm, stage, timings, cache counters, the
model's loss terms and metrics); ``val-SSSSSS.csv``: one row per validation (step, ``val_loss``, ``val_<metric>``,
``best``: whether it improved on the best so far). SSSSSS is the first step of the session that wrote the file, so a
resumed run adds files and never rewrites one.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any


class MetricsLog:
    """The run's metric files: ``metrics/steps-SSSSSS.csv`` (one row per logged training step) and
    ``metrics/val-SSSSSS.csv`` (one row per validation), SSSSSS the first step of this session; empty files are
    removed at the end."""

    TIMING = ("lr", "grad_norm", "stage", "data_s", "step_s", "read_s", "make_s", "cache_bytes", "cache_hits",
              "cache_misses", "step")

    def __init__(self, folder: Path, start: int) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.paths = {"steps": folder / f"steps-{start:06d}.csv", "val": folder / f"val-{start:06d}.csv"}
        self.files: dict[str, Any] = {}
        self.writers: dict[str, csv.DictWriter] = {}

    def __enter__(self) -> MetricsLog:
        return self

    def _write(self, kind: str, row: dict[str, Any]) -> None:
        if kind not in self.writers:
            self.files[kind] = open(self.paths[kind], "w", newline="")  # noqa: SIM115 - closed in __exit__
            self.writers[kind] = csv.DictWriter(self.files[kind], fieldnames=list(row), extrasaction="ignore")
            self.writers[kind].writeheader()
        self.writers[kind].writerow(row)
        self.files[kind].flush()

    def step(self, row: dict[str, Any]) -> None:
        self._write("steps", row)

    def val(self, row: dict[str, Any]) -> None:
        self._write("val", row)

    def __exit__(self, *exc: object) -> None:
        for f in self.files.values():
            f.close()


def read_metrics(run_dir: str | Path):
    """All metrics rows of a run (pandas DataFrame), later sessions winning on repeated steps; the validation
    rows' columns (``val_loss``, ``val_<metric>``, ``best``) joined on their steps."""
    import pandas as pd

    def rows(pattern: str) -> pd.DataFrame:
        frames = [pd.read_csv(f) for f in sorted((Path(run_dir) / "metrics").glob(pattern)) if f.stat().st_size > 0]
        if not frames:
            return pd.DataFrame()
        df = pd.concat(frames, ignore_index=True)
        return df.drop_duplicates("step", keep="last").sort_values("step").reset_index(drop=True)

    df, val = rows("steps-*.csv"), rows("val-*.csv")
    if len(val) and len(df):  # validation columns (val_loss, val_<metric>, best) on the rows of their steps
        df = df.merge(val, on="step", how="outer").sort_values("step").reset_index(drop=True)
    return df if len(df) else val
